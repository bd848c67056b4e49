"""``mppi-accel sweep SCENARIO [SCENARIO ...] --out DIR``: a Monte-Carlo campaign on dask.distributed.

Runs every scenario x grid cell (``--grid KEY=V1,V2,...``, Cartesian product) x seed 1..K
(``--seeds K``; seed k is the MPPI sampler's, the plant disturbances' and the variant's seed), with
``--set`` values on every run and ``--randomize target|obstacle`` variants
(:mod:`host.sweep.variants`). Executes on a new LocalCluster of ``--workers`` processes, or on an
existing scheduler (``--scheduler tcp://HOST:PORT``; its workers need this package installed and
OUT on a file system the client writes: records are written by the client). Writes
``OUT/runs/<run-id>.json`` per finished run, ``OUT/failures/<run-id>.json`` per run that failed
twice, then ``OUT/summary.json``, ``OUT/summary.md`` and ``OUT/success.png`` over every run in OUT.
The same command again skips the finished runs.
"""

from pathlib import Path

ENGINE_HELP = "rollout engine: golden (numpy, default), verilator or icarus (the RTL in simulation)"


def register(sub):
    p = sub.add_parser("sweep", help="Monte-Carlo campaign over seeds, a grid and variants (dask.distributed)")
    p.add_argument("scenarios", nargs="+", metavar="SCENARIO", help="scenario files or names (reach, obstacle)")
    p.add_argument("--out", type=Path, required=True, help="campaign folder (runs/, failures/, summary.*)")
    p.add_argument("--seeds", type=int, default=1, metavar="K", help="seeds 1..K per cell (default 1)")
    p.add_argument("--grid", action="append", default=[], metavar="KEY=V1,V2,...",
                   help="a grid axis over a scenario field (e.g. rollouts=50,100,200); repeatable")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", dest="overrides",
                   help="a scenario field for every run (e.g. plant.mass_scale=1.1); repeatable")
    p.add_argument("--randomize", action="append", default=[], metavar="WHAT",
                   help="target or obstacle: a seeded random variant per run; repeatable")
    p.add_argument("--engine", default="golden", help=ENGINE_HELP)
    where = p.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, default=2, metavar="W", help="LocalCluster worker processes (default 2)")
    where.add_argument("--scheduler", metavar="ADDRESS", help="an existing Dask scheduler, tcp://HOST:PORT")
    p.add_argument("--worker-memory", default="4GiB", help="memory limit per LocalCluster worker (default 4GiB)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args):
    from host.closed_loop import check_engine_name
    from host.scenario import parse_overrides
    from host.sweep import expand_runs, open_client, parse_grid, run_campaign, write_summary
    from host.sweep.summary import summary_markdown
    check_engine_name(args.engine)
    if args.seeds < 1:
        raise ValueError(f"--seeds must be >= 1, not {args.seeds}")
    runs = expand_runs(args.scenarios, range(1, args.seeds + 1), grid=parse_grid(args.grid),
                       overrides=parse_overrides(args.overrides), randomize=args.randomize, engine=args.engine)
    with open_client(workers=args.workers, scheduler=args.scheduler,
                     memory_limit=args.worker_memory) as (client, executor):
        done = run_campaign(runs, args.out, client, engine=args.engine, progress=not args.quiet)
    cells = write_summary(args.out, executor, campaign={
        "command": ["mppi-accel", "sweep", *args.scenarios, "--seeds", str(args.seeds),
                    *(f"--grid={g}" for g in args.grid), *(f"--set={s}" for s in args.overrides),
                    *(f"--randomize={r}" for r in args.randomize), "--engine", args.engine],
        **done})
    print(summary_markdown(cells), end="")
    print(f"{done['executed']} runs executed ({len(done['failed'])} failed), {done['skipped']} already done, "
          f"in {done['wall_time_s']:.1f} s on {executor['workers']} workers ({executor['kind']}); "
          f"summary in {args.out / 'summary.md'}")
    return 0
