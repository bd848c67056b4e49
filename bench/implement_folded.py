"""Place and route (ECP5, ``hw.synth.implement``) of folded stage datapaths: LUT4 / FF / MULT18 / DP16KD / fmax.

Each datapath (:class:`hw.dataflow.FoldedDatapath` on a budget, or the spatial
:class:`hw.dataflow.Datapath` with ``spatial``) is emitted with its cores as once-emitted modules
and implemented by :func:`hw.synth.implement.implement_design`: out of context with registered
ports, Yosys ``synth_ecp5`` then ``nextpnr-ecp5``, cached under build/implement/cache. The cores run
at their maximum latency (:data:`hw.fp.MAX_LATENCY`, ``--latency max``, the default) or at the
``hw.fp`` defaults (``--latency default``). One JSON object per datapath on stdout, also appended to
``--out`` (JSON lines) so a long sweep keeps what it finished.

Usage::

    .venv/bin/python bench/implement_folded.py                                 # rollout at 1,1,1 (max latency)
    .venv/bin/python bench/implement_folded.py --stage terminal --budgets 1,1,1 4,4,1 --seeds 1
    .venv/bin/python bench/implement_folded.py --budgets addsub=4,mul=4,cmp=1 --latency default
    .venv/bin/python bench/implement_folded.py --budgets 4,4,1 --placer static --router router2
    .venv/bin/python bench/implement_folded.py --glue      # the array's other modules (Yosys synth_ecp5 only)
    .venv/bin/python bench/implement_folded.py --predict   # fit and N = 200 iteration time from the rows so far

``--glue`` synthesises, module by module (:func:`hw.synth.synthesize`, family ``ecp5``), every module of
the spatial array P = 1, H = ``--horizon``, S = ``--stage-size``, NMAX = ``--max-rollouts`` except the
stage datapaths and their float cores: the stage (input bank, recirculation), terminal wrapper,
pipeline and array top (register file, loader, scheduler, arbiter). ``--predict`` adds, per budget
with a rollout and a terminal row (placed, or ``--yosys-only`` estimates, kept apart), glue + rollout +
terminal against the device, and the MPPI iteration time of N = 200 rollouts from the array's static
schedule (:meth:`hw.rollout.timing.ArrayTiming.batch_cycles`, P = 1: about ``N * S * II``, a folded
stage taking one rollout every ``S * II`` cycles) at the lower of the two datapaths' measured fmax.
Both datapaths are folded as the array folds them (:func:`hw.rollout.assemble.array_timing`): at the
array's II, the terminal at :func:`hw.rollout.assemble.terminal_ii` for ``--stage-size``, each on the
units it needs at its II (:func:`hw.rollout.assemble.budget_at`).
"""

import argparse
import json
import re
import sys
import time
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO_ROOT))

from hw.dataflow import parse_budget                        # noqa: E402
from hw.dataflow.modulo import ii_bound                     # noqa: E402
from hw.fp import MAX_LATENCY, OPS                          # noqa: E402
from hw.kernel import get_model, trace_stages               # noqa: E402
from hw.rollout.assemble import budget_at, terminal_ii     # noqa: E402
from hw.rollout.timing import ArrayTiming                   # noqa: E402
from hw.synth import ecp5                                   # noqa: E402
from hw.synth.implement import IMPLEMENT_DIR, implement_design  # noqa: E402
from hw.synth.nextpnr import PLACERS, ROUTERS               # noqa: E402
from sim.datapath import hierarchical_datapath              # noqa: E402

KINDS = ("addsub", "mul", "cmp")


def budget_arg(text):
    """``"spatial"``, ``"1,1,1"`` (addsub, mul, cmp) or ``"addsub=1,mul=1,cmp=1"`` -> budget dict or None."""
    if text == "spatial":
        return None
    if "=" not in text:
        counts = text.split(",")
        if len(counts) != len(KINDS):
            raise argparse.ArgumentTypeError(f"budget {text!r}: give three counts (addsub,mul,cmp) or kind=count pairs")
        text = ",".join(f"{k}={c}" for k, c in zip(KINDS, counts))
    try:
        return parse_budget(text)
    except ValueError as error:
        raise argparse.ArgumentTypeError(str(error)) from None


def budget_tag(budget):
    return "spatial" if budget is None else "fold_" + "_".join(str(budget.get(k, 0)) for k in KINDS)


