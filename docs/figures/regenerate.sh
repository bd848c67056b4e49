#!/bin/sh
# Regenerate the flight figures and tables in docs/figures/ (golden engine, ~90 s on one core; the other
# files and their commands: docs/figures/README.md). Run from the repository root:
#   sh docs/figures/regenerate.sh
# The flights are deterministic (fixed seeds); only the wall times in the tables and metrics.json vary.
set -e
BIN=${BIN:-.venv/bin}
FIG=docs/figures
$BIN/mppi-accel paper --engine golden --timing equal --out build/paper_equal --quiet
$BIN/mppi-accel paper --engine golden --timing paper --out build/paper --quiet
$BIN/mppi-accel run reach --engine golden --out build/runs/reach --quiet
$BIN/mppi-accel run obstacle --engine golden --out build/runs/obstacle --quiet
mkdir -p $FIG
for timing in equal paper; do
    src=build/paper; [ $timing = equal ] && src=build/paper_equal
    for s in reach obstacle; do
        for f in trajectory_3d position inputs; do cp $src/${s}_$f.png $FIG/paper_timing-${timing}_${s}_$f.png; done
    done
    cp $src/metrics.md $FIG/paper_timing-${timing}_metrics.md
done
for s in reach obstacle; do
    for f in trajectory_3d position inputs; do cp build/runs/$s/$f.png $FIG/${s}_$f.png; done
    cp build/runs/$s/metrics.json $FIG/${s}_metrics.json
done
# The area/throughput figure (Yosys xcup, ~20 min uncached; not part of the ~90 s above):
#   .venv/bin/python bench/area_throughput.py      (or make area-throughput)
