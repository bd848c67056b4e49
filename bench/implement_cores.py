"""Every float core at every latency placed and routed on ECP5, beside its UltraScale+ Yosys estimate.

For each op of :data:`hw.fp.OPS` and each latency 0 .. :data:`hw.fp.MAX_LATENCY` (read from
``hw.fp``, never hard-coded): ``mppi-accel implement`` on ``--device`` (default ecp5-85) with K seeds
(default 3): LUT4 / FF / MULT18X18D, median, best and lowest fmax, nextpnr seconds (all seeds, of the
runs that filled the cache) and Yosys seconds; beside them the ``synth_xilinx -family xcup`` LUTs,
DSP48E2s, LUT levels and the levels-based clock estimate (:mod:`hw.synth.estimate`) from the
synthesis cache (synthesised now when missing). Writes ``build/implement/cores.md``,
``build/implement/cores.json`` and ``docs/figures/cores_fmax.png`` (fmax against latency per op,
the seed range as error bars). Results are cached, so a re-run only redoes what changed.

Usage: ``python bench/implement_cores.py [--seeds 3] [--device ecp5-85] [--ops add,mul] [--out build/implement]
[--figure docs/figures/cores_fmax.png]``
"""

import argparse
import json
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def configs(ops):
    """(op, latency) for every latency of every op, from ``hw.fp.MAX_LATENCY``."""
    from hw.fp import MAX_LATENCY
    return [(op, latency) for op in ops for latency in range(MAX_LATENCY[op] + 1)]


def measure(op, latency, device, seeds):
    """One table row: the implementation and the xcup synthesis of ``op`` at ``latency``."""
    from hw.synth.cores import synth_core
    from hw.synth.estimate import xcup_fmax_estimate
    from hw.synth.implement import implement
    r = implement("core", device=device, seeds=seeds, op=op, latency=latency)
    x = synth_core(op, latency)
    fmaxes = [v for v in r["fmax_by_seed"].values() if v is not None]
    return {"op": op, "latency": latency, "device": r["device"], "seeds": seeds,
            "lut4": r["lut4"], "ff": r["ff"], "mult18": r["mult18"], "fmax_mhz": r["fmax_mhz"],
            "fmax_best_mhz": r["fmax_best_mhz"], "fmax_min_mhz": round(min(fmaxes), 2) if fmaxes else None,
            "critical_path": r["critical_path"], "pnr_seconds": round(sum(r["pnr_seconds"]), 1),
            "synth_seconds": r["synth_seconds"], "tool": r["tool"],
            "xcup_luts": x["luts"], "xcup_ffs": x["ffs"], "xcup_dsps": x["dsps"], "xcup_levels": x["logic_levels"],
            "xcup_fmax_est_mhz": xcup_fmax_estimate(x["logic_levels"]), "xcup_tool": x["tool"]}


def markdown(rows, wall_s):
    from hw.synth.report import markdown_table
    head = ["op", "latency", "LUT4", "FF", "MULT18", "fmax MHz (median)", "best", "lowest", "critical path ns "
            "(logic + routing)", "nextpnr s (all seeds)", "Yosys s", "xcup LUTs", "xcup DSP", "xcup levels",
            "xcup fmax est. MHz"]
    body = []
    for r in rows:
        cp = r["critical_path"] or {}
        body.append((r["op"], r["latency"], r["lut4"], r["ff"], r["mult18"], r["fmax_mhz"], r["fmax_best_mhz"],
                     r["fmax_min_mhz"], f"{cp.get('logic_ns', 0):.2f} + {cp.get('routing_ns', 0):.2f}",
                     r["pnr_seconds"], round(r["synth_seconds"], 1), r["xcup_luts"], r["xcup_dsps"],
                     r["xcup_levels"], r["xcup_fmax_est_mhz"]))
    first = rows[0] if rows else {}
    lines = ["# binary32 cores placed and routed on Lattice ECP5", "",
             f"{first.get('device')} (nextpnr-ecp5 out of context, every port registered, clock target 250 MHz), "
             f"median of {first.get('seeds')} placement seeds; {first.get('tool')}. FF: the core's own (the "
             "port registers of the out-of-context wrapper are left out). nextpnr s: place-and-route wall time "
             "summed over the seeds, on the machine that filled the cache. xcup: Yosys `synth_xilinx -family "
             f"xcup` ({first.get('xcup_tool')}); the clock there is an *estimate* from the LUT levels "
             "(hw/synth/estimate.py), not a timing result.", ""]
    lines += markdown_table(head, body)
    lines += ["", f"Table built in {wall_s:.0f} s wall (cached results take no tool time)."]
    return lines


def figure(rows, path):
    """fmax (median, seed range as error bars) against latency, one line per op."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from hw.fp import OPS
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    present = {r["op"] for r in rows}
    styles = dict(zip(OPS, (("o", "-"), ("s", "--"), ("^", "-"), ("v", "-"), ("D", "-"), ("x", ":"))))
    for op in (o for o in OPS if o in present):  # add and sub coincide: sub dashed over add
        pts = [r for r in rows if r["op"] == op and r["fmax_mhz"] is not None]
        lat = [r["latency"] for r in pts]
        med = [r["fmax_mhz"] for r in pts]
        err = [[m - r["fmax_min_mhz"] for m, r in zip(med, pts)], [r["fmax_best_mhz"] - m for m, r in zip(med, pts)]]
        marker, line = styles.get(op, ("o", "-"))
        ax.errorbar(lat, med, yerr=err, marker=marker, linestyle=line, capsize=3, label=op)
    device = rows[0]["device"] if rows else ""
    ax.set_xlabel("core latency (cycles)")
    ax.xaxis.get_major_locator().set_params(integer=True)
    ax.set_ylabel("fmax (MHz), placed and routed")
    ax.set_title(f"binary32 cores on {device} (nextpnr-ecp5, median of {rows[0]['seeds'] if rows else 0} seeds)")
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--device", default="ecp5-85")
    parser.add_argument("--ops", default=None, help="comma-separated ops (default: all of hw.fp.OPS)")
    parser.add_argument("--out", type=Path, default=REPO / "build" / "implement")
    parser.add_argument("--figure", type=Path, default=REPO / "docs" / "figures" / "cores_fmax.png")
    args = parser.parse_args(argv)
    sys.path.insert(0, str(REPO))
    from hw.fp import OPS, check_op
    from hw.synth.ecp5 import get_device
    ops = [o.strip() for o in args.ops.split(",")] if args.ops else list(OPS)
    for op in ops:
        check_op(op)
    get_device(args.device)
    if args.seeds < 1:
        raise SystemExit(f"--seeds must be >= 1, not {args.seeds}")
    start = time.monotonic()
    rows = []
    args.out.mkdir(parents=True, exist_ok=True)
    for op, latency in configs(ops):
        t = time.monotonic()
        rows.append(measure(op, latency, args.device, args.seeds))
        print(f"implement_cores: {op} latency {latency}: {rows[-1]['fmax_mhz']} MHz, {rows[-1]['lut4']} LUT4 "
              f"({time.monotonic() - t:.0f} s)", flush=True)
        # written after every core, so an interrupted run leaves the table so far
        (args.out / "cores.json").write_text(json.dumps(rows, indent=1) + "\n")
        (args.out / "cores.md").write_text("\n".join(markdown(rows, time.monotonic() - start)) + "\n")
    figure(rows, args.figure)
    print((args.out / "cores.md").read_text())
    print(f"wrote {args.out / 'cores.md'}, {args.out / 'cores.json'}, {args.figure}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
