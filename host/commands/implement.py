"""``mppi-accel implement``: place and route on Lattice ECP5 (Yosys ``synth_ecp5`` + nextpnr-ecp5), measured fmax.

``implement --core add --latency max`` implements one float core; ``--unit rollout`` / ``terminal`` /
``stage`` / ``pipeline`` / ``array`` the rollout array's modules for the shape ``--pipelines --horizon
--stage-size --max-rollouts`` (default P=1, H=25, S=1, N=256; giving a shape without ``--unit`` means
the array; ``--fold addsub=4,mul=4,cmp=1`` folds its datapaths). For the array the result also has
``cycles_per_batch_n200`` (start to the last cost of an N = 200 batch, from the static schedule) and
``iteration_ms_n200`` (at the median fmax). ``--seeds K`` places with seeds 1..K, ``--seed N`` with seed
N alone; the result says which seeds routed (``routed_by_seed``, ``routed_seeds``) and reports the
median and best fmax of those. A seed whose router makes no progress for ``--stall-iterations``
iterations is stopped and reported as not routed, with its least overused wire count. ``--json``
prints one JSON object as the last line. Exit status 0, or 1 when the unit does not fit the device
(the message names the resource, what it needs and what the device has), no seed routed, or a tool
failed.
"""

import json
import sys

from host.commands import add_fold_option


def register(sub):
    p = sub.add_parser("implement", help="place and route a core or an array unit on Lattice ECP5 (nextpnr): "
                                         "resources and measured fmax")
    what = p.add_argument_group("what to implement (a core, or a unit of the array's P, H, S)")
    what.add_argument("--core", metavar="OP", help="a float core: add, sub, mul, lt, le, eq")
    what.add_argument("--latency", help="the core's latency in cycles, or 'max' (default: the op's default)")
    what.add_argument("--unit", choices=("rollout", "terminal", "stage", "pipeline", "array"),
                      help="rollout / terminal datapath, a stage, a pipeline or the whole array")
    what.add_argument("--pipelines", "-P", type=int, help="array: number of pipelines P (default 1)")
    what.add_argument("--horizon", "-H", type=int, help="array: horizon H, K = H / S stages (default 25)")
    what.add_argument("--stage-size", "-S", type=int, help="array: rollout steps per stage S (default 1)")
    what.add_argument("--max-rollouts", "-N", type=int, help="array: maximum rollouts N per run (default 256)")
    what.add_argument("--model", default="quadrotor", help="kernel: quadrotor (default) or double_integrator")
    add_fold_option(what)
    p.add_argument("--device", default="ecp5-85",
                   help="ecp5-85 (LFE5U-85F, default), ecp5-45, ecp5-25, ecp5-um5g-85 (speed 8); CABGA381")
    seeds = p.add_mutually_exclusive_group()
    seeds.add_argument("--seeds", type=int, default=3, help="placement seeds 1..K; median and best fmax of the "
                       "routed ones (default 3)")
    seeds.add_argument("--seed", type=int, default=None, help="one placement seed N (instead of --seeds)")
    p.add_argument("--stall-iterations", type=int, default=None, help="router2 iterations without fewer overused "
                   "wires after which a seed is reported as not routed (default 100)")
    p.add_argument("--freq", type=float, default=None, help="clock target for nextpnr in MHz (default 250)")
    p.add_argument("--router", default="router1", help="nextpnr router: router1 (default) or router2 (converges "
                   "faster on large designs)")
    p.add_argument("--placer", default="heap", help="nextpnr placer: heap (default), static (spreads the design "
                   "over the die: routes congested arrays better) or sa")
    p.add_argument("--jobs", "-j", type=int, default=2, help="Yosys processes at once for the estimate (default 2)")
    p.add_argument("--timeout", type=float, default=None, help="seconds allowed per nextpnr run (default 7200)")
    p.add_argument("--no-cache", action="store_true", help="re-run Yosys and nextpnr even when cached")
    p.add_argument("--json", action="store_true", help="print one JSON object as the last line")
    p.set_defaults(func=run)


