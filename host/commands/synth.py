"""``mppi-accel synth`` and ``mppi-accel synth-cores``: Yosys synthesis estimates for the xcu55c.

``synth --core add --latency 2`` synthesises one float core; ``synth --pipelines P --horizon H
--stage-size S`` the rollout array. ``--json`` prints one JSON object instead of the table.
With ``--json`` the object also has ``fmax_est_mhz``, a clock *estimate* for UltraScale+ from the LUT
levels (:mod:`hw.synth.estimate`), and ``rollout_steps_per_s`` (= that x rollout steps per cycle, P x K
for the array, P x K / II folded with ``--fold addsub=4,mul=4,cmp=1``). ``synth-cores`` synthesises every float core at every latency and writes ``build/synth/cores.md``.
"""

import json
import sys
from pathlib import Path

from host.commands import add_fold_option


def register(sub):
    p = sub.add_parser("synth", help="synthesise a float core or the rollout array with Yosys (UltraScale+, xcu55c)")
    what = p.add_argument_group("what to synthesise (a core, or the array's P, H and S)")
    what.add_argument("--core", metavar="OP", help="a float core: add, sub, mul, lt, le, eq")
    what.add_argument("--latency", type=int, help="the core's latency in cycles (default: the op's default)")
    what.add_argument("--pipelines", "-P", type=int, help="array: number of pipelines P")
    what.add_argument("--horizon", "-H", type=int, help="array: horizon H (K = H / S stages)")
    what.add_argument("--stage-size", "-S", type=int, help="array: rollout steps per stage S")
    what.add_argument("--max-rollouts", "-N", type=int, help="array: maximum rollouts N per run")
    add_fold_option(what)
    p.add_argument("--mode", choices=("per-module", "flat"), default="per-module",
                   help="array: each distinct module once x instance count (default), or the whole top flat")
    p.add_argument("--jobs", "-j", type=int, default=2, help="Yosys processes at once (default 2)")
    p.add_argument("--no-cache", action="store_true", help="re-run Yosys even when build/synth/cache has the result")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)
    c = sub.add_parser("synth-cores", help="per-core synthesis table (every float op and latency) to build/synth/cores.md")
    c.add_argument("--ops", default="add,sub,mul,lt,le,eq", help="comma-separated ops (default: all)")
    c.add_argument("--out", type=Path, default=Path("build/synth/cores.md"), help="markdown file to write")
    c.add_argument("--jobs", "-j", type=int, default=2, help="Yosys processes at once (default 2)")
    c.set_defaults(func=run_cores)


def _check(args):
    """Validate the argument combination before any Verilog or Yosys work."""
    array = [args.pipelines, args.horizon, args.stage_size]
    if args.core is not None:
        if any(v is not None for v in array + [args.max_rollouts, args.fold]):
            raise ValueError("give either --core (with --latency) or --pipelines/--horizon/--stage-size (and --fold), "
                             "not both")
        from hw.fp import resolve_latency
        resolve_latency(args.core, args.latency)
        return "core"
    if args.latency is not None:
        raise ValueError("--latency applies to --core only")
    if any(v is None for v in array):
        raise ValueError("give --core OP, or all of --pipelines P, --horizon H and --stage-size S")
    from hw.synth.array import check_shape
    check_shape(args.pipelines, args.horizon, args.stage_size, args.max_rollouts, args.fold)
    return "array"


def clock_estimate(result, kind):
    """``fmax_est_mhz`` (xcup, from the LUT levels: an estimate, see :mod:`hw.synth.estimate`),
    ``rollout_steps_per_cycle`` (P x K for the array, ``None`` for a core) and ``rollout_steps_per_s``."""
    from hw.synth.estimate import rollout_steps_per_s, xcup_fmax_estimate
    fmax = xcup_fmax_estimate(result["logic_levels"])
    steps = None
    if kind == "array":
        ii = result.get("ii", 1)
        steps = result["pipelines"] * result["stages"] / ii if ii > 1 else result["pipelines"] * result["stages"]
    return {"fmax_est_mhz": fmax, "fmax_est_basis": "estimate from LUT levels (hw/synth/estimate.py), not timing",
            "rollout_steps_per_cycle": steps, "rollout_steps_per_s": rollout_steps_per_s(fmax, steps)}


def run(args):
    kind = _check(args)
    if isinstance(args.jobs, bool) or args.jobs < 1:
        raise ValueError(f"--jobs must be >= 1, not {args.jobs}")
    from hw.synth.report import result_lines
    try:
        if kind == "core":
            from hw.synth.cores import synth_core
            result = synth_core(args.core, args.latency, use_cache=not args.no_cache)
            title = f"{result['core']}: binary32 {args.core} core, latency {result['latency']}"
        else:
            from hw.synth.array import synth_array
            if args.no_cache:
                raise ValueError("--no-cache is for --core; remove build/synth/cache entries to re-run an array")
            result = synth_array(args.pipelines, args.horizon, args.stage_size, args.max_rollouts, mode=args.mode,
                                 jobs=args.jobs, fold=args.fold)
            title = (f"rollout array P={args.pipelines} H={args.horizon} S={args.stage_size} "
                     f"(K={result['stages']} stages per pipeline)"
                     + (f", folded {args.fold} (II {result['ii']})" if args.fold is not None else ""))
    except (ImportError, RuntimeError) as error:
        print(f"mppi-accel synth: error: {error}", file=sys.stderr)
        return 1
    result.update(clock_estimate(result, kind))
    if args.json:
        print(json.dumps(result, sort_keys=True))
    else:
        print("\n".join(result_lines(result, title)))
    return 0


def run_cores(args):
    from hw.fp import resolve_latency
    ops = [op.strip() for op in args.ops.split(",") if op.strip()]
    if not ops:
        raise ValueError("--ops names no operation")
    for op in ops:
        resolve_latency(op, 0)
    if args.jobs < 1:
        raise ValueError(f"--jobs must be >= 1, not {args.jobs}")
    from hw.synth.cores import write_cores_markdown
    try:
        path, results = write_cores_markdown(args.out, ops=tuple(ops), jobs=args.jobs)
    except RuntimeError as error:
        print(f"mppi-accel synth-cores: error: {error}", file=sys.stderr)
        return 1
    print(path.read_text(), end="")
    print(f"wrote {path}")
    return 0
