"""Host side: float64 plant, MPPI sampling and weights, scenarios, closed loop, the ``run``/``paper`` CLI."""

import json
import math
from dataclasses import replace

import numpy as np
import pytest

from host.cli import main
from host.closed_loop import box_clearance, flight_metrics, fly, settle_time
from host.engines import GoldenEngine
from host.mppi import (CostParams, MPPIConfig, MPPIController, ReferenceIntegrator, detour_reference,
                       nominal_sequence, rollout_weights, sample_inputs, segment_hits_box, weighted_sequence)
from host.plant import Plant, PlantConfig, hover_state, rigid_body_derivative
from host.scenario import load_scenario, parse_overrides
from hw.config import ArrayConfig
from hw.kernel.quadrotor import Quadrotor, QuadrotorParams

VEHICLE = QuadrotorParams()
HOVER = np.array([VEHICLE.hover_thrust_n, 0.0, 0.0, 0.0])


# ---- plant -------------------------------------------------------------------------------------------

def test_hover_thrust_holds_position():
    plant = Plant()
    x = plant.hold(hover_state((0.1, -0.2, 0.3)), HOVER, 1.0)
    assert np.allclose(x[0:3], (0.1, -0.2, 0.3), atol=1e-12)
    assert np.allclose(x[3:6], 0.0, atol=1e-12)


def test_free_fall_matches_g_t2_over_2():
    plant = Plant()
    x = plant.hold(hover_state(), [0.0, 0.0, 0.0, 0.0], 0.5)
    assert x[2] == pytest.approx(-0.5 * VEHICLE.gravity_m_s2 * 0.5 ** 2, abs=1e-10)
    assert x[5] == pytest.approx(-VEHICLE.gravity_m_s2 * 0.5, abs=1e-10)


def test_quaternion_stays_unit_while_tumbling():
    plant = Plant()
    x = hover_state()
    for u in ([7.0, 0.05, -0.03, 0.02], [5.0, -0.08, 0.06, -0.1]):
        x = plant.hold(x, u, 0.5)
        assert np.linalg.norm(x[6:10]) == pytest.approx(1.0, abs=1e-13)
    assert np.linalg.norm(x[10:13]) > 1.0          # it really spun


def test_plant_dynamics_agree_with_the_float32_kernel():
    """Independent implementations: the kernel's Euler increment / dt is the plant's derivative."""
    rng = np.random.default_rng(3)
    model = Quadrotor(VEHICLE)
    for _ in range(5):
        x = rng.normal(size=13)
        x[6:10] /= np.linalg.norm(x[6:10])
        u = np.array([rng.uniform(0, 12), *rng.uniform(-0.2, 0.2, 3)])
        x_next, _ = model.step([np.float32(v) for v in x], [np.float32(v) for v in u], np.zeros(model.params.size, np.float32))
        euler = (np.array(x_next, dtype=float) - x) / VEHICLE.dt_s
        exact = rigid_body_derivative(x, u, VEHICLE.mass_kg, VEHICLE.inertia_kg_m2, VEHICLE.gravity_m_s2, (0, 0, 0))
        assert np.allclose(euler, exact, atol=2e-4 * (1 + np.abs(exact).max()))


def test_plant_clips_to_actuator_limits():
    plant = Plant()
    big = plant.hold(hover_state(), [100.0, 5.0, -5.0, 1.0], 0.1)
    clipped = plant.hold(hover_state(), VEHICLE.u_max[:1] + (1.0, -1.0, 0.19), 0.1)
    assert np.array_equal(big, clipped)


