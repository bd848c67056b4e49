"""Area for throughput on the U55C: LUTs against rollout-steps per cycle, spatial and folded arrays (Yosys xcup).

Every figure is a Yosys ``synth_xilinx -family xcup`` estimate, module by module (:func:`hw.synth.synthesize`,
cached under build/synth/cache), with the ``hw.fp`` default core latencies (as Table I):

- the stage datapaths: the spatial rollout and terminal datapaths, and both folded on each budget
  (``bench/fold_synth.py``'s :func:`synth_stage`: datapath logic once, each core module times its
  instances);
- the rest of each array shape (P, K, S), NMAX = 256: every module of the spatial array but the
  datapaths and their cores (stages with their input banks, terminal wrappers, pipelines, the top
  with register file, loader, scheduler and arbiter), each once times its instances.

A spatial array is that rest + P * K rollout datapaths + P terminal datapaths, i.e. exactly the
per-module total of ``mppi-accel synth``. A folded array is composed the same way from the folded
datapaths: **the rest is the spatial array's**, so a folded stage's own control (accepting a rollout
every S * II cycles) is not in it; the datapaths are by far the largest part. Rollout steps per cycle:
P * K for a spatial array, P * K / II folded (one step every II cycles per stage).

Writes ``docs/figures/area_throughput.png`` and ``docs/figures/area_throughput.md`` (or ``--out``), the
paper's five Table I rows marked (its LUT % of the xcu55c, Vivado 2023.1) beside ours.

Usage::

    .venv/bin/python bench/area_throughput.py            # ~20 min of Yosys on an idle machine, cached after
"""

import argparse
import json
import sys
import time
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO_ROOT))
sys.path.insert(0, str(REPO_ROOT / "bench"))

from fold_synth import synth_stage                     # noqa: E402
from synth_table import PAPER_TABLE_I                  # noqa: E402
from hw.dataflow import parse_budget                   # noqa: E402
from hw.synth import synthesize                        # noqa: E402
from hw.synth.device import XCU55C                     # noqa: E402
from hw.synth.hierarchy import units_from_hierarchy    # noqa: E402

HORIZON = 25
MAX_ROLLOUTS = 256
#: Folding budgets (addsub, mul, cmp), from one unit per kind to the issue's largest.
BUDGETS = ("1,1,1", "2,2,1", "4,4,1", "8,8,1", "16,16,2")
#: Array shapes (P, K, S) for the folded designs, beside the paper's five (spatial and folded).
FOLDED_SHAPES = ((1, 1, 25), (4, 1, 25))
_DATAPATH = ("fp32_", "_rollout_dp", "_terminal_dp")


def _budget(text):
    return parse_budget(",".join(f"{k}={c}" for k, c in zip(("addsub", "mul", "cmp"), text.split(","))))


def array_rest(p, k, s, model="quadrotor"):
    """xcup LUTs / FFs / DSPs of the array (P, K, S)'s modules other than the datapaths and cores."""
    from hw.config import ArrayConfig
    from hw.rollout.emit import build_array
    cfg = ArrayConfig(pipelines=p, horizon=k * s, stage_size=s, max_rollouts=MAX_ROLLOUTS, model=model)
    design = build_array(cfg)
    files = design.library.write(REPO_ROOT / "build" / "synth" / "verilog" / "area_throughput" / cfg.tag)
    units = [u for u in units_from_hierarchy(files, design.top) if u.module != design.top.replace("mppi_array", "mppi_axi")
             and not (u.module.startswith(_DATAPATH[0]) or u.module.endswith(_DATAPATH[1:]))]
    result = synthesize(units, mode="per-module", jobs=1)
    return {"luts": result["luts"], "ffs": result["ffs"], "dsps": result["dsps"], "bram36": result["bram36"],
            "modules": [u["module"] for u in result["units"]]}


