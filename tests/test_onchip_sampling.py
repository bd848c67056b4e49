"""On-chip sampling: SamplingParams and onchip_inputs (the golden sampler), their checks, and the
sampled rollout graph against the golden inputs."""

import numpy as np
import pytest

from host.mppi import SamplingParams, onchip_inputs
from hw.config import ArrayConfig
from hw.kernel import get_model
from hw.kernel.noise import sample
from hw.kernel.sampling import sampled_rollout_stage_fn, trace_sampled_stage

SP = SamplingParams(seed=7, batch=3, sigma=(1.0, 0.02, 0.02, 0.005), u_min=(0.0, -1.0, -1.0, -0.19),
                    u_max=(24.0, 1.0, 1.0, 0.19), color=0.0)
HOVER = np.tile(np.float32([6.6708, 0.0, 0.0, 0.0]), (25, 1))


def test_onchip_inputs_are_clipped_noise_around_the_nominal():
    cfg = ArrayConfig(sampling="onchip")
    u = onchip_inputs(cfg, SP, HOVER, 50)
    assert u.shape == (50, 25, 4) and u.dtype == np.float32
    i, t, c = np.meshgrid(np.arange(50), np.arange(25), np.arange(4), indexing="ij")
    eps = sample(7, 3, i, t, c)
    sigma, lo, hi = (np.float32(v) for v in (SP.sigma, SP.u_min, SP.u_max))
    expected = np.clip(HOVER + sigma * eps, lo, hi)
    assert np.array_equal(u.view(np.uint32), expected.view(np.uint32))
    nominal = np.full((25, 4), 0.97, np.float32)                   # near the limits: some clip
    u = onchip_inputs(cfg, SP, nominal, 200)
    assert u[..., 0].min() == 0 and u[..., 1].max() == np.float32(1.0) and np.all(u[..., 1:3] <= 1.0)
    assert np.all(u[..., 3] == np.float32(0.19)) and 0.05 < np.mean(u[..., 1] == 1) < 0.1
    # the same inputs for any shape and either sampling source, a pure function of (seed, batch, i, t, c)
    other = ArrayConfig(pipelines=3, stage_size=5, max_rollouts=300)
    assert np.array_equal(onchip_inputs(other, SP, nominal, 200)[:150], u[:150])
    assert not np.array_equal(onchip_inputs(cfg, SP.with_batch(4), nominal, 200), u)


def test_golden_is_the_sampled_graph_on_numpy():
    """The sampled stage function on numpy (the chip's graph) consumes exactly onchip_inputs: its
    costs equal the host-sampled stage's on those inputs."""
    model = get_model("quadrotor")
    graph = trace_sampled_stage(model)
    assert set(graph.inputs) == {"x", "c", "u", "p", "key", "ctr", "sp"}
    assert graph.nodes[graph.inputs["key"][0]].static and not graph.nodes[graph.inputs["ctr"][0]].static
    cfg = ArrayConfig(sampling="onchip")
    u = onchip_inputs(cfg, SP, HOVER, 8)
    x = [np.full(8, v, np.float32) for v in (0.1,) * 13]
    p = list(np.linspace(0.5, 2.0, model.params.size, dtype=np.float32))
    sp = [np.float32(v) for v in SP.sigma + SP.u_min + SP.u_max]
    fn = sampled_rollout_stage_fn(model)
    for t in (0, 24):
        out = fn(x, [np.zeros(8, np.float32)], list(HOVER[t]), p, [np.uint32(7), np.uint32(3)],
                 [np.arange(8, dtype=np.uint32), np.full(8, t, np.uint32)], sp)
        ref_x, ref_cost = model.step(x, [u[:, t, k] for k in range(4)], p)
        assert all(np.array_equal(a.view(np.uint32), b.view(np.uint32)) for a, b in zip(out["x_next"], ref_x))
        assert np.array_equal(out["c_next"][0], np.float32(0) + ref_cost)


@pytest.mark.parametrize("kwargs, error, message", [
    (dict(sigma=(1.0, 0.0, 0.02, 0.005)), ValueError, "sigma must be > 0.*0.0"),
    (dict(sigma=(1.0, -0.1, 0.02, 0.005)), ValueError, "sigma must be > 0.*-0.1"),
    (dict(sigma=(1.0, float("nan"), 0.02, 0.005)), ValueError, "sigma must be finite.*nan"),
    (dict(sigma=(float("inf"), 0.02, 0.02, 0.005)), ValueError, "sigma must be finite.*inf"),
    (dict(sigma=(1e-50, 0.02, 0.02, 0.005)), ValueError, "0 in float32"),
    (dict(u_min=(0.0, 2.0, -1.0, -0.19)), ValueError, r"u_min\[1\] = 2.0 is above u_max\[1\] = 1.0"),
    (dict(u_max=(24.0, 1.0, 1.0, float("inf"))), ValueError, "u_max must be finite.*inf"),
    (dict(u_max=(24.0, 1.0, 1.0)), ValueError, "one value per channel each, not 4, 4, 3"),
    (dict(color=1.0), ValueError, "color must be a number in \\[0, 1\\), not 1.0"),
    (dict(color=-0.1), ValueError, "color must be a number in \\[0, 1\\), not -0.1"),
    (dict(color=0.5), ValueError, "colored noise is not built"),
    (dict(seed=-1), ValueError, "seed -1 outside the counter's range"),
    (dict(seed=2 ** 32), ValueError, "seed 4294967296 outside the counter's range"),
    (dict(batch=2 ** 32), ValueError, "batch 4294967296 outside"),
    (dict(batch=1.5), TypeError, "batch must be an integer, not 1.5"),
])
def test_sampling_params_refuse_bad_values(kwargs, error, message):
    with pytest.raises(error, match=message):
        SamplingParams(**(dict(seed=7, batch=3) | kwargs))


def test_onchip_inputs_refuse_bad_arguments():
    cfg = ArrayConfig(max_rollouts=64, sampling="onchip")
    for nominal, error, message in [(HOVER.astype(np.float64), TypeError, "nominal must be float32, not float64"),
                                    (HOVER[:24], ValueError, r"shape \(25, 4\), not \(24, 4\)"),
                                    (HOVER.tolist(), TypeError, "numpy float32 array"),
                                    (np.where(np.arange(4) == 2, np.nan, HOVER).astype(np.float32), ValueError,
                                     r"nominal\[0, 2\] = .*nan is not finite")]:
        with pytest.raises(error, match=message):
            onchip_inputs(cfg, SP, nominal, 8)
    for n in (0, 65, 2.0):
        with pytest.raises(ValueError, match=f"n = {n!r} rollouts"):
            onchip_inputs(cfg, SP, HOVER, n)
    with pytest.raises(ValueError, match="SamplingParams has 4 channels; model 'double_integrator' has 2"):
        onchip_inputs(ArrayConfig(model="double_integrator", horizon=25), SP, HOVER, 8)
    with pytest.raises(ValueError, match="ArrayConfig sampling 'device' unknown"):
        ArrayConfig(sampling="device")
    assert ArrayConfig(sampling="onchip").tag.endswith("_quadrotor_onchip") and ArrayConfig().tag.endswith("_quadrotor")
