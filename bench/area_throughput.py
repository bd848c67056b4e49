"""Area for throughput on the U55C: LUTs against rollout-steps per cycle, spatial and folded (Yosys xcup).

Every figure is a Yosys ``synth_xilinx -family xcup`` estimate, module by module (:func:`hw.synth.synthesize`,
cached under build/synth/cache), with the core latencies of the arrays (spatial: the ``hw.fp``
defaults, as Table I; folded: :data:`hw.fp.MAX_LATENCY`, as ``ArrayConfig(fold=...)`` builds them):

- the stage datapaths: the spatial rollout and terminal datapaths, and both folded on each budget
  (the datapath's own logic once, each core module times its instances);
- for the shapes in ``--rest`` only (default (1, 1, 25), the small-FPGA shape): the rest of the
  array, NMAX = 256, i.e. every module of the spatial array but the datapaths and their cores
  (stage with its input bank, terminal wrapper, pipeline, the top with register file, loader,
  scheduler and arbiter).

For each shape (P, K, S) (the paper's five and ``--rest``'s) the design's **datapath LUTs** are
P * K rollout datapaths + P terminal datapaths (spatial, or folded on a budget), and where the rest
was measured its **array LUTs** add it (the spatial rest: a folded stage's own slot control is not
in it; fold-array's ``mppi-accel synth --fold`` gives the folded array itself). Rollout steps per
cycle: P * K spatial, P * K / II folded. The figure plots datapath LUTs for every design (so spatial
and folded compare like for like), the array LUTs where measured, and the paper's Table I totals.

Writes ``docs/figures/area_throughput.png`` and ``docs/figures/area_throughput.md`` (or ``--out``).

Usage::

    .venv/bin/python bench/area_throughput.py            # ~30 min of Yosys on an idle machine, cached after
    .venv/bin/python bench/area_throughput.py --rest     # datapaths only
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
from hw.fp import MAX_LATENCY, core_name               # noqa: E402
from hw.synth import synthesize                        # noqa: E402
from hw.synth.device import XCU55C                     # noqa: E402
from hw.synth.hierarchy import units_from_hierarchy    # noqa: E402

HORIZON = 25
MAX_ROLLOUTS = 256
#: Folding budgets (addsub, mul, cmp), from one unit per kind to the issue's largest.
BUDGETS = ("1,1,1", "4,4,1", "16,16,2")
#: Array shapes (P, K, S) whose other modules are measured too (beside the paper's five).
REST_SHAPES = ((1, 1, 25),)
#: Every float core's module name (:func:`hw.fp.core_name`): measured with the datapaths, not as the rest.
_CORES = {core_name(op, latency) for op in MAX_LATENCY for latency in range(MAX_LATENCY[op] + 1)}


def _budget(text):
    return parse_budget(",".join(f"{k}={c}" for k, c in zip(("addsub", "mul", "cmp"), text.split(","))))


def array_rest(p, k, s, model="quadrotor"):
    """xcup LUTs / FFs / DSPs of the array (P, K, S)'s modules other than the datapaths and cores."""
    from hw.config import ArrayConfig
    from hw.rollout.emit import build_array
    cfg = ArrayConfig(pipelines=p, horizon=k * s, stage_size=s, max_rollouts=MAX_ROLLOUTS, model=model)
    design = build_array(cfg)
    files = design.library.write(REPO_ROOT / "build" / "synth" / "verilog" / "area_throughput" / cfg.tag)
    skip = {design.axi_top, design.modules["rollout"], design.modules["terminal"]}
    units = [u for u in units_from_hierarchy(files, design.top) if u.module not in skip
             and u.module not in _CORES]
    result = synthesize(units, mode="per-module", jobs=1)
    return {"luts": result["luts"], "ffs": result["ffs"], "dsps": result["dsps"], "bram36": result["bram36"],
            "modules": [u["module"] for u in result["units"]]}


def compose(shape, rest, rollout, terminal):
    """One design row: P * K ``rollout`` + P ``terminal`` datapaths (dicts of counts), plus ``rest`` (the
    array's other modules) when given (else ``array_luts`` is ``None``); its rollout steps per cycle."""
    p, k, s = shape
    ii = rollout.get("ii", 1)
    luts = p * k * rollout["luts"] + p * terminal["luts"]
    dsps = p * k * rollout["dsps"] + p * terminal["dsps"]
    array = None if rest is None else rest["luts"] + luts
    return {"P": p, "K": k, "S": s, "budget": rollout.get("budget"), "ii": ii, "datapath_luts": luts, "dsps": dsps,
            "datapath_lut_pct": round(100 * luts / XCU55C["luts"], 2), "dsp_pct": round(100 * dsps / XCU55C["dsps"], 2),
            "array_luts": array, "array_lut_pct": None if array is None else round(100 * array / XCU55C["luts"], 2),
            "steps_per_cycle": p * k / ii}


