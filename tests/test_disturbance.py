"""The disturbance observer (host/mppi/disturbance.py): it finds what the model misses, it reaches the
kernel as dv_ext, and bad settings are refused before a flight."""

import numpy as np
import pytest

from host.closed_loop import fly, open_engine
from host.mppi import CostParams, DisturbanceObserver
from host.plant import Plant, PlantConfig, hover_state
from host.scenario import load_scenario, parse_overrides
from hw.kernel.quadrotor import PARAMS, QuadrotorParams


def test_estimate_converges_to_what_the_model_misses():
    """Hover thrust on a plant 10 % heavier, with a 0.3 N wind and a thrust constant 5 % low: the
    estimate converges to the plant's own missing acceleration (force over true mass plus the
    thrust the wrong mass and constant turn into), to 1e-6 m/s^2 once settled."""
    vehicle = QuadrotorParams()
    plant = Plant(vehicle, PlantConfig(mass_scale=1.1, thrust_scale=0.95, force_n=(0.3, -0.1, 0.0)))
    observer = DisturbanceObserver(vehicle, period_s=0.02, gain=0.3)
    u = np.array([vehicle.hover_thrust_n, 0.0, 0.0, 0.0])
    x = hover_state((0.0, 0.0, 1.0))
    for _ in range(120):
        estimate = observer.update(x)
        x = plant.hold(x, u, 0.02, force_n=plant.config.force_n)
        observer.acted([(0.015, u), (0.005, u)])              # as with a 15 ms compute latency
    want = plant.missing_acceleration(x, u, plant.config.force_n)
    assert np.linalg.norm(want) > 1.0                      # a real disturbance
    assert np.allclose(observer.update(x), want, atol=1e-6), (estimate, want)
    assert np.array_equal(observer.dv_ext(0.02), (observer.estimate * 0.02).astype(np.float32))


def test_no_mismatch_no_estimate_and_gain_zero_is_off():
    """The observer's model is the plant's integrator at the nominal vehicle: without mismatch the
    residual is exactly zero; with gain 0 the estimate stays zero whatever the plant."""
    vehicle = QuadrotorParams()
    u = np.array([vehicle.hover_thrust_n + 0.5, 0.01, -0.02, 0.003])
    for config, gain in ((PlantConfig(), 0.5), (PlantConfig(mass_scale=1.3, force_n=(1.0, 0, 0)), 0.0)):
        plant, observer = Plant(vehicle, config), DisturbanceObserver(vehicle, gain=gain)
        x = hover_state((0.0, 0.0, 1.0))
        for _ in range(10):
            observer.update(x)
            x = plant.hold(x, u, 0.02)
            observer.acted([(0.02, u)])
        assert np.array_equal(observer.update(x), np.zeros(3))


def test_the_estimate_is_a_kernel_parameter():
    params = CostParams.default()
    assert params.to_vector()[PARAMS.offset("dv_ext"):][:3].tolist() == [0.0, 0.0, 0.0]
    moved = params.with_disturbance([0.001, -0.002, 0.25])
    assert moved.to_vector()[PARAMS.offset("dv_ext"):][:3].tolist() == np.float32([0.001, -0.002, 0.25]).tolist()
    with pytest.raises(ValueError, match=r"dv_ext must be 3 finite numbers .*nan"):
        params.with_disturbance([0.0, float("nan"), 0.0])


@pytest.mark.parametrize("field, value, message", [
    ("gain", 1.5, "gain must be a finite number in \\[0, 1\\], not 1.5"),
    ("gain", -0.1, "gain must be a finite number in \\[0, 1\\], not -0.1"),
    ("gain", float("nan"), "gain must be a finite number in \\[0, 1\\], not nan"),
    ("limit_m_s2", -1.0, "limit_m_s2 must be a finite number >= 0, not -1.0"),
])
def test_bad_observer_settings_are_refused(field, value, message):
    with pytest.raises(ValueError, match=message):
        DisturbanceObserver(QuadrotorParams(), **{field: value})


def test_bad_scenario_observer_fields_are_refused_at_load():
    with pytest.raises(ValueError, match="'observer.gain' must be at most 1"):
        load_scenario("reach", parse_overrides(["observer.gain=2"]))
    with pytest.raises(ValueError, match="'observer.gain' must be >= 0"):
        load_scenario("reach", parse_overrides(["observer.gain=-1"]))


def test_observer_removes_the_steady_offset():
    """reach, N = 100, 4 s, mass +10 % and a 0.3 N wind, integral action off: the offset the model
    cannot explain stays without the observer and goes with it; its estimate ends near the missing
    acceleration."""
    base = ["rollouts=100", "duration_s=4.0", "integral.gain=0", "plant.mass_scale=1.1",
            "plant.force_n=[0.3,0,0]"]
    errors = {}
    for gain in (0.0, 0.3):
        scenario = load_scenario("reach", parse_overrides(base + [f"observer.gain={gain}"]))
        with open_engine("golden", scenario.array_config()) as engine:
            flight = fly(scenario, engine, progress=False)
        errors[gain] = np.linalg.norm(flight.states[-1, :3] - np.array(scenario["target"]))
        late = flight.t_s[:-1] >= 2.0
        miss = np.linalg.norm(flight.disturbance_m_s2[late] - flight.missing_m_s2[late], axis=1).mean()
    assert errors[0.3] < 0.5 * errors[0.0] and errors[0.0] > 0.03, errors
    assert miss < 0.2 * np.linalg.norm(flight.missing_m_s2[late], axis=1).mean()
