"""Table I of the paper beside our Yosys estimates, and an area / throughput sweep.

For the paper's five array shapes (P pipelines, K stages, stage size S; H = K * S = 25) this writes
``build/synth/table.md``: our LUT % of the xcu55c beside the paper's (Vivado 2023.1), our DSP %,
LUT levels and rollouts per cycle (P / S); and ``build/synth/sweep.png``: LUT % against rollouts per
cycle over a sweep of (P, K, S) with H = 25, the paper's points overlaid.

It needs the rollout array (``hw.rollout.emit.write_array``). ``--stand-in`` exercises the same table
and plot code with float cores in place of the array (``P*K`` add + ``P*K`` mul cores per shape,
synthesised for real) and writes to ``build/synth/stand-in/`` under a banner saying so: those are
not array figures.

Usage: ``python bench/synth_table.py [--mode per-module|flat] [--jobs 2] [--no-sweep] [--stand-in]``
"""

import argparse
import sys
import time
from functools import lru_cache
from pathlib import Path

#: (P, K, S, LUT % published in the paper's Table I: Alveo U55C, Vivado 2023.1 default synthesis).
PAPER_TABLE_I = ((1, 25, 1, 12.58), (5, 25, 1, 83.28), (2, 5, 5, 66.30), (10, 1, 25, 69.22), (14, 1, 25, 96.56))
HORIZON = 25
#: Sweep shapes (P, K, S) with K * S = 25, beyond the paper's own.
SWEEP = ((2, 25, 1), (1, 5, 5), (4, 5, 5), (1, 1, 25), (5, 1, 25), (20, 1, 25))
STAND_IN_BANNER = ("**STAND-IN, NOT THE ROLLOUT ARRAY**: each shape is P*K float add cores + P*K float mul "
                   "cores (latency 2), synthesised per module; this only exercises the table and plot code.")


def synth_shape(p, k, s, mode="per-module", jobs=2, max_rollouts=None):
    """Our synthesis of the array shape (P, K, S): :func:`hw.synth.array.synth_array`'s result."""
    from hw.synth.array import synth_array
    return synth_array(p, k * s, s, max_rollouts, mode=mode, jobs=jobs)


@lru_cache(maxsize=None)
def _stand_in_core(op):
    from hw.emit import write_verilog
    from hw.fp import core_name, make_core
    from hw.synth.cores import CORE_VERILOG_DIR
    return write_verilog(make_core(op, 2), core_name(op, 2), CORE_VERILOG_DIR), core_name(op, 2)


def stand_in_shape(p, k, s, mode="per-module", jobs=2, max_rollouts=None):
    """Float cores standing in for the array shape (P, K, S); same keys as :func:`synth_shape`."""
    from hw.synth import SynthUnit, synthesize
    from hw.config import ArrayConfig
    from hw.synth.array import check_shape
    check_shape(p, k * s, s, max_rollouts)
    units = [SynthUnit((path,), name, p * k) for path, name in map(_stand_in_core, ("add", "mul"))]
    result = synthesize(units, mode="per-module", jobs=jobs)
    return {**result, "pipelines": p, "horizon": k * s, "stage_size": s, "stages": k,
            "rollouts_per_cycle": ArrayConfig(pipelines=p, horizon=k * s, stage_size=s).rollouts_per_cycle,
            "stand_in": True}


def _when(result):
    return "cached" if result["cached"] else f"{result['timings_s']['wall']:.0f} s"


def table_rows(results):
    """Rows of the Table-I comparison from shape results (in :data:`PAPER_TABLE_I` order)."""
    paper = {(p, k, s): pct for p, k, s, pct in PAPER_TABLE_I}
    return [(r["pipelines"], r["stages"], r["stage_size"], paper.get((r["pipelines"], r["stages"], r["stage_size"])),
             r["lut_pct"], r["luts"], r["ffs"], r["ff_pct"], r["dsps"], r["dsp_pct"], r["bram36"], r["uram"],
             r["logic_levels"], r["rollouts_per_cycle"], r["mode"], sorted(r.get("workarounds") or {}))
            for r in results]