def _request(args):
    """Keyword arguments for :func:`hw.synth.implement.implement`, checked before any work."""
    from hw.synth.implement import DEFAULT_FREQ_MHZ, check_request
    from hw.synth.nextpnr import STALL_ITERATIONS, check_placer, check_router, check_stall
    shape = {"pipelines": args.pipelines, "horizon": args.horizon, "stage_size": args.stage_size,
             "max_rollouts": args.max_rollouts}
    if args.core is not None:
        if args.unit is not None or any(v is not None for v in shape.values()) or args.fold is not None:
            raise ValueError("give either --core (with --latency) or --unit / a shape / --fold, not both")
        unit, latency = "core", args.latency
        if latency not in (None, "max"):
            try:
                latency = int(latency)
            except ValueError:
                raise ValueError(f"--latency must be a number of cycles or 'max', not {args.latency!r}") from None
        shape = {}
    else:
        if args.latency is not None:
            raise ValueError("--latency applies to --core only")
        if args.unit is None and all(v is None for v in shape.values()):
            raise ValueError("give --core OP, or --unit (rollout, terminal, stage, pipeline, array) and/or a shape")
        unit, latency = args.unit or "array", None
        defaults = {"pipelines": 1, "horizon": 25, "stage_size": 1, "max_rollouts": 256}
        shape = {k: defaults[k] if v is None else v for k, v in shape.items()}
        shape["model"] = args.model
        shape["fold"] = args.fold
    if args.jobs < 1:
        raise ValueError(f"--jobs must be >= 1, not {args.jobs}")
    if args.timeout is not None and not args.timeout > 0:
        raise ValueError(f"--timeout must be > 0 seconds, not {args.timeout}")
    freq = DEFAULT_FREQ_MHZ if args.freq is None else args.freq
    check_router(args.router)
    check_placer(args.placer)
    stall = check_stall(STALL_ITERATIONS if args.stall_iterations is None else args.stall_iterations)
    seeds = args.seeds if args.seed is None else [args.seed]
    _, latency = check_request(unit, args.device, seeds, args.core, latency, freq_mhz=freq, **shape)
    return {"unit": unit, "device": args.device, "seeds": seeds, "op": args.core, "latency": latency,
            "freq_mhz": freq, "use_cache": not args.no_cache, "jobs": args.jobs, "timeout_s": args.timeout,
            "router": args.router, "placer": args.placer, "stall_iterations": stall, **shape}


def _seed_outcome(r, seed):
    """``"93.1 MHz"``, ``"untimed"`` or ``"not routed (131 overused wires)"``."""
    if not r["routed_by_seed"][seed]:
        overused = r["overused_by_seed"].get(seed)
        return "not routed" + ("" if overused is None else f" ({overused:,} overused wires)")
    fmax = r["fmax_by_seed"][seed]
    return "untimed" if fmax is None else f"{fmax:.1f} MHz"


def result_lines(r):
    """Readable lines of one :func:`hw.synth.implement.implement` result."""
    what = (f"{r['unit_top']}: binary32 {r['op']} core, latency {r['latency']}" if r["unit"] == "core" else
            f"{r['unit_top']}: {r['unit']} of P={r['pipelines']} H={r['horizon']} S={r['stage_size']} "
            f"N={r['max_rollouts']} ({r['model']}{', folded ' + r['fold'] if r.get('fold') else ''})")
    if not r["fits"]:
        return [what, f"  {r['message']}"]
    cp = r["critical_path"] or {}
    lines = [f"{what}, on {r['device']} ({r['part']} {r['package']} speed {r['speed']}), out of context",
             f"  LUT4        {r['lut4']:>8}   {r['lut4_pct']:.3f} %",
             f"  FF          {r['ff']:>8}   (+{r['ff_wrapper']} port registers of the out-of-context wrapper)",
             f"  MULT18X18D  {r['mult18']:>8}   ALU54B {r['alu54']}",
             f"  DP16KD      {r['dp16kd']:>8}   distributed RAM {r['lutram']}"]
    seeds = ", ".join(f"{seed}: {_seed_outcome(r, seed)}" for seed in r["fmax_by_seed"])
    lines.append(f"  routed      {r['routed_seeds']} of {len(r['seeds'])} seed(s) ({seeds}); {r['placer']}, {r['router']}")
    if r["fmax_mhz"] is None:
        lines.append("  fmax        " + ("no seed routed" if not r["routed_seeds"] else "no register-to-register path timed"))
    else:
        lines.append(f"  fmax        {r['fmax_mhz']:>8.1f} MHz median of the routed seeds, best {r['fmax_best_mhz']:.1f}; "
                     f"target {r['target_mhz']:g}")
        lines.append(f"  critical    {cp.get('total_ns', 0):>8.2f} ns = {cp.get('logic_ns', 0):.2f} logic + "
                     f"{cp.get('routing_ns', 0):.2f} routing, {cp.get('from')} -> {cp.get('to')}")
    if r.get("rollout_steps_per_s"):
        lines.append(f"  throughput  {r['rollout_steps_per_s']:.4g} rollout steps/s "
                     f"({r['rollout_steps_per_cycle']:.4g} per cycle)")
    if r.get("cycles_per_batch_n200"):
        ms = r["iteration_ms_n200"]
        lines.append(f"  iteration   {r['cycles_per_batch_n200']} cycles for N = 200 (II {r['ii']})"
                     + (f", {ms:.3f} ms at {r['fmax_mhz']:.1f} MHz" if ms else ""))
    lines.append(f"  time        {r['seconds']:.1f} s; nextpnr per seed {', '.join(f'{s:.1f}' for s in r['pnr_seconds'])} s"
                 f" ({'all cached' if r['cached'] else 'run now'}; {r['tool']})")
    return lines


def run(args):
    request = _request(args)
    from hw.synth.implement import implement
    from hw.synth.nextpnr import NextpnrError
    try:
        result = implement(**request)
    except (ImportError, RuntimeError, NextpnrError) as error:
        print(f"mppi-accel implement: error: {error}", file=sys.stderr)
        return 1
    print("\n".join(result_lines(result)))
    if args.json:
        print(json.dumps(result, sort_keys=True))
    return 0 if result["fits"] and result["routed_seeds"] else 1