def test_mismatch_and_disturbance():
    heavy = Plant(config=PlantConfig(mass_scale=2.0))
    x = heavy.hold(hover_state(), HOVER, 0.2)                     # half the thrust it needs: a = -g/2
    assert x[2] == pytest.approx(-0.25 * VEHICLE.gravity_m_s2 * 0.2 ** 2, rel=1e-9)
    pushed = Plant(config=PlantConfig(force_n=(0.68, 0.0, 0.0)))
    x = pushed.hold(hover_state(), HOVER, 0.2)                    # a = 1 m/s^2 along x
    assert x[0] == pytest.approx(0.5 * 0.2 ** 2, rel=1e-9)
    noisy = [Plant(config=PlantConfig(random_force_std_n=1.0, disturbance_seed=5)).draw_force() for _ in range(2)]
    assert np.array_equal(noisy[0], noisy[1]) and np.abs(noisy[0]).max() > 0
    with pytest.raises(ValueError, match="sub-step"):
        Plant().hold(hover_state(), HOVER, 0.0105)


# ---- sampling ----------------------------------------------------------------------------------------

def test_sampling_shapes_clipping_and_reproducibility():
    nominal = np.tile(HOVER, (25, 1))
    u = sample_inputs(np.random.default_rng(7), nominal, (20.0, 2.0, 2.0, 1.0), 64, VEHICLE.u_min, VEHICLE.u_max)
    assert u.shape == (64, 25, 4) and u.dtype == np.float32
    lo, hi = np.float32(VEHICLE.u_min), np.float32(VEHICLE.u_max)
    assert np.all(u >= lo) and np.all(u <= hi)
    assert np.any(u == lo) and np.any(u == hi)                   # the wide sigma really hit both limits
    again = sample_inputs(np.random.default_rng(7), nominal, (20.0, 2.0, 2.0, 1.0), 64, VEHICLE.u_min, VEHICLE.u_max)
    other = sample_inputs(np.random.default_rng(8), nominal, (20.0, 2.0, 2.0, 1.0), 64, VEHICLE.u_min, VEHICLE.u_max)
    assert u.tobytes() == again.tobytes() and u.tobytes() != other.tobytes()
    with pytest.raises(ValueError, match="sigma"):
        sample_inputs(np.random.default_rng(0), nominal, (1.0, 0.0, 1.0, 1.0), 4, VEHICLE.u_min, VEHICLE.u_max)


def test_correlated_sampling_keeps_sigma_and_correlates_neighbours():
    nominal, sigma = np.tile(HOVER, (25, 1)), (1.0, 0.02, 0.02, 0.005)
    args = (nominal, sigma, 4000, VEHICLE.u_min, VEHICLE.u_max)
    white = sample_inputs(np.random.default_rng(3), *args)
    assert sample_inputs(np.random.default_rng(3), *args, correlation=0.0).tobytes() == white.tobytes()
    eps = (sample_inputs(np.random.default_rng(3), *args, correlation=0.8).astype(np.float64) - nominal) / sigma
    assert np.array_equal(eps[:, 0], (white[:, 0].astype(np.float64) - nominal[0]) / sigma)   # e_0 = n_0
    assert np.allclose(eps[:, :, 1:].std(axis=0), 1.0, atol=0.06)               # every step keeps sigma
    lag1 = np.mean(eps[:, 1:, 1:] * eps[:, :-1, 1:])
    assert lag1 == pytest.approx(0.8, abs=0.03)
    with pytest.raises(ValueError, match="correlation"):
        sample_inputs(np.random.default_rng(0), *args, correlation=1.0)
    with pytest.raises(ValueError, match="sampling_correlation"):
        load_scenario("reach", {"sampling_correlation": 1.0})


def test_sampling_modes():
    u_star = np.arange(12.0).reshape(3, 4)
    v = np.array([6.0, 0.1, 0.2, 0.3])
    assert np.array_equal(nominal_sequence("paper", v, u_star), np.tile(v, (3, 1)))
    assert np.array_equal(nominal_sequence("standard", v, u_star), u_star[[1, 2, 2]])
    with pytest.raises(ValueError, match="sampling mode"):
        nominal_sequence("bogus", v, u_star)


# ---- weights -----------------------------------------------------------------------------------------