def implement_stage(model_name, stage, budget, latency, device, seeds, timeout_s, yosys_only=False, stage_size=25,
                    placer="heap", router="router1"):
    """:func:`implement_design` result of one stage datapath, with the fold's schedule figures
    (``placer``, ``router``: nextpnr's, as ``mppi-accel implement --placer --router``).

    ``yosys_only``: only the per-module ``synth_ecp5`` estimate (the datapath's own logic once, each
    core module times its instances; step (1) of :func:`implement_design`), no placement: counts
    before packing, no fmax (``counts_from`` = ``"yosys per-module"``).
    """
    graphs = trace_stages(get_model(model_name))
    graph = graphs[0 if stage == "rollout" else 1]
    latencies = {op: MAX_LATENCY[op] for op in OPS} if latency == "max" else None
    ii, units = None, budget
    if budget is not None:          # as the array folds it: at its II (the terminal slower behind S > 1)
        ii = max(ii_bound(g, budget) for g in graphs[:2])
        if stage == "terminal":
            ii = terminal_ii(ii, stage_size, graph)
        units = budget_at(budget, graph, ii)
    name = f"{model_name}_{stage}_{budget_tag(budget)}_lat{latency}" + (f"_ii{ii}" if ii else "")
    datapath, library = hierarchical_datapath(graph, name, latencies=latencies, budget=units, ii=ii)
    files = library.write(IMPLEMENT_DIR / "verilog" / "folded" / name)
    wall = time.monotonic()
    if yosys_only:
        from hw.synth import synthesize
        from hw.synth.hierarchy import units_from_hierarchy
        estimate = synthesize(units_from_hierarchy(files, name), mode="per-module", jobs=1, device=device,
                              family="ecp5")
        result = {**{k: estimate[k] for k in ecp5.RESOURCE_NAMES}, "fits": not estimate["fit_problems"],
                  "counts_from": "yosys per-module", "tool": estimate["tool"],
                  "lut4_pct": round(100 * estimate["lut4"] / ecp5.get_device(device).lut4, 4)}
    else:
        result = implement_design(files, name, device, seeds, timeout_s=timeout_s, jobs=1,
                                  rollout_steps_per_cycle=None, router=router, placer=placer)
    fold = {"ii": 1, "latency_cycles": datapath.latency} if budget is None else {
        "ii": datapath.ii, "ii_bound": datapath.ii_bound, "latency_cycles": datapath.latency,
        "interleave": datapath.interleave, "mux_bits": datapath.mux_bits, "storage_bits": datapath.storage_bits,
        "units_used": datapath.units_used}
    return {"name": name, "model": model_name, "stage": stage, "budget": budget, "core_latency": latency,
            "counts_from": result.get("counts_from", "nextpnr"),
            **fold, **{k: result.get(k) for k in ("fits", "lut4", "ff", "mult18", "dp16kd", "lutram", "lut4_pct",
                                                  "fmax_mhz", "fmax_best_mhz", "fmax_by_seed", "critical_path",
                                                  "pnr_seconds", "synth_seconds", "cached", "message", "tool",
                                                  "yosys", "placer", "router")},
            "wall_s": round(time.monotonic() - wall, 1)}


DATAPATH_MODULE = re.compile(r"^(fp32_|\w+_(rollout|terminal)_dp$)")


def array_glue(model_name, horizon, stage_size, max_rollouts, device):
    """ECP5 per-module Yosys counts of the array's modules other than the datapaths and cores (see ``--glue``)."""
    from hw.config import ArrayConfig
    from hw.rollout.emit import build_array
    from hw.synth import synthesize
    from hw.synth.hierarchy import units_from_hierarchy
    cfg = ArrayConfig(pipelines=1, horizon=horizon, stage_size=stage_size, max_rollouts=max_rollouts, model=model_name)
    design = build_array(cfg)
    files = design.library.write(IMPLEMENT_DIR / "verilog" / "glue" / cfg.tag)
    units = [u for u in units_from_hierarchy(files, design.top) if not DATAPATH_MODULE.match(u.module)]
    result = synthesize(units, mode="per-module", jobs=1, device=device, family="ecp5")
    return {"name": f"glue_{cfg.tag}", "stage": "glue", "model": model_name, "horizon": horizon,
            "stage_size": stage_size, "max_rollouts": max_rollouts, "modules": [u.module for u in units],
            **{k: result[k] for k in ecp5.RESOURCE_NAMES}, "tool": result["tool"]}


