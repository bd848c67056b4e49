"""Folded stages against the golden model at the issue's counts: all 32 bits of every output.

For each budget, the folded rollout and terminal stages of a model are built for each simulator and
fed the stage vectors of ``hw/kernel/vectors.py`` (inf/NaN, zeros, subnormals, box faces mixed
in), one vector every ``ii`` cycles. Prints, per run, vectors, inf/NaN outputs, mismatching rows and
wall time; exit status 1 on any mismatch. The test suite runs a smaller set (``tests/test_fold.py``).

Usage::

    .venv/bin/python bench/fold_bit_exact.py                  # quadrotor, 10,000 Verilator / 1,000 Icarus
    .venv/bin/python bench/fold_bit_exact.py --budgets 1,1,1 8,8,2 --simulators verilator --vectors 2000
"""

import argparse
import sys
import time

import numpy as np

from hw.kernel import MODELS
from sim.stage_check import stage_mismatches

COUNTS = {"verilator": 10_000, "icarus": 1_000}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", default="quadrotor", choices=["quadrotor", "double_integrator"])
    parser.add_argument("--budgets", nargs="+", default=["1,1,1", "4,4,1", "16,16,2"],
                        help="addsub,mul,cmp units per budget (default 1,1,1 4,4,1 16,16,2)")
    parser.add_argument("--simulators", nargs="+", default=["verilator", "icarus"])
    parser.add_argument("--stages", nargs="+", default=["rollout", "terminal"])
    parser.add_argument("--vectors", type=int, help="vectors per run (default 10,000 Verilator, 1,000 Icarus)")
    args = parser.parse_args(argv)
    failed = 0
    for text in args.budgets:
        units = tuple(int(v) for v in text.split(","))
        for simulator in args.simulators:
            for name in args.stages:
                n = args.vectors or COUNTS[simulator]
                start = time.monotonic()
                rng = np.random.default_rng([23, n, len(name), *units])
                budget = dict(zip(("addsub", "mul", "cmp"), units))
                mismatches, specials = stage_mismatches(MODELS[args.model](), name, simulator, n, rng,
                                                        f"{args.model}_{name}_fold_{text.replace(',', '_')}",
                                                        budget=budget)
                print(f"{args.model} {name} folded {units} on {simulator}: {n} vectors, {specials} inf/NaN outputs, "
                      f"{mismatches} mismatching rows, {time.monotonic() - start:.0f} s", flush=True)
                failed += mismatches > 0 or specials == 0
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
