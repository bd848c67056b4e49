"""Bytes on the link per control step, each direction, for the three host/chip splits (a Markdown table).

``python bench/link_bytes.py [--horizon 25] [--n 200 2000]``: from :func:`host.link.link_bytes`, which
counts the register writes, input beats and stream beats of the AXI top's register map
(:mod:`hw.bus.regmap`) for the quadrotor; ``tests/test_onchip_averaging_host.py`` checks it against
what the controller hands the engine.
"""

import argparse
import sys

from host.link import LINK_MODES, link_bytes
from hw.config import ArrayConfig


def table(horizon, ns):
    lines = ["| mode | N | host -> chip (B) | of which | chip -> host (B) |", "|---|---:|---:|---|---:|"]
    for mode in LINK_MODES:
        for n in ns:
            b = link_bytes(ArrayConfig(horizon=horizon, stage_size=1, max_rollouts=n), mode, n)
            parts = " + ".join(f"{k} {v}" for k, v in b.to_chip.items())
            lines.append(f"| {mode.replace('_', ' ')} | {n} | {b.to_chip_total:,} | {parts} | {b.from_chip_total:,} |")
    return lines


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--horizon", type=int, default=25)
    parser.add_argument("--n", type=int, nargs="+", default=[200, 2000])
    args = parser.parse_args(argv)
    print("\n".join(table(args.horizon, args.n)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