def compose(shape, rest, rollout, terminal):
    """One array row: ``rest`` + P * K ``rollout`` + P ``terminal`` (dicts of counts), its steps per cycle."""
    p, k, s = shape
    ii = rollout.get("ii", 1)
    luts = rest["luts"] + p * k * rollout["luts"] + p * terminal["luts"]
    dsps = rest["dsps"] + p * k * rollout["dsps"] + p * terminal["dsps"]
    return {"P": p, "K": k, "S": s, "budget": rollout.get("budget"), "ii": ii, "luts": luts, "dsps": dsps,
            "lut_pct": round(100 * luts / XCU55C["luts"], 2), "dsp_pct": round(100 * dsps / XCU55C["dsps"], 2),
            "steps_per_cycle": p * k / ii}


def collect(budgets=BUDGETS, folded_shapes=FOLDED_SHAPES, log=print):
    """Synthesise (or read from the cache) everything the figure needs; returns the rows."""
    paper_shapes = [(p, k, s) for p, k, s, _ in PAPER_TABLE_I]
    datapaths = {}
    for b in (None, *budgets):
        budget = None if b is None else _budget(b)
        for stage in ("rollout", "terminal"):
            datapaths[(b, stage)] = r = {**synth_stage("quadrotor", stage, budget, 1), "budget": b}
            log(f"{r['name']}: {r['luts']} LUTs, {r['dsps']} DSPs" + (f", II {r['ii']}" if b else ""))
    rows = []
    for shape in dict.fromkeys(paper_shapes + list(folded_shapes)):
        rest = array_rest(*shape)
        log(f"array {shape} without datapaths: {rest['luts']} LUTs")
        for b in (None, *budgets):
            if b is not None or shape in paper_shapes:
                rows.append({**compose(shape, rest, datapaths[(b, "rollout")], datapaths[(b, "terminal")]),
                             "rest_luts": rest["luts"]})
    return rows, datapaths


def markdown(rows, datapaths, tool):
    """Markdown: the datapaths, then the arrays (paper's LUT % beside ours for its shapes)."""
    from hw.synth.report import fmt, markdown_table
    paper = {(p, k, s): pct for p, k, s, pct in PAPER_TABLE_I}
    lines = ["# Area for throughput on the Alveo U55C (xcu55c): spatial and folded arrays", "",
             f"Ours: {tool} `synth_xilinx -family xcup`, per module, out of context, default core latencies; "
             f"H = {HORIZON}, NMAX = {MAX_ROLLOUTS}. Paper: Vivado 2023.1 (Table I, LUT % only). Generated by "
             "`bench/area_throughput.py`.", "", "## Stage datapaths", ""]
    lines += markdown_table(["datapath", "budget (addsub, mul, cmp)", "LUTs", "FFs", "DSPs", "II", "II bound",
                             "latency", "interleave"],
                            [(r["name"], r["budget"] or "spatial", r["luts"], r["ffs"], r["dsps"], r.get("ii", 1),
                              r.get("ii_bound", 1), r.get("latency", "-"), r.get("interleave", "-"))
                             for r in datapaths.values()])
    lines += ["", "## Arrays", "", "A folded array = the spatial array's other modules (input banks, stage and "
              "terminal wrappers, pipelines, top) + P x K folded rollout datapaths + P folded terminal datapaths; "
              "the folded stage's own scheduling control is not included. Rollout steps per cycle = P x K / II.", ""]
    lines += markdown_table(["P", "K", "S", "datapath", "paper LUT %", "our LUT %", "our LUTs", "DSPs", "our DSP %",
                             "II", "rollout-steps / cycle", "<= 12.58 %"],
                            [(r["P"], r["K"], r["S"], r["budget"] or "spatial", fmt(paper.get((r["P"], r["K"], r["S"])))
                              if r["budget"] is None else "", fmt(r["lut_pct"]), r["luts"], r["dsps"], fmt(r["dsp_pct"]),
                              r["ii"], fmt(r["steps_per_cycle"], 3), "yes" if r["lut_pct"] <= 12.58 else "no")
                             for r in sorted(rows, key=lambda r: (r["budget"] is not None, r["lut_pct"]))])
    return lines


