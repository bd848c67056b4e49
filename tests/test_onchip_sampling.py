"""On-chip sampling: SamplingParams and onchip_inputs (the golden sampler), their checks, and the
sampled rollout graph against the golden inputs."""

from dataclasses import replace

import numpy as np
import pytest

from host.mppi import SamplingParams, onchip_inputs
from hw.config import ArrayConfig, Fold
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


def test_controller_samples_on_chip_and_averages_the_reconstructed_inputs():
    """The on-chip controller sends the nominal and SamplingParams (batch = control step), and its
    average (smoothing off) is made of exactly the inputs onchip_inputs reconstructs; bad keys are refused."""
    from host.closed_loop import open_engine
    from host.mppi import MPPIConfig, MPPIController, rollout_weights, weighted_sequence
    from host.scenario import load_scenario, parse_overrides

    scenario = load_scenario("reach", parse_overrides(["rollouts=16", "horizon=6", "array.stage_size=3",
                                                       "sampling_source=onchip", "smoothing.window=1"]))
    cfg = scenario.array_config()
    assert cfg.sampling == "onchip" and scenario.mppi_config().sampling_source == "onchip"

    class Recorder:
        def __init__(self):
            self.golden, self.calls = open_engine("golden", cfg), []
            self.cfg = cfg

        def costs_sampled(self, x0, nominal, sp, params, n):
            self.calls.append((nominal.copy(), sp))
            return self.golden.costs_sampled(x0, nominal, sp, params, n)

    engine = Recorder()
    controller = MPPIController(engine, scenario.cost_params(), scenario.mppi_config())
    x0 = np.array([0, 0, 0, 0, 0, 0, 1, 0, 0, 0, 0, 0, 0], np.float32)
    for step in range(3):
        previous = controller.u_star.copy()
        info = controller.step(x0)
        nominal, sp = engine.calls[-1]
        assert sp.batch == step and sp.seed == scenario["seed"] and nominal.dtype == np.float32
        assert np.array_equal(nominal, np.concatenate([previous[1:], previous[-1:]]).astype(np.float32))
        u = onchip_inputs(cfg, sp, nominal, 16)
        w = rollout_weights(engine.golden.costs(x0, u, scenario.cost_params()), "normalized", h=20.0)
        assert np.array_equal(info.u_star, weighted_sequence(w, u))
    with pytest.raises(ValueError, match="sampling_source 'gpu' unknown"):
        MPPIConfig(sampling_source="gpu")
    with pytest.raises(ValueError, match="'sampling_source' must be one of host, onchip, not 'gpu'"):
        load_scenario("reach", {"sampling_source": "gpu"})
    with pytest.raises(ValueError, match="seed 4294967296 outside"):
        MPPIController(engine, scenario.cost_params(), MPPIConfig(seed=2 ** 32, sampling_source="onchip"))


# --- the RTL: stages that draw their own inputs ------------------------------------------------------

from host.closed_loop import fly, open_engine                      # noqa: E402
from host.engines import GoldenEngine                               # noqa: E402
from host.mppi import CostParams                                    # noqa: E402
from host.scenario import load_scenario, parse_overrides            # noqa: E402
from hw.rollout.assemble import array_timing                       # noqa: E402
from sim.engines import RTLEngine                                   # noqa: E402

RTL = pytest.mark.xdist_group("onchip_p1_h4_s2")
# Shape A is the closed loop's; shape B differs in P, S and folding (same H, so the same inputs). Both
# hold the averaging unit (tests/test_onchip_averaging.py runs mppi_step on the same builds); with
# AVG_ENABLE = 0, which costs_sampled writes, they send their costs as without it.
SHAPE_A = ArrayConfig(pipelines=1, horizon=4, stage_size=2, max_rollouts=16, sampling="onchip", averaging="onchip")
SHAPE_B = ArrayConfig(pipelines=2, horizon=4, stage_size=4, max_rollouts=16, sampling="onchip",
                      fold=Fold(addsub=4, mul=4, cmp=1), averaging="onchip")
SMALL_ARRAY = ["rollouts=16", "horizon=4", "array.pipelines=1", "array.stage_size=2", "sampling_source=onchip"]
X0 = np.array([0.1, -0.2, 0.3, 0, 0, 0, 1, 0, 0, 0, 0.05, 0, 0], dtype=np.float32)
NOMINAL = np.tile(np.float32([6.6708, 0.0, 0.0, 0.0]), (4, 1)) + np.linspace(-0.5, 0.5, 16, dtype=np.float32).reshape(4, 4)
PARAMS = CostParams.default((0.2, 0.1, 0.3)).with_box((0.0, -0.1, 0.1), (0.3, 0.2, 0.5), 40.0)