def collect(budgets=BUDGETS, rest_shapes=REST_SHAPES, log=print):
    """Synthesise (or read from the cache) everything the figure needs; returns (rows, datapaths)."""
    from hw.fp import MAX_LATENCY, OPS
    folded_latencies = {op: MAX_LATENCY[op] for op in OPS}
    datapaths = {}
    for b in (None, *budgets):
        budget = None if b is None else _budget(b)
        for stage in ("rollout", "terminal"):
            r = synth_stage("quadrotor", stage, budget, 1, latencies=None if b is None else folded_latencies)
            datapaths[(b, stage)] = r = {**r, "budget": b}
            log(f"{r['name']}: {r['luts']} LUTs, {r['dsps']} DSPs" + (f", II {r['ii']}" if b else ""))
    rows = []
    for shape in dict.fromkeys([(p, k, s) for p, k, s, _ in PAPER_TABLE_I] + list(rest_shapes)):
        rest = array_rest(*shape) if shape in rest_shapes else None
        if rest is not None:
            log(f"array {shape} without datapaths: {rest['luts']} LUTs")
        for b in (None, *budgets):
            rows.append({**compose(shape, rest, datapaths[(b, "rollout")], datapaths[(b, "terminal")]),
                         "rest_luts": None if rest is None else rest["luts"]})
    return rows, datapaths


def markdown(rows, datapaths, tool):
    """Markdown: the datapaths, then the designs (paper's LUT % beside ours for its shapes)."""
    from hw.synth.report import fmt, markdown_table
    paper = {(p, k, s): pct for p, k, s, pct in PAPER_TABLE_I}
    lines = ["# Area for throughput on the Alveo U55C (xcu55c): spatial and folded designs", "",
             f"Ours: {tool} `synth_xilinx -family xcup`, per module, out of context; spatial datapaths at the "
             "default core latencies (as Table I), folded ones at the cores' maximum latencies (as "
             f"`ArrayConfig(fold=...)` builds them); H = {HORIZON}, NMAX = {MAX_ROLLOUTS}. Paper: Vivado 2023.1 "
             "(Table I, LUT % only). Generated by `bench/area_throughput.py`.", "", "## Stage datapaths", ""]
    lines += markdown_table(["datapath", "budget (addsub, mul, cmp)", "LUTs", "FFs", "DSPs", "II", "II bound",
                             "latency", "interleave"],
                            [(r["name"], r["budget"] or "spatial", r["luts"], r["ffs"], r["dsps"], r.get("ii", 1),
                              r.get("ii_bound", 1), r.get("latency", "-"), r.get("interleave", "-"))
                             for r in datapaths.values()])
    lines += ["", "## Designs", "", "Datapath LUTs = P x K rollout datapaths + P terminal datapaths. Array LUTs "
              "(where measured) add the spatial array's other modules (input bank, stage and terminal wrappers, "
              "pipeline, top); a folded stage's own slot control is not in them. Rollout steps per cycle = "
              "P x K / II.", ""]
    lines += markdown_table(["P", "K", "S", "datapath", "paper LUT %", "datapath LUTs", "datapath LUT %", "array LUTs",
                             "array LUT %", "DSPs", "II", "rollout-steps / cycle"],
                            [(r["P"], r["K"], r["S"], r["budget"] or "spatial",
                              fmt(paper.get((r["P"], r["K"], r["S"]))) if r["budget"] is None else "",
                              r["datapath_luts"], fmt(r["datapath_lut_pct"]), r["array_luts"] or "-",
                              fmt(r["array_lut_pct"]) if r["array_lut_pct"] is not None else "-", r["dsps"], r["ii"],
                              fmt(r["steps_per_cycle"], 3))
                             for r in sorted(rows, key=lambda r: (r["budget"] is not None, r["datapath_luts"]))])
    return lines


def plot(rows, path):
    """PNG: LUTs against rollout-steps per cycle (log-log), spatial and folded, the paper's rows marked."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(8, 5.2), dpi=120)
    spatial = sorted((r for r in rows if r["budget"] is None), key=lambda r: r["steps_per_cycle"])
    ax.scatter([r["steps_per_cycle"] for r in spatial], [r["datapath_luts"] for r in spatial], marker="o", s=40,
               color="C0", zorder=4, label="ours, spatial (datapath LUTs)")
    for r in spatial:
        ax.annotate(f"({r['P']},{r['K']},{r['S']})", (r["steps_per_cycle"], r["datapath_luts"]), textcoords="offset points",
                    xytext=(5, 3), fontsize=7, color="C0")
    for i, shape in enumerate(dict.fromkeys((r["P"], r["K"], r["S"]) for r in rows if r["budget"] is not None)):
        pts = sorted((r for r in rows if r["budget"] is not None and (r["P"], r["K"], r["S"]) == shape),
                     key=lambda r: r["steps_per_cycle"])
        ax.plot([r["steps_per_cycle"] for r in pts], [r["datapath_luts"] for r in pts], marker="s", markersize=4,
                color=f"C{i + 1}", label=f"ours, folded (P,K,S) = {shape}, budgets {pts[0]['budget']} .. {pts[-1]['budget']}")
        full = [r for r in pts if r["array_luts"] is not None]
        if full:
            ax.scatter([r["steps_per_cycle"] for r in full], [r["array_luts"] for r in full], marker="D", s=30,
                       facecolors="none", edgecolors=f"C{i + 1}", zorder=4, label=f"  the same, array LUTs (+ other modules)")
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
    parser.add_argument("--rest", nargs="*", default=[",".join(map(str, s)) for s in REST_SHAPES],
                        help="shapes P,K,S whose other modules are measured (none: datapaths only)")
    args = parser.parse_args(argv)
    for b in args.budgets:
        _budget(b)  # a bad budget fails before any Yosys run
    start = time.monotonic()
    rest = [tuple(int(v) for v in text.split(",")) for text in args.rest]
    rows, datapaths = collect(args.budgets, rest, log=lambda m: print(m, file=sys.stderr, flush=True))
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