def test_corrected_weights_favour_the_best_rollout():
    j = np.array([5.0, 1.0, 9.0, 3.0], dtype=np.float32)
    w = rollout_weights(j, "normalized", h=4.0)
    assert np.argmax(w) == 1 and w[1] == 1.0 and w[2] == pytest.approx(math.exp(-4.0))
    assert list(np.argsort(-w)) == list(np.argsort(j))
    printed = np.exp(-4.0 * (j - j.max()) / (j.min() - j.max()))   # the formula as the paper prints it
    assert np.argmax(printed) == 2                                  # ...favours the worst one


def test_weights_equal_costs_nonfinite_and_lambda():
    assert np.array_equal(rollout_weights(np.full(5, 2.5, np.float32), "normalized", h=10.0), np.ones(5))
    j = np.array([np.nan, 2.0, np.inf, 4.0, -np.inf], dtype=np.float32)
    w = rollout_weights(j, "normalized", h=1.0)
    assert w.tolist() == [0.0, 1.0, 0.0, pytest.approx(math.exp(-1.0)), 0.0]
    assert rollout_weights(np.full(3, np.nan, np.float32), "lambda", lam=1.0) is None
    w = rollout_weights(np.array([1.0, 3.0], np.float32), "lambda", lam=2.0)
    assert w.tolist() == [1.0, pytest.approx(math.exp(-1.0))]
    u = np.arange(2 * 3 * 4, dtype=np.float32).reshape(2, 3, 4)
    assert np.allclose(weighted_sequence([1.0, 3.0], u), 0.25 * u[0] + 0.75 * u[1])
    with pytest.raises(ValueError, match="h > 0"):
        rollout_weights(j, "normalized", h=0.0)


def test_median_weights_ignore_the_outliers():
    """One rollout through the box (cost 1000) must not flatten the weights of the others."""
    j = np.array([1.0, 2.0, 3.0, 4.0, 1000.0], dtype=np.float32)
    w = rollout_weights(j, "median", h=2.0)
    assert w[0] == 1.0 and w[2] == pytest.approx(math.exp(-2.0)) and w[1] == pytest.approx(math.exp(-1.0))
    assert rollout_weights(j, "normalized", h=2.0)[3] > 0.98                   # what normalized does
    assert rollout_weights(np.array([1.0, 1.0, 1.0, 5.0], np.float32), "median", h=2.0).tolist() == [1, 1, 1, 0]
    with pytest.raises(ValueError, match="h > 0"):
        rollout_weights(j, "median", h=0.0)


def test_reference_integrator_integrates_near_the_target_only():
    integ = ReferenceIntegrator((0.5, 0.5, 0.5), gain=2.0, period_s=0.02, radius_m=0.1, limit_m=0.05)
    assert np.array_equal(integ.update((0.5, 0.5, 0.3)), (0.5, 0.5, 0.5))      # 0.2 m away: no integration
    ref = integ.update((0.45, 0.5, 0.5))                                       # 5 cm short in x
    assert ref.tolist() == [0.5 + 2.0 * 0.02 * 0.05, 0.5, 0.5]
    for _ in range(1000):
        ref = integ.update((0.45, 0.5, 0.52))
    assert ref.tolist() == [0.55, 0.5, 0.45]                                   # clipped to the limit
    assert np.array_equal(ReferenceIntegrator((0, 0, 0)).update((0.01, 0, 0)), (0, 0, 0))   # gain 0: off
    with pytest.raises(ValueError, match="gain"):
        ReferenceIntegrator((0, 0, 0), gain=-1.0)


def test_integral_action_removes_the_mismatch_offset():
    """Mass +10 %, 0.3 N wind, the disturbance observer off: without integral action the vehicle holds
    a steady offset."""
    mismatch = {"duration_s": 3.0, "rollouts": 64, "initial_position": [0.5, 0.5, 0.5], "seed": 1,
                "plant.mass_scale": 1.1, "plant.force_n": [0.3, 0.0, 0.0], "observer.gain": 0.0}
    errors = {}
    for gain in (0.0, 1.5):
        scenario = load_scenario("reach", {**mismatch, "integral.gain": gain})
        with GoldenEngine(scenario.array_config()) as engine:
            flight = fly(scenario, engine, progress=False)
        errors[gain] = flight_metrics(scenario, flight, "golden")["final_error_m"]
        assert flight.reference_offsets_m.shape == (150, 3)
    assert errors[0.0] > 0.05 and errors[1.5] < 0.02
    assert flight.reference_offsets_m[-1, 0] < -0.02                            # leans into the wind


