"""End-to-end equivalence: MPPI flown on the simulated RTL and on the golden model, same seed, gives
byte-identical command sequences and trajectories. The RTL here runs under the cocotb bridge
(``RTLEngine``'s default driver); the C++ driver that ``open_engine("verilator")`` gives a flight is
flown in tests/test_onchip_sampling.py."""

from dataclasses import replace

import numpy as np
import pytest

from host.closed_loop import fly, open_engine
from host.plant import hover_state
from host.scenario import load_scenario, parse_overrides
from hw.config import Fold
from hw.kernel import trace_stages
from hw.kernel.quadrotor import QuadrotorParams
from sim.engines import RTLEngine

pytestmark = pytest.mark.xdist_group("array_p2_h6_s3")   # beside test_array.py's tests of this shape

# The array of tests/test_array.py (P = 2, H = 6, S = 3, NMAX = 64), so no extra build.
SMALL_ARRAY = ["horizon=6", "array.pipelines=2", "array.stage_size=3"]
NMAX = 64


# Icarus flies N = 8 of the NMAX = 64 array: 7.3 s of Icarus per control step (about 43 s at N = 64).
@pytest.mark.parametrize("simulator, steps, rollouts", [("verilator", 30, NMAX), ("icarus", 3, 8)])
def test_rtl_and_golden_fly_identically(simulator, steps, rollouts, record_property):
    mismatch = ["plant.mass_scale=1.1", "plant.force_n=[0.3,0,0]", "observer.gain=0.3"]   # dv_ext != 0 on the chip
    scenario = load_scenario("obstacle", parse_overrides(SMALL_ARRAY + mismatch + [f"rollouts={rollouts}",
                                                                                   f"duration_s={steps * 0.02:.2f}"]))
    cfg = replace(scenario.array_config(), max_rollouts=NMAX)
    flights = {}
    for name in ("golden", simulator):
        with (open_engine(name, cfg) if name == "golden" else RTLEngine(cfg, simulator)) as engine:
            flights[name] = fly(scenario, engine, progress=False)
    golden, rtl = flights["golden"], flights[simulator]
    assert golden.commands.shape == (steps, 4)
    assert golden.commands.tobytes() == rtl.commands.tobytes()
    assert golden.states.tobytes() == rtl.states.tobytes()
    assert golden.fine_positions.tobytes() == rtl.fine_positions.tobytes()
    assert np.linalg.norm(np.diff(golden.states[:, :3], axis=0), axis=1).sum() > 0   # it really flew
    assert np.abs(golden.disturbance_m_s2[-1]).min() > 0 and golden.disturbance_m_s2.tobytes() == rtl.disturbance_m_s2.tobytes()
    record_property("vectors", (f"closed-loop steps on {simulator}, N = {rollouts}", steps))


HEAVY = QuadrotorParams(mass_kg=0.816)           # 20 % heavier than the default Hummingbird
# tests/test_array.py's p1_h3_s3 shape, which is built for this vehicle too: no extra build.
HEAVY_ARRAY = ["rollouts=8", "horizon=3", "array.pipelines=1", "array.stage_size=3", "duration_s=0.1"]


@pytest.mark.xdist_group("array_p1_h3_s3")
def test_non_default_vehicle_flies_identically_on_rtl(record_property):
    """The RTL is built for the configuration's vehicle: its costs are the golden model's of that
    vehicle bit for bit (and not the default vehicle's), the flights agree byte for byte, the module
    names carry the vehicle's hash, and an engine of another vehicle is refused."""
    scenario = load_scenario("reach", parse_overrides(HEAVY_ARRAY))
    cfg = replace(scenario.array_config(), vehicle=HEAVY)
    flights = {}
    with open_engine("golden", cfg) as golden, RTLEngine(cfg, "verilator") as rtl:
        assert all(name.startswith(("fp32_", cfg.model_tag, f"mppi_array_{cfg.tag}", f"mppi_axi_{cfg.tag}"))
                   for name in rtl.design.library.texts)
        assert rtl.design.top == "mppi_array_p1_h3_s3_n8_quadrotor_v83cccdd0"
        u = np.random.default_rng(2).normal(8.0, 2.0, (8, 3, 4)).astype(np.float32)
        x0, params = hover_state().astype(np.float32), scenario.cost_params(HEAVY)
        j_rtl = rtl.costs(x0, u, params).view(np.uint32)
        assert np.array_equal(j_rtl, golden.costs(x0, u, params).view(np.uint32))
        default = open_engine("golden", scenario.array_config()).costs(x0, u, params).view(np.uint32)
        assert not np.array_equal(j_rtl, default)
        for name, engine in (("golden", golden), ("verilator", rtl)):
            flights[name] = fly(scenario, engine, progress=False)
        with pytest.raises(ValueError, match="built for vehicle .*mass_kg=0.816.* requested vehicle .*mass_kg=0.68"):
            fly(scenario, rtl, vehicle=QuadrotorParams(), progress=False)
    assert flights["golden"].commands.tobytes() == flights["verilator"].commands.tobytes()
    assert flights["golden"].states.tobytes() == flights["verilator"].states.tobytes()
    assert flights["verilator"].vehicle == HEAVY and flights["verilator"].initial_command[0] == HEAVY.hover_thrust_n
    record_property("vectors", ("closed-loop steps, heavy vehicle, verilator", len(flights["verilator"].commands)))


# tests/test_array.py's folded shape p1_h4_s2_f4_4_1 (II = 21): no extra build.
FOLDED_ARRAY = ["rollouts=16", "horizon=4", "array.pipelines=1", "array.stage_size=2"]


@pytest.mark.xdist_group("array_p1_h4_s2_f4_4_1")
def test_folded_array_flies_identically(record_property):
    """30 control steps of the obstacle scenario on a folded array (4 addsub, 4 mul, 1 cmp units):
    commands and trajectory byte-identical to the golden engine's."""
    steps = 30
    scenario = load_scenario("obstacle", parse_overrides(FOLDED_ARRAY + [f"duration_s={steps * 0.02:.2f}"]))
    cfg = replace(scenario.array_config(), fold=Fold(addsub=4, mul=4, cmp=1))
    flights = {}
    for name in ("golden", "verilator"):
        with (open_engine(name, cfg) if name == "golden" else RTLEngine(cfg, name)) as engine:
            flights[name] = fly(scenario, engine, progress=False)
            if name == "verilator":                  # II: the rollout step's ops per kind over its units
                ops = trace_stages(cfg.build_model())[0].op_counts()
                ii = max(-(-(ops["add"] + ops["sub"]) // 4), -(-ops["mul"] // 4), ops["le"])
                assert engine.design.ii == ii and engine.design.top.endswith("_f4_4_1")
    golden, rtl = flights["golden"], flights["verilator"]
    assert golden.commands.shape == (steps, 4)
    assert golden.commands.tobytes() == rtl.commands.tobytes()
    assert golden.states.tobytes() == rtl.states.tobytes()
    assert np.linalg.norm(np.diff(golden.states[:, :3], axis=0), axis=1).sum() > 0   # it really flew
    record_property("vectors", ("closed-loop steps, folded array, verilator", steps))
