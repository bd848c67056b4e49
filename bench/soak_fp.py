"""Soak test: 10^8 random operand pairs per float32 core on Verilator, bit-exact against the reference.

Each op's pairs are spread over every latency its core accepts (0 .. ``hw.fp.MAX_LATENCY[op]``), run
in turn through the fast harness :mod:`sim.soak` (a Verilator C++ driver fed over pipes, no Python per
cycle). Vectors come from :func:`hw.fp.vectors.mixed_pairs` (every distribution), in chunks, so memory
stays bounded; every result is compared on all 32 bits. Every driver is built first (one per op and
latency, under ``build/soak/``), then the soak runs; prints per op and latency the pairs checked,
mismatches, wall time and pairs/s, and the first mismatching pairs in hex. Exit status 1 on any mismatch.

Usage::

    .venv/bin/python bench/soak_fp.py                                   # 10^8 pairs of every op
    .venv/bin/python bench/soak_fp.py --ops add mul --pairs 2000000 --latencies 0 2
    .venv/bin/python bench/soak_fp.py --seed 7 --chunk 262144
"""

import argparse
import sys
import time

import numpy as np

from hw.fp import OPS, assert_no_flush_to_zero
from sim.soak import DEFAULT_CHUNK, build_driver, plan, soak

DEFAULT_PAIRS = 100_000_000


def parse_args(argv):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--pairs", type=int, default=DEFAULT_PAIRS,
                        help=f"random pairs per op, spread over its latencies (default {DEFAULT_PAIRS:,})")
    parser.add_argument("--ops", nargs="+", default=list(OPS), choices=OPS, metavar="OP",
                        help=f"operations to soak (default all: {' '.join(OPS)})")
    parser.add_argument("--latencies", nargs="+", type=int, default=None, metavar="L",
                        help="core latencies in cycles (default: every latency of each op, 0 .. its maximum)")
    parser.add_argument("--chunk", type=int, default=DEFAULT_CHUNK,
                        help=f"pairs per chunk sent to the simulator (default {DEFAULT_CHUNK:,})")
    parser.add_argument("--seed", type=int, default=None, help="random seed (default: fresh, printed)")
    args = parser.parse_args(argv)
    if args.pairs < 1 or args.chunk < 1:
        parser.error(f"--pairs and --chunk must be positive, not {args.pairs} and {args.chunk}")
    if args.seed is not None and args.seed < 0:
        parser.error(f"--seed must be non-negative, not {args.seed}")
    try:
        args.plan = plan(args.ops, args.pairs, args.latencies)
    except ValueError as error:
        parser.error(str(error))
    return args


def main(argv=None):
    args = parse_args(argv)
    assert_no_flush_to_zero()
    seed = args.seed if args.seed is not None else int(np.random.SeedSequence().entropy % 2**32)
    print(f"soak: {args.pairs:,} pairs per op on Verilator (C++ driver), ops {' '.join(args.ops)}, "
          f"{len(args.plan)} (op, latency) runs, chunk {args.chunk:,}, seed {seed}", flush=True)
    start = time.monotonic()
    for op, latency, _ in args.plan:
        build_driver(op, latency)
    print(f"drivers built or up to date in {time.monotonic() - start:.1f} s", flush=True)
    print(f"\n{'op':<5} {'latency':>7} {'pairs':>13} {'mismatches':>10} {'wall s':>8} {'pairs/s':>11}", flush=True)
    rows = []
    for op, latency, pairs in args.plan:
        rng = np.random.default_rng([seed, OPS.index(op), latency])
        row = soak(op, latency, pairs, rng, chunk=args.chunk)
        rows.append(row)
        print(f"{op:<5} {latency:>7} {row.pairs:>13,} {row.mismatches:>10,} {row.seconds:>8.1f} "
              f"{row.pairs_per_s:>11,.0f}", flush=True)
        for example in row.examples:
            print(f"      {example}", flush=True)
    print()
    for op in args.ops:
        mine = [row for row in rows if row.op == op]
        pairs, seconds = sum(r.pairs for r in mine), sum(r.seconds for r in mine)
        print(f"{op:<5} {'all':>7} {pairs:>13,} {sum(r.mismatches for r in mine):>10,} {seconds:>8.1f} "
              f"{pairs / seconds:>11,.0f}")
    failed = any(row.mismatches for row in rows)
    print(f"total wall time {time.monotonic() - start:.1f} s (seed {seed})")
    print("FAIL: mismatches found" if failed else "PASS: every result bit-exact")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