def test_segment_box_intersection():
    lo, hi = (0.0, 0.0, 0.0), (1.0, 1.0, 1.0)
    assert segment_hits_box((-1, 0.5, 0.5), (2, 0.5, 0.5), lo, hi)              # straight through
    assert segment_hits_box((-1, 0.5, 0.5), (0, 0.5, 0.5), lo, hi)              # ends on a face
    assert not segment_hits_box((-1, 0.5, 0.5), (-0.1, 0.5, 0.5), lo, hi)       # stops short
    assert not segment_hits_box((-1, 1.5, 0.5), (2, 1.5, 0.5), lo, hi)          # passes beside it
    assert not segment_hits_box((-0.5, 0.6, 0.5), (0.5, 1.6, 0.5), lo, hi)      # misses the corner
    assert segment_hits_box((-0.5, 0.4, 0.5), (0.5, 1.4, 0.5), lo, hi)          # clips the corner


def test_detour_reference_goes_round_the_wall():
    """The obstacle scenario's cost box without its margin: x [0.025, 0.475], y and z [-0.17, 0.67]; target beyond it."""
    lo, hi, target = (0.025, -0.17, -0.17), (0.475, 0.67, 0.67), (0.5, 0.5, 0.5)
    assert detour_reference((0.0, 0.3, 0.2), target, lo, hi, 0.1).tolist() == [0.0, 0.77, 0.2]   # sideways first
    assert detour_reference((0.0, 0.7, 0.2), target, lo, hi, 0.1).tolist() == [0.5, 0.77, 0.5]   # then across
    assert detour_reference((0.3, 0.75, 0.4), target, lo, hi, 0.1).tolist() == [0.5, 0.77, 0.5]
    assert detour_reference((0.49, 0.6, 0.5), target, lo, hi, 0.1).tolist() == list(target)      # way clear
    assert detour_reference((0.0, 0.3, 0.2), (0.0, 0.2, 0.8), lo, hi, 0.1).tolist() == [0.0, 0.2, 0.8]
    scenario = load_scenario("obstacle", {"duration_s": 0.1, "rollouts": 16, "guide.clearance_m": 0.1,
                                          "integral.gain": 0.0, "obstacle.margin_m": 0.0})
    with GoldenEngine(scenario.array_config()) as engine:
        flight = fly(scenario, engine, progress=False)
    assert np.array_equal(flight.references_m[0], detour_reference((0, 0, 0), target, lo, hi, 0.1))
    assert not np.array_equal(flight.references_m[0], target)


class _FixedEngine:
    """Returns the same (seeded) costs for every batch, or all NaN."""

    def __init__(self, nan=False):
        self.nan = nan

    def costs(self, x0, u_seq, params):
        if self.nan:
            return np.full(u_seq.shape[0], np.nan, np.float32)
        return u_seq[:, :, 0].sum(axis=1) ** 2 / 100


def test_all_nonfinite_keeps_previous_command_and_counts():
    cfg = MPPIConfig(rollouts=8, horizon=5)
    ctl = MPPIController(_FixedEngine(), CostParams.default(), cfg)
    ctl.step(np.zeros(13, np.float32))
    before = ctl.u_current.copy()
    ctl.engine = _FixedEngine(nan=True)
    info = ctl.step(np.zeros(13, np.float32))
    assert info.kept_previous and np.array_equal(info.command, before)
    assert ctl.batches_without_finite_cost == 1 and ctl.nonfinite_costs == 8


