"""``mppi-accel report-stage``: what the compiled stages of a model cost (ops, latency, balancing bits).

With ``--fold addsub=4,mul=4,cmp=1`` the stages are folded onto that budget of shared units instead
(:class:`hw.dataflow.FoldedDatapath`): the report gives the initiation interval II next to its bound,
the interleave depth, the multiplexer, select-table and storage bits, and two histograms of the
operand ports: by the values each multiplexer selects among, and by the producers (units, inputs,
logic, constants) those values come from.
"""

import json


def register(sub):
    p = sub.add_parser("report-stage", help="print op counts, latency and balancing registers of each stage")
    p.add_argument("--model", default="quadrotor", help="kernel name (default quadrotor)")
    p.add_argument("--fold", metavar="BUDGET", help="fold onto shared units, e.g. addsub=4,mul=4,cmp=1 (a kind's "
                   "unit latency after @, e.g. addsub=4@4; default: the hw.fp defaults)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)


def stage_reports(model_name, fold=None):
    """Per stage, :meth:`Datapath.report` (``fold`` None) or :meth:`FoldedDatapath.report` on budget ``fold``
    (text as :meth:`hw.config.Fold.parse` reads it: a kind's unit latency after ``@``; kinds without
    one at the :mod:`hw.fp` default latencies)."""
    from hw.config import Fold
    from hw.dataflow import Datapath, FoldedDatapath
    from hw.dataflow.modulo import UNIT_KINDS
    from hw.kernel import get_model, trace_stages
    parsed = None if fold is None else Fold.parse(fold)
    model = get_model(model_name)
    rollout, terminal = trace_stages(model)
    if parsed is None:
        build = lambda g: Datapath(g)
    else:
        given = {op: lat for kind, lat in parsed.kind_latencies.items() if lat is not None for op in UNIT_KINDS[kind]}
        build = lambda g: FoldedDatapath(g, parsed.budget, given)
    return {"rollout": build(rollout).report(), "terminal": build(terminal).report()}


def run(args):
    reports = stage_reports(args.model, args.fold)
    if args.json:
        print(json.dumps({"model": args.model, **({"fold": args.fold} if args.fold else {}), **reports}, indent=2))
        return 0
    for stage, rep in reports.items():
        ops = ", ".join(f"{op} {n}" for op, n in rep["ops"].items())
        cores = sum(n for op, n in rep["ops"].items() if op in ("add", "sub", "mul", "lt", "le", "eq"))
        if args.fold:
            units = ", ".join(f"{kind} {n}" for kind, n in rep["budget"].items())
            print(f"{args.model} {stage} stage folded onto {units} units: {cores} float ops ({ops})")
            print(f"  II {rep['ii']} cycles (bound {rep['ii_bound']}), latency {rep['latency_cycles']} cycles, "
                  f"interleave {rep['interleave']} sets")
            print(f"  operand muxes {rep['mux_bits']} bits, selects {rep['select_bits']} bits, "
                  f"storage {rep['storage_bits']} bits, core latencies {rep['core_latencies']}")
            hist = lambda h: ", ".join(f"{n}: {ports}" for n, ports in h.items())
            print(f"  operand ports by values selected    {hist(rep['values_per_port'])}")
            print(f"  operand ports by producers reached  {hist(rep['producers_per_port'])}")
            continue
        print(f"{args.model} {stage} stage: {cores} float cores ({ops})")
        print(f"  latency {rep['latency_cycles']} cycles, balancing registers {rep['balance_register_bits']} bits, "
              f"core latencies {rep['core_latencies']}")
    return 0
