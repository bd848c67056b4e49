"""Control quality, host vs on-chip sampling: a table from a sweep over ``sampling_source``.

Run the campaign first (golden engine, N = 200, seeds 1-5, both scenarios)::

    mppi-accel sweep reach obstacle --out build/sweep_sampling --seeds 5 --grid sampling_source=host,onchip

then ``python bench/sampling_quality.py build/sweep_sampling`` prints, per scenario and sampling
source: success (no collision and final error <= 2 cm; the sweep's own summary also asks settling by
5 s), the final error of every seed and its median, the median thrust and normalized input total
variation, and the least obstacle clearance.
"""

import argparse
import json
import statistics
import sys
from pathlib import Path


def rows(sweep_dir):
    """(scenario, sampling_source) -> list of (seed, metrics), sorted by seed."""
    out = {}
    for path in sorted(Path(sweep_dir, "runs").glob("*.json")):
        run = json.loads(path.read_text())
        key = (run["metrics"]["scenario"], run["cell"]["params"].get("sampling_source", "host"))
        out.setdefault(key, []).append((run["seed"], run["metrics"]))
    return {key: sorted(value, key=lambda r: r[0]) for key, value in sorted(out.items())}


def table(sweep_dir):
    lines = ["| scenario | sampling | success (no collision, final error <= 2 cm) | final error per seed (cm) | "
             "median (cm) | thrust TV median (N) | input TV normalized median | least clearance (cm) |",
             "|---|---|---|---|---|---|---|---|"]
    for (scenario, source), runs in rows(sweep_dir).items():
        metrics = [m for _, m in runs]
        ok = sum((not m["collided"]) and m["final_error_m"] <= 0.02 for m in metrics)
        errors = [100 * m["final_error_m"] for m in metrics]
        clear = [m["min_clearance_m"] for m in metrics if m["min_clearance_m"] is not None]
        tv = [m["input_total_variation"] for m in metrics]
        least = f"{100 * min(clear):.1f}" if clear else "-"
        lines.append(f"| {scenario} | {source} | {ok}/{len(metrics)} | {', '.join(f'{e:.2f}' for e in errors)} | "
                     f"{statistics.median(errors):.2f} | {statistics.median(t['thrust_n'] for t in tv):.1f} | "
                     f"{statistics.median(t['total_normalized'] for t in tv):.1f} | {least} |")
    return lines


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("sweep_dir", type=Path, help="the --out folder of the sweep")
    args = parser.parse_args(argv)
    if not (args.sweep_dir / "runs").is_dir():
        print(f"{args.sweep_dir}/runs not found: run the sweep first (see --help)", file=sys.stderr)
        return 2
    print("\n".join(table(args.sweep_dir)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