def plot(rows, path):
    """PNG: LUTs against rollout-steps per cycle (log-log), spatial and folded, the paper's rows marked."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(8, 5.2), dpi=120)
    spatial = sorted((r for r in rows if r["budget"] is None), key=lambda r: r["steps_per_cycle"])
    ax.scatter([r["steps_per_cycle"] for r in spatial], [r["luts"] for r in spatial], marker="o", s=40,
               color="C0", zorder=4, label="ours, spatial")
    for r in spatial:
        ax.annotate(f"({r['P']},{r['K']},{r['S']})", (r["steps_per_cycle"], r["luts"]), textcoords="offset points",
                    xytext=(5, 3), fontsize=7, color="C0")
    for i, shape in enumerate(dict.fromkeys((r["P"], r["K"], r["S"]) for r in rows if r["budget"] is not None)):
        pts = sorted((r for r in rows if r["budget"] is not None and (r["P"], r["K"], r["S"]) == shape),
                     key=lambda r: r["steps_per_cycle"])
        ax.plot([r["steps_per_cycle"] for r in pts], [r["luts"] for r in pts], marker="s", markersize=4,
                color=f"C{i + 1}", label=f"ours, folded (P,K,S) = {shape}, budgets {pts[0]['budget']} .. {pts[-1]['budget']}")
    total = XCU55C["luts"]
    ax.scatter([p * k for p, k, s, _ in PAPER_TABLE_I], [pct / 100 * total for *_, pct in PAPER_TABLE_I], marker="*",
               s=140, color="black", zorder=5, label="paper Table I (Vivado 2023.1)")
    for p, k, s, pct in PAPER_TABLE_I:
        ax.annotate(f"({p},{k},{s})", (p * k, pct / 100 * total), textcoords="offset points", xytext=(6, -10), fontsize=7)
    ax.axhline(total, color="grey", linestyle="--", linewidth=1)
    ax.annotate("xcu55c LUTs", (ax.get_xlim()[0], total), textcoords="offset points", xytext=(4, 3), fontsize=7,
                color="grey")
    ax.axhline(0.1258 * total, color="grey", linestyle=":", linewidth=1)
    ax.annotate("12.58 % (paper's single pipeline)", (ax.get_xlim()[0], 0.1258 * total), textcoords="offset points",
                xytext=(4, 3), fontsize=7, color="grey")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("rollout-steps per cycle (P x K / II)")
    ax.set_ylabel("LUTs (Yosys xcup estimate)")
    ax.set_title(f"Area against throughput on the U55C, quadrotor, H = {HORIZON}")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return Path(path)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=REPO_ROOT / "docs" / "figures")
    parser.add_argument("--budgets", nargs="+", default=list(BUDGETS), help="addsub,mul,cmp each")
    args = parser.parse_args(argv)
    for b in args.budgets:
        _budget(b)  # a bad budget fails before any Yosys run
    start = time.monotonic()
    rows, datapaths = collect(args.budgets, log=lambda m: print(m, file=sys.stderr, flush=True))
    from hw.synth.yosys import yosys_version
    args.out.mkdir(parents=True, exist_ok=True)
    md = args.out / "area_throughput.md"
    md.write_text("\n".join(markdown(rows, datapaths, yosys_version())) + "\n")
    (REPO_ROOT / "build" / "area_throughput.json").write_text(json.dumps({"rows": rows, "datapaths": {
        f"{b or 'spatial'}/{stage}": r for (b, stage), r in datapaths.items()}}, indent=1))
    print(md.read_text(), end="")
    print(f"wrote {md} and {plot(rows, args.out / 'area_throughput.png')} in {time.monotonic() - start:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
