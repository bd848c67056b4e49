#!/bin/sh
# The Monte-Carlo campaign behind docs/figures/sweep_*: reach and obstacle, fixed and randomized,
# N in {50, 100, 200, 2000}, seeds 1..SEEDS (golden engine), a plant-mismatch column at N = 200
# (mass +10 %, inertia +20 %, 0.3 N wind along +x), gusts (a random 0.2 N force per axis and
# control period) and inertia +20 % alone on the randomized obstacle at N = 200, and N = 200 for
# seeds 1..VSEEDS on Verilator (the four N = 200 cells and the randomized obstacle with mismatch,
# where the observer's dv_ext reaches the chip).
# Run from the repository root:   sh docs/figures/sweep.sh [golden] [verilator]
# Resumable: run again (with more SEEDS, say) and only the missing runs fly. WORKERS=1 by default.
set -e
BIN=${BIN:-.venv/bin}
SEEDS=${SEEDS:-20}
VSEEDS=${VSEEDS:-3}
WORKERS=${WORKERS:-1}
OUT=${OUT:-build/sweep}
FIG=docs/figures
GRID="--grid rollouts=50,100,200,2000"
MISMATCH="--set rollouts=200 --set plant.mass_scale=1.1 --set plant.inertia_scale=1.2 --set plant.force_n=[0.3,0,0]"
GUSTS="--set rollouts=200 --set plant.random_force_std_n=0.2"
INERTIA="--set rollouts=200 --set plant.inertia_scale=1.2"
SWEEP="$BIN/mppi-accel sweep --workers $WORKERS --quiet"
PARTS=${*:-golden verilator}

for part in $PARTS; do
  case $part in
  golden)
    # the randomized obstacle and the mismatch column first: they are what an interrupted run should have
    $SWEEP obstacle --randomize obstacle --out $OUT/golden --seeds $SEEDS $GRID
    $SWEEP reach obstacle --out $OUT/golden --seeds $SEEDS $MISMATCH
    $SWEEP reach --randomize target --out $OUT/golden --seeds $SEEDS $MISMATCH
    $SWEEP obstacle --randomize obstacle --out $OUT/golden --seeds $SEEDS $MISMATCH
    $SWEEP obstacle --randomize obstacle --out $OUT/golden --seeds $SEEDS $GUSTS
    $SWEEP obstacle --randomize obstacle --out $OUT/golden --seeds $SEEDS $INERTIA
    $SWEEP reach obstacle --out $OUT/golden --seeds $SEEDS $GRID
    $SWEEP reach --randomize target --out $OUT/golden --seeds $SEEDS $GRID
    mkdir -p $FIG
    cp $OUT/golden/summary.md $FIG/sweep_golden.md
    cp $OUT/golden/summary.json $FIG/sweep_golden.json
    cp $OUT/golden/success.png $FIG/sweep_success.png
    ;;
  verilator)
    # breadth first (seed 1 of every cell, then 2, ...): a Verilator flight takes minutes
    V="--engine verilator --set rollouts=200"
    for k in $(seq 1 $VSEEDS); do
      $SWEEP reach obstacle --out $OUT/verilator --seeds $k $V
      $SWEEP reach --randomize target --out $OUT/verilator --seeds $k $V
      $SWEEP obstacle --randomize obstacle --out $OUT/verilator --seeds $k $V
      $SWEEP obstacle --randomize obstacle --out $OUT/verilator --seeds $k $MISMATCH --engine verilator
    done
    mkdir -p $FIG
    cp $OUT/verilator/summary.md $FIG/sweep_verilator.md
    cp $OUT/verilator/summary.json $FIG/sweep_verilator.json
    ;;
  *) echo "sweep.sh: unknown part $part (golden, verilator)" >&2; exit 2 ;;
  esac
done
