"""On-chip averaging: the averaging unit inside the rollout array (ArrayConfig(averaging="onchip")),
its registers and result words, and RTLEngine.mppi_step against GoldenEngine.mppi_step on all 32 bits
of u*, J_min, J_max, the weight sum and the finite count (native and AXI, with back-pressure), the
cycle model against the simulation, and the checks that refuse bad input before the simulator.

The builds are the ones of tests/test_onchip_sampling.py (its shapes are averaging arrays, so the same
builds serve costs_sampled with AVG_ENABLE = 0), plus one more shape, C."""

from dataclasses import replace

import numpy as np
import pytest

from host.engines import GoldenEngine
from host.mppi import CostParams, SamplingParams
from hw.config import ArrayConfig, Fold
from hw.kernel.quadrotor import PARAMS as KERNEL_PARAMS
from hw.engine_protocol import EngineBase
from hw.mppi.weights import MODE_LAMBDA, MODE_NORMALIZED
from sim.engines import RTLEngine

RTL = pytest.mark.xdist_group("onchip_p1_h4_s2")
SHAPE_A = ArrayConfig(pipelines=1, horizon=4, stage_size=2, max_rollouts=16, sampling="onchip", averaging="onchip")
SHAPE_B = ArrayConfig(pipelines=2, horizon=4, stage_size=4, max_rollouts=16, sampling="onchip",
                      fold=Fold(addsub=4, mul=4, cmp=1), averaging="onchip")
SHAPE_C = ArrayConfig(pipelines=3, horizon=2, stage_size=1, max_rollouts=9, sampling="onchip", averaging="onchip")
X0 = np.array([0.1, -0.2, 0.3, 0, 0, 0, 1, 0, 0, 0, 0.05, 0, 0], dtype=np.float32)
PARAMS = CostParams.default((0.2, 0.1, 0.3)).with_box((0.0, -0.1, 0.1), (0.3, 0.2, 0.5), 40.0)
SP = SamplingParams(seed=7, batch=3)


def nominal(horizon):
    """A nominal near hover, different at every (t, c)."""
    ramp = np.linspace(-0.5, 0.5, 4 * horizon, dtype=np.float32).reshape(horizon, 4)
    return np.tile(np.float32([6.6708, 0.0, 0.0, 0.0]), (horizon, 1)) + ramp


def bits(res):
    """The compared fields of an MppiResult as uint32 words (never through a Python float)."""
    return (res.u_star.view(np.uint32).tolist(), int(np.float32(res.j_min).view(np.uint32)),
            int(np.float32(res.j_max).view(np.uint32)), int(np.float32(res.weight_sum).view(np.uint32)), res.finite)


@pytest.fixture(scope="module")
def engines():
    started = {}

    def get(cfg, simulator="verilator", **kwargs):
        key = (cfg, simulator, tuple(sorted(kwargs.items())))
        if key not in started:
            started[key] = RTLEngine(cfg, simulator, **kwargs)
        return started[key]
    yield get
    for engine in started.values():
        engine.close()


def test_averaging_config_is_checked_and_tagged():
    with pytest.raises(ValueError, match="averaging 'gpu' unknown; expected one of host, onchip"):
        ArrayConfig(sampling="onchip", averaging="gpu")
    with pytest.raises(ValueError, match="averaging 'onchip' needs sampling 'onchip', not 'host'"):
        ArrayConfig(averaging="onchip")
    assert SHAPE_A.tag.endswith("_quadrotor_onchip_avg") and replace(SHAPE_A, averaging="host").tag.endswith("_onchip")


def _check_rtl_against_golden(engine, cases, record_property, what):
    golden = GoldenEngine(engine.cfg)
    design = engine.design
    ii, align = design.timing.ii, design.timing.align
    for x0, n, kwargs in cases:
        nom = nominal(engine.cfg.horizon)
        got = engine.mppi_step(x0, nom, SP, PARAMS, n, **kwargs)
        want = golden.mppi_step(x0, nom, SP, PARAMS, n, **kwargs)
        assert got.costs is None and got.u_star.dtype == np.float32 and got.u_star.shape == nom.shape
        assert bits(got) == bits(want), f"{engine.cfg.tag}, n = {n}, {kwargs}: {got} != {want}"
        if engine.ready_probability == 1 and engine.bus == "native":     # the cycle model, exactly
            model = design.mppi_cycles(n)
            if want.finite == 0:
                model = replace(model, averaging=n + 4)
            # the bridge counts from the start cycle to the first cycle done is high, as the model; a
            # folded start waits 0 .. align - 1 cycles for the phase (the model: align - 1). Folded, the
            # model can also be one cycle short: measured on (2, 4, 4) at n = 11 (6 + 5 rollouts, the
            # last group holding pipeline 0's alone), not modelled.
            late = 1 if ii > 1 else 0
            assert model.total - (align - 1) <= engine.last_cycles <= model.total + late, (n, engine.last_cycles, model)
        assert want.finite > 0 or np.array_equal(got.u_star.view(np.uint32), nom.view(np.uint32))
    record_property("vectors", (what, len(cases)))


