"""Control quality, host vs on-chip averaging: a table from sweeps over ``averaging`` (on-chip sampling).

Run the campaign first (``make averaging-quality`` does all of this; golden engine, N = 200, seeds
1-5; the obstacle scenario weighs by the median, which only the host has, so it is flown with the
chip's weightings as well)::

    S="mppi-accel sweep --out build/sweep_avg --seeds 5 --workers 1 --set sampling_source=onchip"
    $S reach --grid averaging=host,onchip
    $S obstacle --set weighting=normalized --set h=20.0 --grid averaging=host,onchip
    $S obstacle --set weighting=lambda --grid lambda=0.3,0.6,1.0 --grid averaging=host,onchip
    $S obstacle                                    # the scenario's own median weighting, host averaging

then ``python bench/averaging_quality.py build/sweep_avg`` (several folders make one table) prints, per scenario, weighting and
averaging: success (the sweep's: no collision, final error <= 2 cm, settled within 5 cm by 5 s), the
final error of every seed and its median, the settle time's median and maximum, the normalized input
total variation and the least obstacle clearance; then, for every pair of runs that differ only in
``averaging``, the largest difference of final error and settle time over the seeds.
"""

import argparse
import json
import statistics
import sys
from pathlib import Path


def _weighting(scenario):
    w = scenario["weighting"]
    return f"lambda {scenario['lambda']:g}" if w == "lambda" else f"{w}, h {scenario['h']:g}"


def rows(sweep_dirs):
    """(scenario, weighting, averaging) -> list of (seed, metrics, success), sorted by seed, over the
    runs of every folder in ``sweep_dirs``."""
    out = {}
    for path in sorted(p for d in sweep_dirs for p in Path(d, "runs").glob("*.json")):
        run = json.loads(path.read_text())
        s = run["scenario"]
        key = (s["name"], _weighting(s), s.get("averaging", "host"))
        out.setdefault(key, []).append((run["seed"], run["metrics"], run["success"]))
    return {key: sorted(value, key=lambda r: r[0]) for key, value in sorted(out.items())}


def _settle(m):
    return float("inf") if m["settle_time_s"] is None else m["settle_time_s"]


def table(sweep_dirs):
    lines = ["| scenario | weighting | averaging | success | final error per seed (cm) | median (cm) | "
             "settle median / max (s) | input TV normalized median | least clearance (cm) |",
             "|---|---|---|---|---|---|---|---|---|"]
    data = rows(sweep_dirs)
    for (scenario, weighting, averaging), runs in data.items():
        metrics = [m for _, m, _ in runs]
        errors = [100 * m["final_error_m"] for m in metrics]
        settle = [_settle(m) for m in metrics]
        clear = [m["min_clearance_m"] for m in metrics if m["min_clearance_m"] is not None]
        tv = statistics.median(m["input_total_variation"]["total_normalized"] for m in metrics)
        least = f"{100 * min(clear):.1f}" if clear else "-"
        lines.append(f"| {scenario} | {weighting} | {averaging} | {sum(ok for _, _, ok in runs)}/{len(runs)} | "
                     f"{', '.join(f'{e:.2f}' for e in errors)} | {statistics.median(errors):.2f} | "
                     f"{statistics.median(settle):.2f} / {max(settle):.2f} | {tv:.1f} | {least} |")
    lines += ["", "| scenario | weighting | seeds | largest \\|final error host - onchip\\| (m) | "
              "largest \\|settle host - onchip\\| (s) | same success |", "|---|---|---|---|---|---|"]
    for (scenario, weighting, averaging), runs in data.items():
        other = data.get((scenario, weighting, "onchip")) if averaging == "host" else None
        if not other:
            continue
        pairs = [(a, b) for a in runs for b in other if a[0] == b[0]]
        d_err = max(abs(a[1]["final_error_m"] - b[1]["final_error_m"]) for a, b in pairs)
        d_settle = max(abs(_settle(a[1]) - _settle(b[1])) for a, b in pairs)
        same = all(a[2] == b[2] for a, b in pairs)
        lines.append(f"| {scenario} | {weighting} | {len(pairs)} | {d_err:.1e} | {d_settle:.2f} | "
                     f"{'yes' if same else 'no'} |")
    return lines


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("sweep_dir", type=Path, nargs="+", help="the --out folder(s) of the sweeps, one table")
    args = parser.parse_args(argv)
    for sweep_dir in args.sweep_dir:
        if not (sweep_dir / "runs").is_dir():
            print(f"{sweep_dir}/runs not found: run the sweep first (see --help)", file=sys.stderr)
            return 2
    print("\n".join(table(args.sweep_dir)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