def predict(rows, device, n=200, horizon=25, stage_size=25):
    """Per budget and core latency with a rollout and a terminal row (and the latest glue row): the array's fit and time."""
    device = ecp5.get_device(device)
    latest = {}
    for r in rows:
        latest[(r["stage"], json.dumps(r.get("budget"), sort_keys=True), r.get("core_latency"),
                r.get("counts_from", "nextpnr"))] = r
    glue = [r for (stage, *_), r in latest.items() if stage == "glue"]
    if not glue:
        raise SystemExit("no glue row yet: run with --glue first")
    glue = glue[-1]
    out = []
    for (stage, budget, lat, source), roll in latest.items():
        term = latest.get(("terminal", budget, lat, source))
        if stage != "rollout" or term is None:
            continue
        total = {k: roll[k] + term[k] + glue[k] for k in ("lut4", "ff", "mult18", "dp16kd")}
        fmaxes = (roll.get("fmax_mhz"), term.get("fmax_mhz"))
        fmax = None if None in fmaxes else min(fmaxes)
        slower = term["ii"] if term["ii"] > roll["ii"] else 0
        cycles = ArrayTiming(1, horizon, stage_size, roll["ii"], roll["latency_cycles"],
                             term["latency_cycles"], terminal_ii=slower).batch_cycles(n)
        out.append({"budget": json.loads(budget), "core_latency": lat, "counts_from": source, "ii": roll["ii"],
                    **total, "lut4_pct": round(100 * total["lut4"] / device.lut4, 1),
                    "fits": all(total[k] <= getattr(device, k) for k in total), "fmax_mhz": fmax,
                    "cycles_n200": cycles, "iteration_ms_n200": round(cycles / (fmax * 1e3), 3) if fmax else None})
    return out


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", default="quadrotor")
    parser.add_argument("--stage", default="rollout", choices=["rollout", "terminal"])
    parser.add_argument("--budgets", nargs="+", type=budget_arg, default=[budget_arg("1,1,1")],
                        help="budgets as addsub,mul,cmp (e.g. 4,4,1), kind=count pairs, or 'spatial'")
    parser.add_argument("--latency", default="max", choices=["max", "default"], help="core latencies")
    parser.add_argument("--device", default="ecp5-85")
    parser.add_argument("--seeds", type=int, default=1)
    parser.add_argument("--timeout", type=float, default=None, help="seconds per nextpnr run")
    parser.add_argument("--placer", default="heap", choices=PLACERS, help="nextpnr placer (default heap)")
    parser.add_argument("--router", default="router1", choices=ROUTERS, help="nextpnr router (default router1)")
    parser.add_argument("--yosys-only", action="store_true", help="per-module synth_ecp5 counts, no placement")
    parser.add_argument("--glue", action="store_true", help="synthesise the array's non-datapath modules")
    parser.add_argument("--predict", action="store_true", help="predict the array's fit and time from --out")
    parser.add_argument("--horizon", type=int, default=25)
    parser.add_argument("--stage-size", type=int, default=25)
    parser.add_argument("--max-rollouts", type=int, default=256)
    parser.add_argument("--out", type=Path, default=REPO_ROOT / "build" / "implement_folded.jsonl")
    args = parser.parse_args(argv)
    ecp5.get_device(args.device)  # a bad device fails here, before any Verilog
    args.out.parent.mkdir(parents=True, exist_ok=True)
    if args.predict:
        rows = [json.loads(line) for line in args.out.read_text().splitlines() if line.strip()]
        for row in predict(rows, args.device, horizon=args.horizon, stage_size=args.stage_size):
            print(json.dumps(row))
        return 0
    jobs = [lambda: array_glue(args.model, args.horizon, args.stage_size, args.max_rollouts, args.device)] if args.glue \
        else [lambda b=b: implement_stage(args.model, args.stage, b, args.latency, args.device, args.seeds, args.timeout,
                                              args.yosys_only, args.stage_size, args.placer, args.router)
              for b in args.budgets]
    for job in jobs:
        row = job()
        line = json.dumps(row)
        print(line, flush=True)
        with args.out.open("a") as f:
            f.write(line + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
