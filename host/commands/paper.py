"""``mppi-accel paper``: the paper's comparison, a "GPU" with N = 2000 against the accelerator with N = 200.

Both scenarios (``reach``, ``obstacle``), H = 25, model step 0.02 s, same seed and settings; the GPU
side runs on the golden engine, the accelerator side on ``--engine`` (default verilator; golden to
make it fast: both engines give the same bits). Writes into ``--out`` (default ``build/paper``):
``<scenario>_trajectory_3d.png``, ``<scenario>_position.png``, ``<scenario>_inputs.png`` (GPU left,
accelerator right, like the paper's Figs. 3-5), ``metrics.md`` and ``metrics.json``, and each
flight's records in ``<scenario>_<system>/``.

Timing (``--timing``):

``equal``
    Both systems update every 0.02 s with no latency: only N differs.
``paper`` (default)
    The paper argues that, "assuming the computation time of a single rollout iteration to be at most
    ten times slower on our accelerator than on a GPU (taking data transfer into account)", the
    pipelined accelerator still wins, because its pipeline takes a new rollout every iteration while
    a GPU thread runs its rollout's H = 25 iterations one after the other. We model the consequence,
    not the clock: both systems run at the kernel's 0.02 s control period (the model step is compiled
    into the RTL and the warm start shifts by one model step, so a different period would change the
    controller, not only its timing); the GPU needs its whole period for a batch, so its command
    reaches the actuators one period (0.02 s) after the measurement, while the accelerator's pipeline
    returns its batch within a small part of the period, modelled as no latency. This is an
    assumption, not a measurement; :data:`TIMINGS` holds it, and ``run --set timing.*`` flies others.
"""

import json
from pathlib import Path

#: --timing -> system -> (control period s, compute latency s).
TIMINGS = {
    "equal": {"gpu": (0.02, 0.0), "accel": (0.02, 0.0)},
    "paper": {"gpu": (0.02, 0.02), "accel": (0.02, 0.0)},
}
#: system -> (rollouts N, title).
SYSTEMS = {"gpu": (2000, "GPU-style, N = 2000"), "accel": (200, "accelerator, N = 200")}
SCENARIOS = ("reach", "obstacle")
HORIZON = 25
FIXED = ("rollouts", "horizon", "timing.control_period_s", "timing.compute_latency_s")


def register(sub):
    p = sub.add_parser("paper", help="the paper's comparison: N = 2000 (GPU, golden) vs N = 200 (accelerator), "
                                     "both scenarios, figures and a metrics table into build/paper/")
    p.add_argument("--engine", default="verilator",
                   help="engine of the accelerator side: verilator (default), icarus or golden")
    p.add_argument("--timing", default="paper", help="equal or paper (default; see `mppi-accel paper --help`)")
    p.add_argument("--out", type=Path, default=Path("build/paper"), help="output folder (default build/paper)")
    p.add_argument("--scenarios", default=",".join(SCENARIOS), help="comma-separated (default reach,obstacle)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", dest="overrides",
                   help="override a scenario field for every flight (not N, H or timing); repeatable")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=run)


def _plan(args):
    """Every flight, validated before the first one starts: list of (scenario, system, engine, Scenario, cfg)."""
    from host.closed_loop import check_engine_name
    from host.scenario import parse_overrides
    from .run import prepare
    check_engine_name(args.engine)
    if args.timing not in TIMINGS:
        raise ValueError(f"unknown --timing {args.timing!r}; expected one of {', '.join(TIMINGS)}")
    user = parse_overrides(args.overrides)
    for key in FIXED:
        if key in user:
            raise ValueError(f"--set {key}: the comparison fixes {', '.join(FIXED)}; use `mppi-accel run` to vary it")
    plan = []
    for name in [s.strip() for s in args.scenarios.split(",") if s.strip()]:
        for system, (n, _) in SYSTEMS.items():
            period, latency = TIMINGS[args.timing][system]
            sets = dict(user, **{"rollouts": n, "horizon": HORIZON, "timing.control_period_s": period,
                                 "timing.compute_latency_s": latency})
            engine = "golden" if system == "gpu" else args.engine
            scenario, cfg = prepare(name, engine, sets)
            plan.append((name, system, engine, scenario, cfg))
    if not plan:
        raise ValueError("--scenarios: no scenario named")
    return plan


def _row(m):
    def num(value, fmt):
        return "-" if value is None else format(value, fmt)
    tv = m["input_total_variation"]
    return (f"| {m['scenario']} | {m['system']} | {m['engine']} | {m['N']} | {m['control_period_s']:g} / "
            f"{m['compute_latency_s']:g} | {m['final_error_m']:.4f} | {num(m['settle_time_s'], '.2f')} | "
            f"{m['rms_error_last5s_m']:.4f} | {num(m['min_clearance_m'], '.3f')} | {'yes' if m['collided'] else 'no'} | "
            f"{tv['thrust_n']:.1f} | {tv['tau_x_nm'] + tv['tau_y_nm'] + tv['tau_z_nm']:.2f} | "
            f"{m['nonfinite_costs']} | {m['wall_time_s']:.1f} |")


def metrics_table(all_metrics, timing):
    """The comparison as a markdown table."""
    head = ("| scenario | system | engine | N | period / latency (s) | final error (m) | settle < 5 cm (s) | "
            "RMS error last 5 s (m) | min clearance (m) | collided | TV thrust (N) | TV torques (N m) | "
            "non-finite J | wall (s) |")
    lines = [f"# MPPI: GPU-style N = 2000 vs accelerator N = 200 (H = {HORIZON}, dt = 0.02 s, timing `{timing}`)",
             "", head, "|" + "---|" * (head.count("|") - 1)]
    lines += [_row(m) for m in all_metrics]
    lines += ["", "settle: time after which the position error stays below 5 cm (- = never). TV: total variation "
              "of the commands, sum over steps of |u_k - u_k-1|. Clearance: distance from the vehicle centre to "
              "the raw box minus the radius (- = no obstacle)."]
    return "\n".join(lines) + "\n"


def run(args):
    from host.plots import save_comparison_figures
    from .run import fly_and_score, summary, write_records
    plan = _plan(args)
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    all_metrics, flights = [], {}
    for name, system, engine, scenario, cfg in plan:
        flight, metrics = fly_and_score(scenario, cfg, engine, progress=not args.quiet, label=f"{name} {system}")
        metrics["system"] = system
        write_records(flight, metrics, scenario, out / f"{name}_{system}")
        print(summary(metrics))
        all_metrics.append(metrics)
        flights.setdefault(name, []).append((f"{name}: {SYSTEMS[system][1]} ({engine})", flight, scenario))
    for name, runs in flights.items():
        save_comparison_figures([(t, f) for t, f, _ in runs], runs[0][2], out, prefix=f"{name}_",
                                vehicle=runs[0][1].vehicle)
    (out / "metrics.json").write_text(json.dumps({"timing": args.timing, "flights": all_metrics}, indent=2) + "\n")
    (out / "metrics.md").write_text(metrics_table(all_metrics, args.timing))
    print(metrics_table(all_metrics, args.timing))
    print(f"wrote figures, metrics.md and metrics.json into {out}")
    return 0