def test_controller_is_a_deterministic_function_of_seed_and_costs():
    def commands(seed):
        ctl = MPPIController(_FixedEngine(), CostParams.default(), MPPIConfig(rollouts=16, horizon=5, seed=seed))
        return np.array([ctl.step(np.zeros(13, np.float32)).command for _ in range(10)]).tobytes()
    assert commands(3) == commands(3) != commands(4)


# ---- scenarios ---------------------------------------------------------------------------------------

def test_shipped_scenarios_load():
    reach, obstacle = load_scenario("reach"), load_scenario("obstacle")
    assert reach["target"] == obstacle["target"] == (0.5, 0.5, 0.5) and reach.obstacle is None
    lo, hi = obstacle.obstacle
    assert all(a <= 0.25 <= b for a, b in zip(lo, hi))            # on the straight path
    params = obstacle.cost_params()
    inflate = VEHICLE.radius_m + obstacle["obstacle.margin_m"]
    assert np.allclose(params.box_lo, np.array(lo) - inflate)
    assert np.allclose(params.box_hi, np.array(hi) + inflate)
    assert params.to_vector().shape == (Quadrotor.params.size,)
    assert obstacle.array_config().horizon == 25 and obstacle.array_config().max_rollouts >= 200


@pytest.mark.parametrize("key, value, field", [
    ("rollouts", 0, "rollouts"), ("rollouts", 1.5, "rollouts"), ("horizon", 0, "horizon"),
    ("sigma", [1.0, 0.0, 1.0, 1.0], "sigma"), ("sigma", [1.0, 2.0], "sigma"), ("h", 0.0, "'h'"),
    ("lambda", -1.0, "lambda"), ("duration_s", 0.0, "duration_s"), ("sampling", "bogus", "sampling"),
    ("weighting", "max", "weighting"), ("target", [1.0, 2.0], "target"), ("obstacle.lo", [0.3, 0.0, 0.0], "obstacle.lo"),
    ("obstacle.penalty", -1.0, "obstacle.penalty"), ("array.stage_size", 7, "array.stage_size"),
    ("timing.compute_latency_s", 0.0005, "timing.compute_latency_s"), ("no_such_field", 1, "no_such_field"),
    ("cost.position", "x", "cost.position"), ("seed", True, "seed"), ("smoothing.window", 4, "smoothing.window"),
    ("smoothing.window", 0, "smoothing.window"), ("smoothing.order", 9, "smoothing.order"),
])
def test_bad_scenario_values_name_the_field(key, value, field):
    with pytest.raises(ValueError, match=field.replace(".", r"\.")):
        load_scenario("obstacle", {key: value})


def test_overrides_parse_as_toml():
    got = parse_overrides(["target=[0.2,-0.3,0.4]", "rollouts=100", "obstacle.penalty=1e4", "sampling=paper",
                           'weighting="lambda"'])
    assert got == {"target": [0.2, -0.3, 0.4], "rollouts": 100, "obstacle.penalty": 1e4, "sampling": "paper",
                   "weighting": "lambda"}
    scenario = load_scenario("reach", got)
    assert scenario["target"] == (0.2, -0.3, 0.4) and scenario["rollouts"] == 100
    with pytest.raises(ValueError, match="KEY=VALUE"):
        parse_overrides(["rollouts"])
    with pytest.raises(ValueError, match="obstacle.lo"):
        load_scenario("reach", {"obstacle.lo": [0.0, 0.0, 0.0]})      # hi missing


def test_engine_fit_is_checked_naming_the_field():
    scenario = load_scenario("reach")
    with pytest.raises(ValueError, match="'rollouts'"):
        scenario.check_engine(ArrayConfig(horizon=25, max_rollouts=100))
    with pytest.raises(ValueError, match="'horizon'"):
        scenario.check_engine(ArrayConfig(horizon=20, max_rollouts=256, stage_size=5))


# ---- closed loop and metrics -------------------------------------------------------------------------