@RTL
@pytest.mark.parametrize("cfg", [SHAPE_A, SHAPE_B, SHAPE_C], ids=["p1_h4_s2", "p2_h4_s4_folded", "p3_h2_s1"])
def test_rtl_mppi_step_equals_golden(engines, cfg, record_property):
    """u*, J_min, J_max, weight sum and finite bit-equal to golden for N = 1, 2, NMAX, normalized and
    lambda weights, a batch without a finite cost (x0 with a NaN: u* = the nominal), N = 3 after
    NMAX (the partials 3 .. 7 no rollout reaches count as +0); costs_sampled on the same engine in
    between (AVG_ENABLE = 0) still gives the costs; the cycle model holds."""
    engine = engines(cfg)
    bad_x0 = X0.copy()
    bad_x0[3] = np.nan
    nmax = cfg.max_rollouts
    cases = [(X0, 1, {}), (X0, 2, dict(weighting="lambda", lam=0.5)), (X0, nmax, {}),
             (X0, nmax, dict(weighting="lambda", lam=2.0)), (X0, nmax, dict(h=5.0)), (bad_x0, 2, {}), (X0, 3, {})]
    _check_rtl_against_golden(engine, cases[:3], record_property, f"mppi_step on {cfg.tag}")
    j = engine.costs_sampled(X0, nominal(cfg.horizon), SP, PARAMS, nmax).view(np.uint32)
    assert np.array_equal(j, GoldenEngine(cfg).costs_sampled(X0, nominal(cfg.horizon), SP, PARAMS, nmax).view(np.uint32))
    _check_rtl_against_golden(engine, cases[3:], record_property, f"mppi_step on {cfg.tag}")
    if cfg is SHAPE_A:
        cycles = engine.design.mppi_cycles(nmax)
        assert (cycles.results, cycles.total) == (4 * 4 + 4, cycles.rollouts + cycles.averaging + 20)


@RTL
def test_rtl_mppi_step_with_back_pressure_and_many_batches(engines, record_property):
    """o_cost ready half the time: no result word lost or repeated; ten batches in a row on one engine
    (batch word = step, the nominal shifted as a controller does) stay bit-exact."""
    engine = engines(SHAPE_A, ready_probability=0.5)
    golden = GoldenEngine(SHAPE_A)
    nom = nominal(4)
    for step in range(10):
        sp = SP.with_batch(step)
        got = engine.mppi_step(X0, nom, sp, PARAMS, 16 - step)
        want = golden.mppi_step(X0, nom, sp, PARAMS, 16 - step)
        assert bits(got) == bits(want), step
        nom = np.concatenate([got.u_star[1:], got.u_star[-1:]])
    assert engine.last_cycles > engine.design.mppi_cycles(7).total + 1       # the host really held it back
    record_property("vectors", ("mppi_step with back-pressure, verilator", 10))


@RTL
def test_rtl_mppi_step_through_the_axi_top(record_property):
    """Through the AXI top: AVG_ENABLE / AVG_MODE / AVG_TEMPERATURE at 0x340.. in the map (and its C
    header), one frame of H * nu + 4 beats (TLAST on the last), bit-exact; costs_sampled between."""
    with RTLEngine(SHAPE_A, "verilator", ready_probability=0.7, bus="axi") as engine:
        regmap = engine.design.regmap
        assert [regmap[name].offset for name in ("AVG_ENABLE", "AVG_MODE", "AVG_TEMPERATURE")] == [0x340, 0x344, 0x348]
        assert "#define MPPI_AVG_ENABLE_OFFSET 0x340u" in regmap.to_c_header()
        assert "#define MPPI_RESULT_WORDS 20u" in regmap.to_c_header() and "AVG_TEMPERATURE" in regmap.to_markdown()
        golden = GoldenEngine(SHAPE_A)
        for n, kwargs in ((16, {}), (3, dict(weighting="lambda", lam=1.5))):
            got = engine.mppi_step(X0, nominal(4), SP, PARAMS, n, **kwargs)
            assert bits(got) == bits(golden.mppi_step(X0, nominal(4), SP, PARAMS, n, **kwargs)), n
        j = engine.costs_sampled(X0, nominal(4), SP, PARAMS, 5).view(np.uint32)
        assert np.array_equal(j, golden.costs_sampled(X0, nominal(4), SP, PARAMS, 5).view(np.uint32))
    record_property("vectors", ("mppi_step through AXI, verilator", 2))


