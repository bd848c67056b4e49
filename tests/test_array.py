"""The rollout array against the golden model: every cost bit-exact, for several (P, H, S) shapes,
batch sizes, back-pressure, overflowing costs, consecutive batches and refused host operations."""

import numpy as np
import pytest

from hw.config import ArrayConfig, Fold
from hw.kernel.quadrotor import QuadrotorParams
from hw.rollout import ERR_BUSY, ERR_OVERFLOW, ERR_START, build_array
from host.engines import GoldenEngine
from host.mppi import CostParams
from sim.engines import RTLEngine

# Tests of one shape run on one xdist worker, so they share its simulator session; shapes spread
# over the workers.
SMALL_GROUP = pytest.mark.xdist_group("array_p2_h6_s3")

SMALL = ArrayConfig(pipelines=2, horizon=6, stage_size=3, max_rollouts=64)
SHAPES = {
    "p2_h6_s3": SMALL,
    "p3_h4_s1": ArrayConfig(pipelines=3, horizon=4, stage_size=1, max_rollouts=16),   # S = 1
    "p1_h3_s3": ArrayConfig(pipelines=1, horizon=3, stage_size=3, max_rollouts=8,     # S = H, and a vehicle
                            vehicle=QuadrotorParams(mass_kg=0.816)),                   # 20 % heavier
    "p1_h25_s5": ArrayConfig(pipelines=1, horizon=25, stage_size=5, max_rollouts=32),  # paper horizon
}
# Folded arrays (datapaths on shared units): a quadrotor stage that recirculates (S = 2, II = 21),
# cores at their maximum latency, and two pipelines of plain double-integrator stages (S = 1, II = 11;
# the quadrotor's build would cost another ~2 minutes) on units of latency 2 (addsub) and 3 (mul).
FOLDED = {
    "p1_h4_s2_f4_4_1": ArrayConfig(pipelines=1, horizon=4, stage_size=2, max_rollouts=16, fold=Fold(4, 4, 1)),
    "p2_h4_s1_di_f2_2_0_l2_3": ArrayConfig(pipelines=2, horizon=4, stage_size=1, max_rollouts=8, model="double_integrator",
                                           fold=Fold(2, 2, 0, addsub_latency=2, mul_latency=3)),
}
SHAPES.update(FOLDED)
HOVER = np.array([0.1, -0.2, 0.3, 0, 0, 0, 1, 0, 0, 0, 0.05, 0, 0], dtype=np.float32)


def batch(cfg, n, seed, scale=0.5):
    rng = np.random.default_rng(seed)
    u = np.array([6.67, 0, 0, 0], dtype=np.float32) + rng.normal(0, scale, (n, cfg.horizon, 4)).astype(np.float32)
    return u.astype(np.float32)


def params(seed=0):
    rng = np.random.default_rng(seed)
    target = rng.uniform(-0.5, 0.5, 3)
    return CostParams.default(tuple(target)).with_box(target - 0.3, target + 0.1, 50.0 + seed)


class Words:
    """Parameters of any model for the engines: ``to_vector()`` of fixed float32 words."""

    def __init__(self, words):
        self.words = words

    def to_vector(self):
        return self.words


def any_batch(cfg, n, seed):
    """``(x0, U, params)``: the quadrotor problem above, or random values for another model."""
    if cfg.model == "quadrotor":
        return HOVER.copy(), batch(cfg, n, seed), params(seed)      # a copy: callers may poke it
    model, rng = cfg.build_model(), np.random.default_rng(seed)
    return (rng.normal(0, 1, model.nx).astype(np.float32), rng.normal(0, 1, (n, cfg.horizon, model.nu)).astype(np.float32),
            Words(rng.uniform(0.1, 2.0, model.params.size).astype(np.float32)))


def check(engine, cfg, x0, u, p, record_property=None):
    rtl = engine.costs(x0, u, p)
    golden = GoldenEngine(cfg).costs(x0, u, p)
    bad = np.nonzero(rtl.view(np.uint32) != golden.view(np.uint32))[0]
    assert len(bad) == 0, f"{len(bad)} of {len(u)} costs differ, first {bad[0]}: {rtl[bad[0]]!r} vs {golden[bad[0]]!r}"
    if record_property:
        record_property("vectors", (f"array costs on {engine.simulator}", len(u)))
    return rtl


@pytest.fixture(scope="module")
def engines():
    started = {}

    def get(name, simulator="verilator", **kw):
        key = (name, simulator, tuple(sorted(kw.items())))
        if key not in started:
            started[key] = RTLEngine(SHAPES[name], simulator, **kw)
        return started[key]
    yield get
    for engine in started.values():
        engine.close()


@pytest.mark.parametrize("name", [pytest.param(n, marks=pytest.mark.xdist_group(f"array_{n}")) for n in SHAPES
                                  if n not in FOLDED])
def test_shapes_bit_exact(engines, name, record_property):
    cfg = SHAPES[name]
    engine = engines(name)
    for n in sorted({1, cfg.pipelines + 1, cfg.max_rollouts - 1, cfg.max_rollouts}):
        check(engine, cfg, HOVER, batch(cfg, n, seed=n), params(n), record_property)
        assert engine.last_cycles <= engine.design.batch_cycles(n) + n + 4     # static schedule + drain