def test_short_golden_flight_heads_for_the_target():
    scenario = load_scenario("reach", {"duration_s": 0.5, "rollouts": 64})
    with GoldenEngine(scenario.array_config()) as engine:
        flight = fly(scenario, engine, progress=False)
    m = flight_metrics(scenario, flight, "golden")
    start = np.linalg.norm(np.subtract(scenario["target"], scenario["initial_position"]))
    assert flight.states.shape == (26, 13) and flight.commands.shape == (25, 4)
    assert m["final_error_m"] < 0.85 * start and flight.states[-1, 2] > 0.1
    with GoldenEngine(scenario.array_config()) as engine:
        again = fly(scenario, engine, progress=False)
    assert again.commands.tobytes() == flight.commands.tobytes()


def test_latency_delays_the_commands():
    """Re-fly the recorded commands 1 ms at a time with the documented schedule: same states, bit for bit."""
    latency_ms, period_ms = 30, 20
    scenario = load_scenario("reach", {"duration_s": 0.1, "rollouts": 16, "timing.compute_latency_s": 0.03})
    with GoldenEngine(scenario.array_config()) as engine:
        flight = fly(scenario, engine, progress=False)
    assert np.allclose(flight.command_t_s, flight.t_s[:-1] + 0.03)
    plant, x, states = Plant(), hover_state(), [hover_state()]
    for ms in range(len(flight.commands) * period_ms):
        k = (ms - latency_ms) // period_ms                  # the command computed at t_k acts from t_k + 30 ms
        x = plant.hold(x, flight.initial_command if k < 0 else flight.commands[k], 0.001)
        if (ms + 1) % period_ms == 0:
            states.append(x)
    assert np.array_equal(np.array(states), flight.states)
    assert not np.array_equal(flight.commands[0], flight.initial_command)   # the delay mattered


def test_settle_time_and_clearance():
    t = np.arange(6) * 0.1
    assert settle_time(t, [0.5, 0.2, 0.04, 0.06, 0.01, 0.0]) == pytest.approx(0.4)
    assert settle_time(t, [0.5, 0.2, 0.04, 0.03, 0.01, 0.06]) is None
    assert settle_time(t, [0.0] * 6) == 0.0
    c = box_clearance([[2.0, 0.5, 0.5], [0.5, 0.5, 0.5], [0.9, 0.5, 0.5]], (0, 0, 0), (1, 1, 1), 0.25)
    assert np.allclose(c, [0.75, -0.75, -0.35])


# ---- command line ------------------------------------------------------------------------------------

def test_cli_run_golden_writes_every_output(tmp_path, capsys):
    out = tmp_path / "run"
    rc = main(["run", "obstacle", "--engine", "golden", "--out", str(out), "--quiet", "--set", "duration_s=0.5",
               "--set", "rollouts=32"])
    assert rc == 0
    for name in ("trajectory_3d.png", "position.png", "inputs.png", "trajectory.npz", "trajectory.csv",
                 "metrics.json", "scenario.json"):
        assert (out / name).stat().st_size > 0, name
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["N"] == 32 and metrics["H"] == 25 and metrics["engine"] == "golden"
    assert metrics["min_clearance_m"] is not None and metrics["collided"] is False
    for key in ("final_error_m", "settle_time_s", "rms_error_last5s_m", "input_total_variation", "nonfinite_costs",
                "batches_without_finite_cost", "wall_time_s"):
        assert key in metrics
    csv = np.genfromtxt(out / "trajectory.csv", delimiter=",", names=True)
    assert len(csv) == 26 and csv["t_s"][-1] == pytest.approx(0.5)
    assert "obstacle: min clearance" in capsys.readouterr().out