@pytest.fixture(scope="module")
def onchip_engines():
    """RTL engines by (cfg, simulator, driver), started once per module; ``driver="native"`` is what
    ``open_engine("verilator", cfg)`` gives a flight."""
    started = {}

    def get(cfg, simulator="verilator", driver="cocotb"):
        if (cfg, simulator, driver) not in started:
            started[cfg, simulator, driver] = (open_engine(simulator, cfg) if driver == "native"
                                               else RTLEngine(cfg, simulator, driver=driver))
            assert started[cfg, simulator, driver].driver == driver
        return started[cfg, simulator, driver]
    yield get
    for engine in started.values():
        engine.close()


def _golden_costs(cfg, sp, n):
    return GoldenEngine(cfg).costs(X0, onchip_inputs(cfg, sp, NOMINAL, n), PARAMS).view(np.uint32)


@RTL
def test_rtl_sampled_costs_equal_golden_on_two_shapes(onchip_engines, record_property):
    """J of the on-chip sampled array = golden costs of onchip_inputs, bit for bit, on two shapes
    (P, S) = (2, 3) and (3, 1), whose inputs are the same (a pure function of (seed, batch, i, t, c));
    a second batch with another batch word gives other costs; host-sampled calls are refused."""
    sp = SamplingParams(seed=7, batch=3)
    costs = {}
    for cfg in (SHAPE_A, SHAPE_B):
        engine = onchip_engines(cfg)
        for n in (1, 4, 16):
            j = engine.costs_sampled(X0, NOMINAL, sp, PARAMS, n).view(np.uint32)
            golden = _golden_costs(cfg, sp, n)
            bad = np.nonzero(j != golden)[0]
            assert not len(bad), f"{cfg.tag}, n = {n}: {len(bad)} costs differ, first {bad[0]}"
            costs[cfg, n] = j
        record_property("vectors", ("on-chip sampled costs on verilator", 21))
    assert all(np.array_equal(costs[SHAPE_A, n], costs[SHAPE_B, n]) for n in (1, 4, 16))
    assert np.array_equal(costs[SHAPE_A, 16][:4], costs[SHAPE_A, 4])
    other = onchip_engines(SHAPE_A).costs_sampled(X0, NOMINAL, sp.with_batch(4), PARAMS, 16).view(np.uint32)
    assert np.array_equal(other, _golden_costs(SHAPE_A, sp.with_batch(4), 16)) and not np.array_equal(other, costs[SHAPE_A, 16])
    engine = onchip_engines(SHAPE_A)
    assert 4 * engine.design.layout.batch_words(16) == 4 * (13 + get_model('quadrotor').params.size + 1 + 14 + 3) + 4 * 4 * 4   # N, x0, p, sampling, averaging; the nominal
    with pytest.raises(ValueError, match="samples its inputs on chip: call costs_sampled"):
        engine.costs(X0, onchip_inputs(SHAPE_A, sp, NOMINAL, 4), PARAMS)
    for args, error, message in [((NOMINAL.astype(np.float64), sp, PARAMS, 4), TypeError, "nominal must be float32"),
                                 ((NOMINAL[:3], sp, PARAMS, 4), ValueError, r"nominal must have shape \(4, 4\)"),
                                 ((NOMINAL, sp, PARAMS, 17), ValueError, "n = 17 rollouts"),
                                 ((NOMINAL, "seed 7", PARAMS, 4), TypeError, "sp must have words"),
                                 ((NOMINAL, sp, PARAMS, 0), ValueError, "n = 0 rollouts")]:
        with pytest.raises(error, match=message):
            engine.costs_sampled(X0, *args)
    j = engine.costs_sampled(X0, NOMINAL, sp, PARAMS, 4).view(np.uint32)     # the session survived them
    assert np.array_equal(j, costs[SHAPE_A, 4])


ON_CHIP_AVERAGING = ["averaging=onchip", "weighting=lambda", "lambda=1.0"]   # the chip has no median weighting