def table_markdown(results, banner=None, tool=None, wall_s=None):
    """Markdown lines: the paper's LUT % beside ours for each shape."""
    from hw.synth.report import fmt, markdown_table
    lines = ["# Table I: utilisation of the Alveo U55C (xcu55c), paper vs. our Yosys estimate", ""]
    if banner:
        lines += [banner, ""]
    nmax = sorted({r.get("max_rollouts") for r in results if r.get("max_rollouts") is not None})
    lines += ["Paper: Vivado 2023.1, default synthesis (LUT % only). Ours: "
              f"{tool or 'Yosys'} `synth_xilinx -family xcup`, out of context"
              + (f", NMAX = {', '.join(map(str, nmax))} rollouts (input-buffer depth)" if nmax else "")
              + "; BRAM36 = RAMB36E2 + RAMB18E2 / 2; LUT levels: most LUTs on one register-to-register path; "
              "rollouts/cycle = P / S.", ""]
    rows = [(p, k, s, fmt(paper), fmt(ours), luts, ffs, fmt(ff), dsps, fmt(dsp), fmt(bram, 1), uram, lv, fmt(rpc, 3),
             mode, ", ".join(w) or "-")
            for p, k, s, paper, ours, luts, ffs, ff, dsps, dsp, bram, uram, lv, rpc, mode, w in table_rows(results)]
    lines += markdown_table(["P", "K", "S", "paper LUT %", "our LUT %", "our LUTs", "our FFs", "our FF %", "DSPs",
                             "our DSP %", "BRAM36", "URAM", "LUT levels", "rollouts/cycle", "mode",
                             "Yosys workaround in"], rows)
    used = {}
    for r in results:
        for module, how in (r.get("workarounds") or {}).items():
            used.setdefault(how, set()).add(module)
    if used:
        lines += ["", "Yosys workarounds (see `hw.synth.flow.WORKAROUNDS`; the plain script hit an internal Yosys "
                  "assertion in ABC9): " + "; ".join(f"`{how}` for {', '.join(sorted(mods))}"
                                                    for how, mods in sorted(used.items())) + "."]
    if wall_s is not None:
        lines += ["", f"Built in {wall_s:.1f} s wall (cached shapes take no Yosys time)."]
    return lines


def sweep_plot(results, path, banner=None):
    """PNG of LUT % against rollouts per cycle (ours, and the paper's Table I points); returns ``path``."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(7.5, 4.8), dpi=120)
    for s, marker in ((1, "o"), (5, "s"), (25, "^")):
        pts = sorted((r["rollouts_per_cycle"], r["lut_pct"], r["pipelines"]) for r in results if r["stage_size"] == s)
        if pts:
            ax.plot([x for x, _, _ in pts], [y for _, y, _ in pts], marker=marker, label=f"ours, S = {s} (K = {HORIZON // s})")
            for x, y, p in pts:
                ax.annotate(f"P={p}", (x, y), textcoords="offset points", xytext=(4, 4), fontsize=7)
    ax.scatter([p / s for p, _, s, _ in PAPER_TABLE_I], [pct for *_, pct in PAPER_TABLE_I], marker="*", s=110,
               color="black", zorder=5, label="paper Table I (Vivado 2023.1)")
    for p, k, s, pct in PAPER_TABLE_I:
        ax.annotate(f"({p},{k},{s})", (p / s, pct), textcoords="offset points", xytext=(6, -10), fontsize=7)
    ax.axhline(100, color="grey", linestyle="--", linewidth=1)
    ax.set_xscale("log")
    ax.set_xlabel("rollouts per cycle (P / S)")
    ax.set_ylabel("LUTs (% of xcu55c)")
    ax.set_title(f"Area against throughput, H = {HORIZON}" + ("\nSTAND-IN: float cores, not the array" if banner else ""))
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return Path(path)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=Path("build/synth"), help="output folder (default build/synth)")
    ap.add_argument("--mode", choices=("per-module", "flat"), default="per-module")
    ap.add_argument("--jobs", "-j", type=int, default=2)
    ap.add_argument("--max-rollouts", "-N", type=int, default=None)
    ap.add_argument("--no-sweep", action="store_true", help="only the Table I shapes, no sweep plot")
    ap.add_argument("--stand-in", action="store_true", help="float cores in place of the array (code-path check)")
    args = ap.parse_args(argv)
    from hw.synth.array import check_shape
    shapes = list(dict.fromkeys([(p, k, s) for p, k, s, _ in PAPER_TABLE_I] + ([] if args.no_sweep else list(SWEEP))))
    for p, k, s in shapes:
        check_shape(p, k * s, s, args.max_rollouts)
    out = args.out / "stand-in" if args.stand_in else args.out
    banner = STAND_IN_BANNER if args.stand_in else None
    shape_fn = stand_in_shape if args.stand_in else synth_shape
    start = time.monotonic()
    results = {}
    try:
        for p, k, s in shapes:
            results[(p, k, s)] = r = shape_fn(p, k, s, mode=args.mode, jobs=args.jobs, max_rollouts=args.max_rollouts)
            print(f"P={p:2d} K={k:2d} S={s:2d}: {r['lut_pct']:8.3f} % LUTs, {r['ffs']} FFs, "
                  f"{r['dsp_pct']:7.3f} % DSPs, "
                  f"{r['bram36']:g} BRAM36, {r['uram']} URAM, {r['logic_levels']} LUT levels, "
                  f"{r['rollouts_per_cycle']:.3f} rollouts/cycle ({_when(r)})", flush=True)
    except ImportError as error:
        print(f"synth_table: {error}\n(use --stand-in to check the table and plot code with the float cores)",
              file=sys.stderr)
        return 1
    table = [results[(p, k, s)] for p, k, s, _ in PAPER_TABLE_I]
    out.mkdir(parents=True, exist_ok=True)
    md = out / "table.md"
    md.write_text("\n".join(table_markdown(table, banner, table[0]["tool"], time.monotonic() - start)) + "\n")
    print(md.read_text(), end="")
    print(f"wrote {md}")
    if not args.no_sweep:
        print(f"wrote {sweep_plot(list(results.values()), out / 'sweep.png', banner)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
