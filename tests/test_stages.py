"""Both stages of both models, RTL against the golden model on all 32 bits of every output."""

import numpy as np
import pytest

from hw.fp import assert_no_flush_to_zero
from hw.kernel import DoubleIntegrator, Quadrotor
from sim.stage_check import stage_mismatches

assert np.finfo(np.float32).smallest_subnormal != 0
assert_no_flush_to_zero()

MODELS = {"quadrotor": Quadrotor(), "double_integrator": DoubleIntegrator()}
# 2,000 quadrotor vectors on Verilator: each row reaches every core of the datapath, whose cores
# alone get 2e5 pairs per op and a 1e8 soak (tests/test_fp.py, bench/soak.py); 10,000 took 1.8 s more.
# Icarus (its 4-state semantics, not more coverage) runs the quadrotor rollout stage at 23 vectors/s:
# 300 vectors take 15 s, 1,000 took 44 s.
COUNTS = {("quadrotor", "verilator"): 2_000, ("quadrotor", "icarus"): 300,
          ("double_integrator", "verilator"): 2_000, ("double_integrator", "icarus"): 500}


@pytest.mark.parametrize("simulator", ["verilator", "icarus"])
@pytest.mark.parametrize("stage", ["rollout", "terminal"])
@pytest.mark.parametrize("model_name", list(MODELS))
def test_stage_bit_exact(model_name, stage, simulator, record_property):
    model = MODELS[model_name]
    n = COUNTS[model_name, simulator]
    rng = np.random.default_rng([7, n, len(stage)])
    mismatches, specials = stage_mismatches(model, stage, simulator, n, rng, f"{model_name}_{stage}_dp")
    print(f"{model_name} {stage} on {simulator}: {n} vectors, {specials} inf/NaN outputs, {mismatches} mismatching rows")
    assert mismatches == 0
    assert specials > 0
    record_property("vectors", (f"{simulator} {model_name} {stage} stage", n))          # the special cases really reached the outputs
