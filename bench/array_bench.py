"""Throughput of the rollout array for the paper's Table I shapes, on Verilator.

For each (P, K, S) with H = K * S = 25 and a batch of N = 200 rollouts: cycles from ``start`` to the
last cost (the bridge counts them; the output drains at one cost per cycle alongside) beside the static
schedule's count (:meth:`hw.rollout.timing.ArrayTiming.batch_cycles`), rollouts per cycle, the Verilator build time and simulated cycles per wall-clock second for the whole batch
(host loads + compute). Every batch's costs are also checked against the golden model. Writes a
markdown table to build/bench/array.md (and prints it).

    .venv/bin/python bench/array_bench.py [--rollouts 200] [--shapes 1,25,1 5,25,1 ...] [--fold addsub=4,mul=4,cmp=1]

``--fold`` folds every shape's datapaths on that budget (:class:`hw.config.Fold`).
"""

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from hw.config import ArrayConfig            # noqa: E402
from host.commands import parse_fold         # noqa: E402
from host.engines import GoldenEngine        # noqa: E402
from host.mppi import CostParams             # noqa: E402
from sim.engines import RTLEngine            # noqa: E402

PAPER_SHAPES = [(1, 25, 1), (5, 25, 1), (2, 5, 5), (10, 1, 25), (14, 1, 25)]


def shape(text):
    p, k, s = (int(v) for v in text.split(","))
    return p, k, s


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rollouts", type=int, default=200)
    ap.add_argument("--shapes", type=shape, nargs="+", default=PAPER_SHAPES, help="P,K,S triples")
    ap.add_argument("--out", type=Path, default=Path("build/bench/array.md"))
    ap.add_argument("--fold", type=parse_fold, default=None, metavar="BUDGET",
                    help="fold every shape on this budget, e.g. addsub=4,mul=4,cmp=1 (default: spatial)")
    args = ap.parse_args(argv)
    if args.rollouts < 1:
        raise SystemExit(f"--rollouts must be >= 1, not {args.rollouts}")
    configs = [ArrayConfig(pipelines=p, horizon=k * s, stage_size=s, max_rollouts=max(args.rollouts, p), fold=args.fold)
               for p, k, s in args.shapes]                                # every shape checked before any build
    rng = np.random.default_rng(0)
    rows = ["| P | K | S | fold | II | N | cycles / batch (schedule) | rollouts / cycle (measured, P/(S II)) | "
            "Verilator build s | simulated cycles / s | mismatches |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    for (p, k, s), cfg in zip(args.shapes, configs):
        u = (np.array([6.67, 0, 0, 0], np.float32)
             + rng.normal(0, 0.5, (args.rollouts, cfg.horizon, 4)).astype(np.float32)).astype(np.float32)
        x0 = np.array([0, 0, 0, 0, 0, 0, 1, 0, 0, 0, 0, 0, 0], np.float32)
        params = CostParams.default((0.5, 0.5, 0.5))
        t0 = time.monotonic()
        with RTLEngine(cfg, "verilator") as engine:
            built = time.monotonic() - t0
            t1 = time.monotonic()
            j = engine.costs(x0, u, params)
            wall = time.monotonic() - t1
            compute = engine.last_cycles
        total = compute + engine.design.load_cycles(args.rollouts) + 1      # + the start pulse
        bad = int(np.sum(j.view(np.uint32) != GoldenEngine(cfg).costs(x0, u, params).view(np.uint32)))
        timing = engine.design.timing
        rows.append(f"| {p} | {k} | {s} | {cfg.fold or 'spatial'} | {timing.ii} | {args.rollouts} | {compute} "
                    f"({timing.batch_cycles(args.rollouts)}) | {args.rollouts / compute:.4f} "
                    f"({timing.rollouts_per_cycle:.4f}) | {built:.0f} | {total / wall:,.0f} | {bad} |")
        print(rows[-1], flush=True)
    table = "\n".join(rows)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(table + "\n")
    print(table)
    return 0


if __name__ == "__main__":
    sys.exit(main())
