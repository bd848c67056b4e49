"""Yosys estimate (``synth_xilinx -family xcup``, pre-layout) of folded stage datapaths beside the spatial one.

Each datapath is emitted with its cores as once-emitted modules (as the simulators get it) and
synthesised module by module (:func:`hw.synth.synthesize`, results cached under build/synth/cache):
the datapath's own logic (operand multiplexers, select tables, storage chains) once, each core
module times its instance count.

Usage::

    .venv/bin/python bench/fold_synth.py                        # quadrotor rollout: spatial, 1,1,1 and 4,4,1
    .venv/bin/python bench/fold_synth.py --stage terminal --budgets 1,1,1 --no-spatial
"""

import argparse
import json
import sys
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO_ROOT))

from hw.dataflow import parse_budget                   # noqa: E402
from hw.kernel import get_model, trace_stages          # noqa: E402
from hw.synth import synthesize                        # noqa: E402
from hw.synth.hierarchy import units_from_hierarchy    # noqa: E402
from sim.datapath import hierarchical_datapath         # noqa: E402


def synth_stage(model_name, stage, budget, jobs, latencies=None):
    """:func:`hw.synth.synthesize` result of one stage datapath (``budget`` None: spatial).

    ``latencies``: core latency per op (default: the ``hw.fp`` defaults); the name then ends ``_lat``
    and the latencies of add and mul (``_lat10_11`` at the maximum).
    """
    graph = trace_stages(get_model(model_name))[0 if stage == "rollout" else 1]
    tag = "spatial" if budget is None else "fold_" + "_".join(str(budget[k]) for k in ("addsub", "mul", "cmp"))
    if latencies:
        tag += f"_lat{latencies['add']}_{latencies['mul']}"
    name = f"{model_name}_{stage}_{tag}"
    datapath, library = hierarchical_datapath(graph, name, latencies=latencies, budget=budget)
    files = library.write(REPO_ROOT / "build" / "verilog" / "fold_synth" / name)
    result = synthesize(units_from_hierarchy(files, name), mode="per-module", jobs=jobs)
    extra = {} if budget is None else {k: getattr(datapath, k) for k in
                                       ("ii", "ii_bound", "latency", "interleave", "mux_bits", "storage_bits")}
    return {"name": name, "luts": result["luts"], "ffs": result["ffs"], "dsps": result["dsps"],
            "carry4": result["carry4"], "lut_pct": result["lut_pct"], "yosys_s": result["timings_s"]["yosys"],
            **extra}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", default="quadrotor")
    parser.add_argument("--stage", default="rollout", choices=["rollout", "terminal"])
    parser.add_argument("--budgets", nargs="+", default=["addsub=1,mul=1,cmp=1", "addsub=4,mul=4,cmp=1"])
    parser.add_argument("--no-spatial", action="store_true", help="skip the spatial datapath")
    parser.add_argument("--jobs", "-j", type=int, default=1)
    args = parser.parse_args(argv)
    budgets = [parse_budget(b) for b in args.budgets]
    for budget in ([] if args.no_spatial else [None]) + budgets:
        print(json.dumps(synth_stage(args.model, args.stage, budget, args.jobs)), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
