"""The Savitzky-Golay smoothing of the averaged sequence (host.mppi.smoothing) and its use by the controller."""

import numpy as np
import pytest

from host.closed_loop import fly
from host.mppi import (CostParams, MPPIConfig, MPPIController, SequenceSmoother, rollout_weights,
                       savitzky_golay_coefficients, weighted_sequence)
from host.scenario import load_scenario
from test_onchip_averaging_host import HostAveragingRecorder


@pytest.mark.parametrize("window, order", [(1, 0), (5, 0), (5, 2), (9, 2), (9, 3), (13, 4)])
def test_coefficients_reproduce_polynomials_up_to_the_order(window, order):
    c = savitzky_golay_coefficients(window, order)
    k = np.arange(window) - window // 2
    rng = np.random.default_rng(window * 10 + order)
    for degree in range(order + 1):
        poly = rng.normal(size=degree + 1)
        values = np.polyval(poly, k + 0.3)                      # any polynomial, evaluated at the centre
        assert c @ values == pytest.approx(np.polyval(poly, 0.3), abs=1e-9)
    above = order + 1 if order % 2 else order + 2               # the next even degree (odd ones vanish by symmetry)
    if window > above:                                          # is not kept: k^d is 0 at the centre, its fit is not
        assert abs(c @ (k.astype(float) ** above)) > 1e-6


def test_noise_variance_falls_by_the_sum_of_squared_weights():
    window, order, horizon, nu = 9, 2, 25, 4
    c = savitzky_golay_coefficients(window, order)
    rng = np.random.default_rng(0)
    sequences = rng.normal(size=(4000, horizon, nu))
    out = np.array([SequenceSmoother(window, order, np.zeros(nu)).smooth(s) for s in sequences])
    interior = out[:, window // 2: horizon - window // 2]      # no padding inside the window
    assert interior.var() == pytest.approx((c * c).sum(), rel=0.05)
    assert (c * c).sum() < 0.3                                  # 9-step quadratic: noise std x 0.51


def test_smoother_sees_the_applied_past_and_the_repeated_last_step():
    window, order, horizon = 5, 2, 6
    c = savitzky_golay_coefficients(window, order)
    start = np.array([1.0, 2.0])
    smoother = SequenceSmoother(window, order, start)
    u = np.arange(horizon * 2, dtype=float).reshape(horizon, 2) ** 1.5
    first = smoother.smooth(u)
    padded = np.vstack([start, start, u, u[-1], u[-1]])
    assert np.allclose(first, [c @ padded[t:t + window] for t in range(horizon)], rtol=0, atol=1e-12)
    smoother.keep(np.array([7.0, 8.0]))                        # a kept command joins the past too
    second = smoother.smooth(u)
    padded = np.vstack([first[0], [7.0, 8.0], u, u[-1], u[-1]])
    assert np.allclose(second[0], c @ padded[0:window], rtol=0, atol=1e-12)


def test_a_trend_that_continues_the_past_is_kept_exactly():
    window, order, horizon = 9, 2, 25
    t = np.arange(-(window // 2), horizon, dtype=float)
    ramp = np.stack([0.1 * t * t - t + 5, 0.02 * t], axis=1)   # quadratic in time
    smoother = SequenceSmoother(window, order, ramp[0])
    smoother.applied.extend(ramp[:window // 2])
    out = smoother.smooth(ramp[window // 2:])
    keep = horizon - window // 2                                # the tail sees the repeated last step
    assert np.allclose(out[:keep], ramp[window // 2:][:keep], rtol=0, atol=1e-9)


def test_window_one_is_the_identity():
    u = np.random.default_rng(1).normal(size=(7, 4))
    assert np.array_equal(SequenceSmoother(1, 0, np.zeros(4)).smooth(u), u)
    assert np.array_equal(SequenceSmoother(1, 2, np.zeros(4)).smooth(u), u)     # window 1: the order is moot


@pytest.mark.parametrize("window, order, match", [(4, 1, "window .* odd"), (0, 0, "window"), (True, 0, "window"),
                                                  (9, 9, "order"), (9, -1, "order"), (5, 1.0, "order"), (1, -1, "order")])
def test_bad_filters_name_the_value(window, order, match):
    with pytest.raises(ValueError, match=match):
        savitzky_golay_coefficients(window, order)
    with pytest.raises(ValueError, match=match):
        MPPIConfig(smoothing_window=window, smoothing_order=order)


class _NoisyEngine:
    """Costs that are random but fixed by the batch: the average is noise around the nominal."""

    def __init__(self):
        self.rng = np.random.default_rng(5)

    def costs(self, x0, u_seq, params):
        return self.rng.uniform(0, 10, len(u_seq)).astype(np.float32)


def test_controller_commands_the_smoothed_sequence_and_chatters_less():
    def commands(window, order):
        ctl = MPPIController(_NoisyEngine(), CostParams.default(),
                             MPPIConfig(rollouts=32, horizon=25, smoothing_window=window, smoothing_order=order))
        out = []
        for _ in range(60):
            info = ctl.step(np.zeros(13, np.float32))
            assert np.array_equal(info.command, ctl.u_star[0]) and np.array_equal(info.u_star, ctl.u_star)
            out.append(info.command)
        return np.array(out)
    rough, smooth = commands(1, 0), commands(9, 2)
    tv = lambda c: np.abs(np.diff(c, axis=0)).sum(axis=0)
    assert np.all(tv(smooth) < 0.6 * tv(rough))


def test_shipped_obstacle_flight_commands_the_filtered_average():
    """The obstacle scenario's own filter: every command is the Savitzky-Golay weights over the
    commands applied before it and the batch's float64 median-weighted average (recomputed here
    from the recorded inputs and costs)."""
    scenario = load_scenario("obstacle", {"duration_s": 0.2, "rollouts": 32})
    window, order = scenario["smoothing.window"], scenario["smoothing.order"]
    assert window > 1
    engine = HostAveragingRecorder(scenario.array_config())       # keeps every batch's inputs and costs
    flight = fly(scenario, engine, progress=False)
    c, half = savitzky_golay_coefficients(window, order), window // 2
    applied = [flight.initial_command] * half + list(flight.commands)
    for k, (u_seq, j) in enumerate(engine.batches):
        average = weighted_sequence(rollout_weights(j, scenario["weighting"], h=scenario["h"]), u_seq)
        expected = c @ np.vstack([applied[k:k + half], average[:half + 1]])
        assert np.allclose(flight.commands[k], expected, rtol=0, atol=1e-12)
        assert not np.allclose(flight.commands[k], average[0], rtol=0, atol=1e-6)
