"""On-chip MPPI arithmetic (hw.mppi): exp, reciprocal, weights, the weighted average and
GoldenEngine.mppi_step; the exp / reciprocal / weight datapath RTL against golden on all 32 bits."""

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from hw.config import ArrayConfig
from hw.dataflow import Datapath, schedule, trace
from hw.kernel.golden import eval_stage
from hw.mppi import exp, reciprocal
from hw.mppi.average import ACC_INTERLEAVE, mppi_reduce, weighted_average
from hw.mppi.vectors import MATH_INPUTS, math_fn, math_vectors
from hw.mppi.weights import WEIGHT_INPUTS, batch_weights, cost_extrema, weight_fn

F32 = lambda *v: np.array(v, dtype=np.float32)


def _bench():
    path = Path(__file__).resolve().parent.parent / "bench" / "mppi_math_accuracy.py"
    spec = importlib.util.spec_from_file_location("mppi_math_accuracy", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_exp_reciprocal_accuracy_quick():
    """100,000 points per domain of the benchmark: exp within 1 ulp, reciprocal within 0.76 ulp."""
    bench = _bench()
    for name, fn, reference, x in bench.domains(100_000, np.random.default_rng(5)):
        stats = bench.measure(fn, reference, x)
        assert stats["max_ulp"] < (1.0 if fn is exp else 0.76), (name, stats)
        assert stats["units_from_correctly_rounded"][">2"] == 0 and stats["units_from_correctly_rounded"]["2"] == 0
        assert stats["overflow_all_inf"] and stats["nan_results"] == 0, (name, stats)


def test_exp_reciprocal_specials():
    with np.errstate(all="ignore"):
        e = exp(F32(0.0, -0.0, -np.inf, np.inf, np.nan, -1e30, 1e30, -104.0, 88.8))
        r = reciprocal(F32(0.0, -0.0, np.inf, -np.inf, np.nan, 1.0, -4.0, 2.0 ** -149, 2.0 ** 127))
    assert e.view(np.uint32).tolist() == [0x3F800000, 0x3F800000, 0, 0x7F800000, 0x7FC00000, 0, 0x7F800000, 0,
                                          0x7F800000]
    assert r.view(np.uint32).tolist() == [0x7F800000, 0xFF800000, 0, 0x80000000, 0x7FC00000, 0x3F800000,
                                          0xBE800000, 0x7F800000, 0x00400000]


def test_weights_special_batches():
    w, j_min, j_max, finite = batch_weights(F32(5.0, np.inf, 3.0, np.nan, 3.0, -np.inf, 9.0), h=20.0)
    assert (j_min, j_max, finite) == (3.0, 9.0, 4)
    assert w[[1, 3, 5]].tolist() == [0, 0, 0] and w[2] == w[4] == 1.0 and w[6] == exp(F32(-20.0))[0]
    assert batch_weights(F32(7.0, 7.0, np.nan))[0].tolist() == [1.0, 1.0, 0.0]          # all equal: weight 1
    assert batch_weights(F32(np.inf, 2.0, np.nan))[0].tolist() == [0.0, 1.0, 0.0]       # one finite cost
    assert batch_weights(F32(np.inf, np.nan))[1:] == (np.inf, -np.inf, 0)                # flagged
    tiny = np.float32(2.0 ** -145)                           # J_max - J_min subnormal: q still in [0, 1]
    w = batch_weights(F32(0.0, tiny, 2 * tiny, 4 * tiny), h=20.0)[0]
    assert np.allclose(w, np.exp(-20.0 * np.array([0, 0.25, 0.5, 1.0])), rtol=1e-6)
    w = batch_weights(F32(1.0, 2.0, 4.0), "lambda", lam=2.0)[0]
    assert np.allclose(w, np.exp(-np.array([0, 0.5, 1.5])), rtol=2e-7)
    assert cost_extrema(F32(0.0, -0.0, 1.0))[0].view(np.uint32) == 0           # the first of equal minima
    assert cost_extrema(F32(-0.0, 0.0, 1.0))[0].view(np.uint32) == 0x80000000


@pytest.mark.parametrize("kwargs, needle", [(dict(h=0.0), "h > 0"), (dict(h=-1.0), "h > 0"), (dict(h=float("inf")), "h > 0"),
                                            (dict(h=float("nan")), "not nan"), (dict(h=1e39), r"1e\+39"),
                                            (dict(weighting="lambda", lam=0.0), "lam > 0"),
                                            (dict(weighting="lambda", lam=1e-50), "1e-50"),
                                            (dict(weighting="softmax"), "'softmax' unknown"), (dict(h=None), "None")])
def test_bad_weighting_is_refused_before_work(kwargs, needle, monkeypatch):
    from host.engines import GoldenEngine
    import host.engines
    monkeypatch.setattr(host.engines, "onchip_inputs", lambda *a: pytest.fail("sampled before checking"))
    with pytest.raises(ValueError, match=needle):
        GoldenEngine(ArrayConfig()).mppi_step(None, None, None, None, 1, **kwargs)


def test_average_order_and_unchanged_nominal():
    rng = np.random.default_rng(2)
    n = 3 * ACC_INTERLEAVE + 5
    w = rng.uniform(0, 1, n).astype(np.float32)
    u = rng.normal(0, 3, (n, 4, 2)).astype(np.float32)
    u_star, total = weighted_average(w, u)
    acc = np.zeros((ACC_INTERLEAVE, 4, 2), np.float32)     # the documented order, one rollout at a time
    ws = np.zeros(ACC_INTERLEAVE, np.float32)
    for i in range(n):
        acc[i % 8] = acc[i % 8] + w[i] * u[i]
        ws[i % 8] = ws[i % 8] + w[i]
    tree = lambda p: ((p[0] + p[1]) + (p[2] + p[3])) + ((p[4] + p[5]) + (p[6] + p[7]))
    assert tree(ws).view(np.uint32) == total.view(np.uint32)
    assert np.array_equal((tree(acc) * reciprocal(np.full((4, 2), tree(ws)))).view(np.uint32), u_star.view(np.uint32))
    assert np.allclose(u_star, (w[:, None, None] * u).sum(0) / w.sum(), rtol=1e-5, atol=1e-6)
    nominal = rng.normal(0, 1, (4, 2)).astype(np.float32)
    res = mppi_reduce(F32(np.nan, np.inf), u[:2], nominal)
    assert res.finite == 0 and res.weight_sum == 0 and np.array_equal(res.u_star.view(np.uint32), nominal.view(np.uint32))


def test_golden_mppi_step_matches_float64_host_average():
    from host.engines import GoldenEngine
    from host.mppi import CostParams, SamplingParams, onchip_inputs
    from host.mppi.weights import rollout_weights, weighted_sequence
    cfg = ArrayConfig(horizon=6, stage_size=3, pipelines=2, max_rollouts=64)
    p = CostParams.default(target=(1.0, 0.0, 0.5))
    x0 = np.zeros(13, np.float32)
    x0[6] = 1.0
    nominal = np.tile(F32(p.u_ref[0], 0, 0, 0), (cfg.horizon, 1))
    sp = SamplingParams(seed=7, batch=3)
    engine = GoldenEngine(cfg)
    for n in (1, 2, 64):
        for kwargs in (dict(weighting="normalized", h=20.0), dict(weighting="lambda", lam=1.0)):
            res = engine.mppi_step(x0, nominal, sp, p, n, **kwargs)
            u = onchip_inputs(cfg, sp, nominal, n)
            w = rollout_weights(res.costs, kwargs["weighting"], h=kwargs.get("h"), lam=kwargs.get("lam"))
            assert res.u_star.dtype == np.float32 and res.u_star.shape == (cfg.horizon, 4) and res.finite == n
            assert np.allclose(res.u_star, weighted_sequence(w, u), rtol=2e-6, atol=1e-7), (n, kwargs)
            assert res.j_min == res.costs.min() and res.j_max == res.costs.max() and res.weight_sum >= 1


def test_weight_graph_is_feed_forward_with_static_constants():
    """The reciprocal of the span runs on the static parameters only; per cost the datapath does the
    exp and five more multiplies, no reciprocal."""
    datapath = Datapath(trace(weight_fn, WEIGHT_INPUTS, static=("wp",)))
    ready, _, settle = schedule(datapath.graph, datapath.latencies)
    streamed_mul = sum(1 for node in datapath.graph.nodes if node.op == "mul" and ready[node.index] is not None)
    assert settle == datapath.static_settle_cycles > 40 and streamed_mul == 11 + 3, (settle, streamed_mul)


def test_math_datapath_rtl_bit_exact(record_property):
    """exp, reciprocal and the weights side by side on Verilator: 70,000 vectors, so 210,000 values
    (70,000 of each), in 70 batches of every special kind (inf / NaN costs, all equal, one finite,
    subnormal and overflowing spans, tiny lambda, no finite cost, random bits)."""
    from sim.datapath import run_datapath
    n = 70_000
    streamed, static, segment = math_vectors(n, np.random.default_rng(12))
    graph = trace(math_fn, MATH_INPUTS, static=("wp",))
    rtl = run_datapath(graph, "mppi_math_dp", streamed, static, segment, "verilator")
    bad, zeros = 0, 0
    for s in np.unique(segment):
        rows = segment == s
        golden = eval_stage(math_fn, **{g: v[rows] for g, v in streamed.items()}, wp=static["wp"][s])
        for group, bits in golden.items():
            diff = np.nonzero(np.any(bits != rtl[group][rows], axis=1))[0]
            bad += len(diff)
            assert not len(diff), f"{group} segment {s} row {diff[0]}: rtl {rtl[group][rows][diff[0]]} golden {bits[diff[0]]}"
        zeros += int(np.sum(golden["w"] == 0))
    assert bad == 0 and zeros > 1000
    record_property("vectors", ("verilator exp / reciprocal / weight datapath (values)", 3 * n))