@pytest.mark.parametrize("name", [pytest.param(n, marks=pytest.mark.xdist_group(f"array_{n}")) for n in FOLDED])
def test_folded_shapes_bit_exact_with_back_pressure(engines, name, record_property):
    """Folded arrays, the host ready 30 % of cycles: N = 1, P + 1, NMAX - 1, NMAX, then a NaN
    state (every cost the canonical NaN), all golden on 32 bits."""
    cfg = SHAPES[name]
    engine = engines(name, ready_probability=0.3)
    assert engine.design.ii > 1 and engine.design.top.endswith(cfg.fold_tag)
    for n in sorted({1, cfg.pipelines + 1, cfg.max_rollouts - 1, cfg.max_rollouts}):
        check(engine, cfg, *any_batch(cfg, n, seed=n), record_property)
    x0, u, p = any_batch(cfg, 5, seed=5)
    x0[3] = np.float32(np.nan)
    assert np.isnan(check(engine, cfg, x0, u, p, record_property)).all()


@SMALL_GROUP
def test_two_batches_no_state_leaks(engines, record_property):
    engine = engines("p2_h6_s3")
    a = check(engine, SMALL, HOVER, batch(SMALL, 20, 1), params(1), record_property)
    b = check(engine, SMALL, -HOVER, batch(SMALL, 20, 1), params(2), record_property)
    c = check(engine, SMALL, HOVER, batch(SMALL, 20, 1), params(1), record_property)
    assert not np.array_equal(a, b) and np.array_equal(a.view(np.uint32), c.view(np.uint32))


@SMALL_GROUP
def test_back_pressure(engines, record_property):
    engine = engines("p2_h6_s3", ready_probability=0.3)
    check(engine, SMALL, HOVER, batch(SMALL, 64, 3), params(3), record_property)
    assert engine.last_cycles > engine.design.batch_cycles(64) + 64    # the host really held it back


@SMALL_GROUP
def test_costs_overflow_to_inf(engines, record_property):
    engine = engines("p2_h6_s3")
    p = CostParams.default().with_box((-1, -1, -1), (1, 1, 1), 3e38)   # penalty overflows the sum
    j = check(engine, SMALL, HOVER, batch(SMALL, 30, 4, scale=3.0), p, record_property)
    assert np.isinf(j).all()
    nan_x0 = HOVER.copy()
    nan_x0[3] = np.float32(np.nan)
    j = check(engine, SMALL, nan_x0, batch(SMALL, 5, 5), params(5), record_property)
    assert np.isnan(j).all()


@SMALL_GROUP
def test_refused_operations(engines):
    engine = engines("p2_h6_s3")
    u, p = batch(SMALL, 10, 6), params(6)
    golden = GoldenEngine(SMALL).costs(HOVER, u, p).view(np.uint32)
    # more inputs than announced: dropped, flagged, costs unaffected
    reply = engine.run_batch(HOVER, u, p, extra_u=np.ones((3, SMALL.horizon, 4), dtype=np.float32))
    assert reply["error"] == ERR_OVERFLOW
    assert np.array_equal(np.sort(reply["index"]), np.arange(10))
    # start, a write of x0[0] (a NaN) and an input beat on the first busy cycle: refused, flagged,
    # costs unaffected (rollouts 2 .. 9 enter after it, so a write taken would turn them NaN)
    reply = engine.run_batch(HOVER, u, p, poke_while_busy=1)
    assert reply["error"] == ERR_START | ERR_BUSY
    order = np.argsort(reply["index"])
    assert np.array_equal(np.asarray(reply["cost"], dtype=np.uint32)[order], golden)
    # start with no inputs loaded (the last batch consumed them): refused, stays idle
    reply = engine.start_pulse()
    assert reply["error"] & ERR_START and reply["busy"] == 0
    # and the engine still works afterwards
    check(engine, SMALL, HOVER, u, p)


def test_bad_batches_rejected_before_simulation():
    engine = GoldenEngine(SMALL)
    with pytest.raises(ValueError, match="N = 65"):
        engine.costs(HOVER, batch(SMALL, 65, 0), params())
    with pytest.raises(ValueError, match=r"\(N, 6, 4\)"):
        engine.costs(HOVER, np.zeros((4, 5, 4), np.float32), params())
    with pytest.raises(TypeError, match="float32"):
        engine.costs(HOVER.astype(np.float64), batch(SMALL, 4, 0), params())
    with pytest.raises(ValueError, match="stage_size 4 must divide horizon 6"):
        ArrayConfig(horizon=6, stage_size=4)
    with pytest.raises(ValueError, match="pipelines must be a positive integer, not 0"):
        ArrayConfig(pipelines=0)


@SMALL_GROUP
def test_icarus_small_shape(engines, record_property):
    engine = engines("p2_h6_s3", "icarus", ready_probability=0.5)
    check(engine, SMALL, HOVER, batch(SMALL, 37, 7), params(7), record_property)


def test_verilog_size_independent_of_p_and_k():
    """Every module body is emitted once, whatever P and K: cores, datapaths, stage, terminal and
    pipeline modules are the same set. What grows is the instance statements alone (with their
    port wiring, under 50 lines each): 15 pipelines of 25 stages add no float core to the text."""
    def lines(cfg):
        d = build_array(cfg)
        return {name: len(text.splitlines()) for name, text in d.library.texts.items()}, d.top
    small, small_top = lines(ArrayConfig(pipelines=1, horizon=8, stage_size=4, max_rollouts=64))
    big, big_top = lines(ArrayConfig(pipelines=8, horizon=8, stage_size=1, max_rollouts=64))
    leaves = {n for n in small if n.startswith("fp32_") or n.endswith("_dp")}
    assert {n: small[n] for n in leaves} == {n: big[n] for n in leaves}     # cores and datapaths identical
    assert len(small) == len(big)                                            # same number of modules
    growth = sum(big.values()) - sum(small.values())
    instances = 8 * 8 + 8 - (1 * 2 + 1)                                      # stage + pipeline instances added
    assert growth <= 50 * instances, f"{growth} lines for {instances} more instances"
    print(f"lines: P=1,K=2: {sum(small.values())}; P=8,K=8: {sum(big.values())}")