@pytest.mark.parametrize("argv, message", [
    (["run", "reach", "--engine", "modelsim"], "unknown engine 'modelsim'"),
    (["run", "reach", "--engine", "golden", "--set", "rollout=3"], "unknown scenario field 'rollout'"),
    (["run", "no_such_scenario", "--engine", "golden"], "no scenario 'no_such_scenario'"),
    (["paper", "--engine", "golden", "--set", "rollouts=5"], "rollouts"),
    (["paper", "--engine", "golden", "--timing", "fast"], "--timing 'fast'"),
])
def test_cli_errors_before_any_work(argv, message, tmp_path, capsys):
    assert main(argv + ["--out", str(tmp_path / "out")]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("command", [["run", "reach", "--engine", "golden"], ["verilog"],
                                     ["synth", "-P", "1", "-H", "5", "-S", "1"]])
def test_cli_fold_budget_checked_before_any_work(command, tmp_path, capsys):
    """--fold: an unknown kind or a bad count is a usage error naming it; a budget without a unit
    kind the quadrotor needs is refused naming the kind and the stage, before anything is written."""
    out = [] if command[0] == "synth" else ["--out", str(tmp_path / "out")]
    for budget, message in (("addsub=4,alu=1", "Unknown unit kind 'alu'"),
                            ("addsub=4,mul=-1", "'mul' must be a non-negative integer, not -1")):
        with pytest.raises(SystemExit):
            main(command + ["--fold", budget] + out)
        assert message in capsys.readouterr().err
    assert main(command + ["--fold", "addsub=4,mul=4"] + out) == 2
    assert "cannot fold the quadrotor rollout stage: Folding budget has 0 'cmp' units" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_cli_paper_golden_writes_the_comparison(tmp_path):
    out = tmp_path / "paper"
    assert main(["paper", "--engine", "golden", "--out", str(out), "--quiet", "--scenarios", "reach",
                 "--set", "duration_s=0.1"]) == 0
    table = (out / "metrics.md").read_text()
    assert "| reach | gpu | golden | 2000 | 0.02 / 0.02 |" in table and "| reach | accel | golden | 200 | 0.02 / 0 |" in table
    for name in ("reach_trajectory_3d.png", "reach_position.png", "reach_inputs.png", "metrics.json",
                 "reach_gpu/metrics.json", "reach_accel/trajectory.npz"):
        assert (out / name).is_file(), name


# ---- one vehicle: the engine's configuration -----------------------------------------------------------

HEAVY = QuadrotorParams(mass_kg=0.816)           # the Hummingbird with 20 % more mass


def test_vehicle_is_part_of_the_configuration():
    assert ArrayConfig().vehicle == VEHICLE and ArrayConfig().tag == "p1_h25_s1_n256_quadrotor"   # default unchanged
    heavy = ArrayConfig(vehicle=HEAVY)
    assert heavy.model_tag == "quadrotor_v83cccdd0" and heavy.tag == "p1_h25_s1_n256_quadrotor_v83cccdd0"
    assert ArrayConfig(vehicle=QuadrotorParams(mass_kg=0.816, inertia_kg_m2=[0.007, 0.007, 0.012])) == heavy
    assert heavy.build_model().two_dt_over_m == np.float32(2 * 0.02 / 0.816)
    assert ArrayConfig().build_model().two_dt_over_m == np.float32(2 * 0.02 / 0.68)
    di = ArrayConfig(model="double_integrator")                 # a model without vehicle parameters
    assert di.tag == "p1_h25_s1_n256_double_integrator" and di.build_model().name == "double_integrator"
    with pytest.raises(ValueError, match="'double_integrator' has no vehicle parameters"):
        ArrayConfig(model="double_integrator", vehicle=HEAVY)
    with pytest.raises(TypeError, match="must be a QuadrotorParams, not tuple"):
        ArrayConfig(vehicle=(0.68,))
    with pytest.raises(ValueError, match="mass_kg must be a finite number > 0, not -1"):
        QuadrotorParams(mass_kg=-1)
    with pytest.raises(ValueError, match="u_min .* must not exceed u_max"):
        QuadrotorParams(u_min=(30.0, -1.0, -1.0, -0.19))


def test_golden_engine_computes_the_configured_vehicle():
    scenario = load_scenario("reach", {"horizon": 5, "array.stage_size": 1, "rollouts": 8})
    u = np.random.default_rng(1).normal(7.0, 1.0, (8, 5, 4)).astype(np.float32)
    x0 = hover_state().astype(np.float32)
    light = GoldenEngine(scenario.array_config()).costs(x0, u, scenario.cost_params())
    heavy = GoldenEngine(replace(scenario.array_config(), vehicle=HEAVY)).costs(x0, u, scenario.cost_params())
    assert not np.array_equal(light.view(np.uint32), heavy.view(np.uint32))


def test_flight_takes_the_vehicle_from_the_engine():
    """Model, controller and plant fly the engine's vehicle: re-flying the commands on a plant of that
    vehicle gives the recorded states bit for bit, on the default vehicle's plant it does not."""
    scenario = load_scenario("reach", {"duration_s": 0.1, "rollouts": 16})
    with GoldenEngine(replace(scenario.array_config(), vehicle=HEAVY)) as engine:
        flight = fly(scenario, engine, progress=False)
        assert fly(scenario, engine, vehicle=HEAVY, progress=False).commands.tobytes() == flight.commands.tobytes()
    assert flight.vehicle == HEAVY and flight.initial_command[0] == HEAVY.hover_thrust_n
    for vehicle, same in ((HEAVY, True), (VEHICLE, False)):
        plant, x, states = Plant(vehicle), hover_state(), [hover_state()]
        for command in flight.commands:
            x = plant.hold(x, command, 0.02)
            states.append(x)
        assert np.array_equal(np.array(states), flight.states) == same


def test_flight_refuses_an_engine_of_another_vehicle():
    scenario = load_scenario("reach", {"duration_s": 0.1, "rollouts": 16})
    with GoldenEngine(scenario.array_config()) as engine:
        with pytest.raises(ValueError, match=r"built for vehicle QuadrotorParams\(mass_kg=0\.68.*"
                                             r"not for the requested vehicle QuadrotorParams\(mass_kg=0\.816"):
            fly(scenario, engine, vehicle=HEAVY, progress=False)
    with pytest.raises(ValueError, match="flies a quadrotor; .* model 'double_integrator'"):
        fly(scenario, GoldenEngine(ArrayConfig(model="double_integrator")), progress=False)
    with pytest.raises(ValueError, match="no ArrayConfig 'cfg'"):
        fly(scenario, _FixedEngine(), progress=False)


def test_batch_check_names_the_bad_parameter_vector():
    from hw.engine_protocol import Engine
    engine = GoldenEngine(ArrayConfig(horizon=5, max_rollouts=4))
    assert isinstance(engine, Engine) and not isinstance(_FixedEngine(), Engine)
    u = np.zeros((2, 5, 4), np.float32)
    n = Quadrotor.params.size
    with pytest.raises(ValueError, match=rf"shape \({n},\) for model 'quadrotor', not \({n - 1},\)"):
        engine.costs(np.zeros(13, np.float32), u, _Vector(np.zeros(n - 1, np.float32)))
    with pytest.raises(TypeError, match="must be float32, not float64"):
        engine.costs(np.zeros(13, np.float32), u, _Vector(np.zeros(n)))
    with pytest.raises(TypeError, match="to_vector"):
        engine.costs(np.zeros(13, np.float32), u, np.zeros(n, np.float32))


class _Vector:
    def __init__(self, p):
        self.p = p

    def to_vector(self):
        return self.p


def test_layers_sim_never_imports_host():
    """host -> sim -> hw: no module of sim/ (or hw/) imports host, at any depth of a function."""
    import ast
    from pathlib import Path
    root = Path(__file__).resolve().parents[1]
    for package, forbidden in (("sim", {"host"}), ("hw", {"host", "sim"})):
        for path in (root / package).rglob("*.py"):
            for node in ast.walk(ast.parse(path.read_text())):
                names = [a.name for a in node.names] if isinstance(node, ast.Import) else \
                    [node.module or ""] if isinstance(node, ast.ImportFrom) and not node.level else []
                bad = [n for n in names if n.split(".")[0] in forbidden]
                assert not bad, f"{path.relative_to(root)}:{node.lineno} imports {bad[0]}"