@RTL
def test_rtl_mppi_step_on_icarus(engines, record_property):
    """The Icarus build of shape A (the closed loop's) averages the same bits (4-state: no X reaches a
    result word; needs Icarus in -g2005 mode, sim.runner)."""
    engine = engines(SHAPE_A, "icarus")
    got = engine.mppi_step(X0, nominal(4), SP, PARAMS, 16, weighting="lambda", lam=1.0)
    assert bits(got) == bits(GoldenEngine(SHAPE_A).mppi_step(X0, nominal(4), SP, PARAMS, 16, weighting="lambda"))
    record_property("vectors", ("mppi_step on icarus", 1))


@RTL
def test_rtl_mppi_step_refuses_bad_input_before_the_simulator(engines, monkeypatch):
    engine = engines(SHAPE_A)

    def no_simulator(msg):
        raise AssertionError(f"sent to the simulator: {msg['cmd']}")
    with monkeypatch.context() as patch:
        patch.setattr(engine, "_request", no_simulator)
        for kwargs, message in [(dict(h=0.0), "finite h > 0"), (dict(h=-1.0), "finite h > 0"),
                                (dict(h=float("nan")), "finite h > 0.*nan"), (dict(h=1e39), "also in float32"),
                                (dict(weighting="lambda", lam=0.0), "finite lam > 0"),
                                (dict(weighting="lambda", lam=float("inf")), "finite lam > 0.*inf"),
                                (dict(weighting="softmax"), "weighting 'softmax' unknown")]:
            with pytest.raises(ValueError, match=message):
                engine.mppi_step(X0, nominal(4), SP, PARAMS, 4, **kwargs)
        for args, error, message in [((nominal(3), SP, PARAMS, 4), ValueError, r"nominal must have shape \(4, 4\)"),
                                     ((nominal(4), SP, PARAMS, 17), ValueError, "n = 17 rollouts"),
                                     ((nominal(4), "seed", PARAMS, 4), TypeError, "sp must have words")]:
            with pytest.raises(error, match=message):
                engine.mppi_step(X0, *args)
    assert bits(engine.mppi_step(X0, nominal(4), SP, PARAMS, 4)) == \
        bits(GoldenEngine(SHAPE_A).mppi_step(X0, nominal(4), SP, PARAMS, 4))          # the session survived
    # an array without the unit refuses at once (no simulator needed: the check is the first thing)
    host_averaging = RTLEngine.__new__(RTLEngine)
    EngineBase.__init__(host_averaging, replace(SHAPE_A, averaging="host"))
    with pytest.raises(ValueError, match="has averaging 'host'"):
        host_averaging.mppi_step(X0, nominal(4), SP, PARAMS, 4)
    with pytest.raises(ValueError, match="no averaging unit"):
        replace(engine.design, averager=None).mppi_cycles(4)


N_PARAMS = KERNEL_PARAMS.size


def test_averaging_registers_follow_the_sampling_registers():
    """Native cfg_addr: AVG_ENABLE right after the sampling words; the mode words are the weights' ones."""
    from hw.rollout.assemble import assemble_array
    built = assemble_array(SHAPE_C, SHAPE_C.build_model())
    lay = built.layout
    assert built.array.layout is lay and built.regmap.layout == lay
    assert (lay.sampling_addr, lay.n_sampling, lay.averaging_addr, lay.n_averaging, lay.result_words) == \
        (13 + N_PARAMS + 1, 14, 13 + N_PARAMS + 1 + 14, 3, 2 * 4 + 4)
    assert built.averager.horizon == 2 and MODE_NORMALIZED == np.float32(1.0) and MODE_LAMBDA == np.float32(0.0)