@RTL
def test_native_driver_replies_as_the_cocotb_bridge(onchip_engines, record_property):
    """The C++ driver (sim/native_bridge.py) and the cocotb bridge give the same reply to the same
    batch: costs, the averaged results and the cycle count; the native driver stops at the cycle
    limit, and what it cannot do is refused before anything is built."""
    native, cocotb = onchip_engines(SHAPE_A, driver="native"), onchip_engines(SHAPE_A)
    sp = SamplingParams(seed=5, batch=2)
    for n in (1, 16):
        j = [e.costs_sampled(X0, NOMINAL, sp, PARAMS, n).view(np.uint32) for e in (native, cocotb)]
        assert np.array_equal(j[0], j[1]) and np.array_equal(j[0], _golden_costs(SHAPE_A, sp, n))
        assert native.last_cycles == cocotb.last_cycles
        # the static schedule of the sampled datapaths, without building them: done is high the cycle
        # after the n-th cost's transfer (SHAPE_A is spatial, so no alignment wait)
        assert native.last_cycles == array_timing(SHAPE_A).drain_cycles(n) + 1
    results = [e.mppi_step(X0, NOMINAL, sp, PARAMS, 16, weighting="lambda", lam=0.5) for e in (native, cocotb)]
    assert results[0].u_star.tobytes() == results[1].u_star.tobytes() and native.last_cycles == cocotb.last_cycles
    assert [results[0].j_min, results[0].weight_sum, results[0].finite] == \
        [results[1].j_min, results[1].weight_sum, results[1].finite]
    with open_engine("verilator", SHAPE_A) as fresh:          # a batch cut short leaves its array busy
        reply = fresh.run_batch(X0, NOMINAL[None], PARAMS, n=16, writes=fresh.sampling_writes(sp.words(), 0),
                                cycle_limit=5)
    assert reply["error_message"].startswith("array not done 5 cycles after start") and reply["cycles"] == 6
    for kwargs, message in [({"driver": "python"}, "Unknown driver 'python'"),
                            ({"driver": "native", "simulator": "icarus"}, "driver='native' runs Verilator"),
                            ({"driver": "native", "bus": "axi"}, "driver='native' runs Verilator"),
                            ({"driver": "native", "ready_probability": 0.5}, "always-ready host")]:
        with pytest.raises(ValueError, match=message):
            RTLEngine(SHAPE_A, **kwargs)
    with pytest.raises(ValueError, match="start_pulse drives the native protocol through cocotb"):
        native.start_pulse()
    record_property("vectors", ("native driver vs cocotb bridge, batches", 5))


@RTL
@pytest.mark.parametrize("simulator, steps, averaging, rollouts", [("verilator", 30, "host", 16), ("verilator", 30, "onchip", 16),
                                                                   ("icarus", 3, "onchip", 4)])
def test_onchip_closed_loop_rtl_and_golden_fly_identically(onchip_engines, simulator, steps, averaging, rollouts,
                                                           record_property):
    """On-chip sampling, the host averaging the reconstructed inputs (float64) or the chip averaging
    (float32, u* read back): RTL and golden fly byte-identically, and differently from the other way.
    On Verilator the array is driven from C++, as every flight on Verilator is (``open_engine``);
    Icarus flies N = 4 of the NMAX = 16 array (its cocotb bridge runs it at 40 cycles/s)."""
    duration = [f"duration_s={steps * 0.02:.2f}", f"rollouts={rollouts}"]
    scenario = load_scenario("obstacle", parse_overrides(SMALL_ARRAY + duration +
                                                         (ON_CHIP_AVERAGING if averaging == "onchip" else [])))
    cfg = replace(scenario.array_config(), max_rollouts=SHAPE_A.max_rollouts)
    assert replace(cfg, averaging="onchip") == SHAPE_A               # the RTL: the same array with the unit
    golden = fly(scenario, open_engine("golden", cfg), progress=False)
    rtl = fly(scenario, onchip_engines(SHAPE_A, simulator, "native" if simulator == "verilator" else "cocotb"),
              progress=False)
    assert golden.commands.shape == (steps, 4)
    assert golden.commands.tobytes() == rtl.commands.tobytes()
    assert golden.states.tobytes() == rtl.states.tobytes()
    assert golden.fine_positions.tobytes() == rtl.fine_positions.tobytes()
    host_sampled = fly(load_scenario("obstacle", parse_overrides(SMALL_ARRAY[:-1] + duration)), open_engine("golden", cfg),
                       progress=False)
    assert golden.commands.tobytes() != host_sampled.commands.tobytes()         # another sampler really ran
    if averaging == "onchip":                                                   # the chip's u* really steered
        other = fly(load_scenario("obstacle", parse_overrides(SMALL_ARRAY + duration + ON_CHIP_AVERAGING[1:])),
                    open_engine("golden", cfg), progress=False)
        assert golden.commands.tobytes() != other.commands.tobytes()
    record_property("vectors", (f"on-chip sampled closed-loop steps on {simulator}, {averaging} averaging", steps))


@RTL
def test_onchip_costs_through_the_axi_top(record_property):
    """Through the AXI top: the sampling registers (SEED .. U_MAX_3) in the map, one nominal beat per
    batch (TLAST on it, U_COUNT 1), costs bit-exact against golden, two batches in a row."""
    sp = SamplingParams(seed=11, batch=0)
    with RTLEngine(SHAPE_A, "verilator", ready_probability=0.7, bus="axi") as engine:
        regmap = engine.design.regmap
        assert [regmap[name].offset for name in ("SEED", "BATCH", "SIGMA_0", "U_MIN_0", "U_MAX_3")] == \
            [0x300, 0x304, 0x308, 0x318, 0x334]
        for n, batch in ((16, 0), (5, 1)):
            j = engine.costs_sampled(X0, NOMINAL, sp.with_batch(batch), PARAMS, n).view(np.uint32)
            assert np.array_equal(j, _golden_costs(SHAPE_A, sp.with_batch(batch), n))
    record_property("vectors", ("on-chip sampled costs through AXI, verilator", 21))
