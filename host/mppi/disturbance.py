"""Disturbance observer on the host: the external acceleration the controller's model misses.

MPPI plans with the controller's model, which knows neither a wrong mass nor a constant wind, so the
rollouts predict a vehicle that is not the one flying. The observer compares each measured velocity
with the model's prediction of it (the model integrated over the control period from the previous
measured state under the command that was applied, with the current estimate included) and moves the
estimate a fraction ``gain`` of the way towards what explains the difference:

    a_{k+1} = clip(a_k + gain * (v_meas(t_{k+1}) - v_pred(t_{k+1})) / T, -limit, +limit)

a first-order filter of the residual acceleration with time constant T / gain (T the control period),
which converges to the missing acceleration a_miss when it is constant: the wind over the true mass
plus (1 / m_true - 1 / m_model) T R(q) e3 for a wrong mass, nearly constant near hover. The estimate
reaches the chip as the kernel's ``dv_ext`` = dt a (:mod:`hw.kernel.quadrotor`), so the rollouts
include it; nothing else of the kernel changes. ``gain = 0`` switches it off (a stays 0).

Any compute latency is handled: the closed loop reports the commands that acted over the period,
each for its share of it (:meth:`DisturbanceObserver.acted`). The force only: the torque term (an inertia mismatch) would cost the folded arrays an II step
(see :mod:`hw.kernel.quadrotor`), and an inertia error is not a steady torque near hover.
"""

from dataclasses import dataclass, field

import numpy as np

from hw.kernel.quadrotor import QuadrotorParams

__all__ = ["DisturbanceObserver"]


@dataclass
class DisturbanceObserver:
    """The estimate of the missing external acceleration (m/s^2, world frame); see the module.

    Attributes
    ----------
    vehicle : the controller's model of the vehicle (:class:`QuadrotorParams`).
    period_s : the control period T (s), > 0.
    gain : fraction of the residual taken per control period, in [0, 1] (0: off).
    limit_m_s2 : largest estimate per axis (m/s^2), >= 0.
    estimate : (3,) the current estimate a_k.
    """

    vehicle: QuadrotorParams = field(default_factory=QuadrotorParams)
    period_s: float = 0.02
    gain: float = 0.0
    limit_m_s2: float = 3.0
    estimate: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self):
        for name, value, ok, what in (("period_s", self.period_s, lambda v: v > 0, "> 0"),
                                      ("gain", self.gain, lambda v: 0 <= v <= 1, "in [0, 1]"),
                                      ("limit_m_s2", self.limit_m_s2, lambda v: v >= 0, ">= 0")):
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value) or not ok(value):
                raise ValueError(f"disturbance observer {name} must be a finite number {what}, not {value!r}")
        from host.plant import Plant, PlantConfig          # the model: the plant's integrator, nominal vehicle
        self._model = Plant(self.vehicle, PlantConfig())
        self._state = None                   # the last measured state
        self._segments = None                # [(duration_s, command), ...] that acted since then
        self.estimate = np.zeros(3)

    def dv_ext(self, dt_s):
        """The kernel parameter: the estimate times the model step ``dt_s``, float32 (3,)."""
        return (self.estimate * dt_s).astype(np.float32)

    def update(self, measured):
        """Take the state measured now (13,); returns the estimate for this control step, with the
        residual of the period since the last measurement taken in (a non-finite residual, a
        diverged state, changes nothing)."""
        measured = np.asarray(measured, dtype=float)
        if self.gain > 0 and self._state is not None and self._segments:
            x, force = self._state, self._model.mass_kg * self.estimate
            for duration_s, command in self._segments:
                x = self._model.hold(x, command, duration_s, force_n=force)
            residual = (measured[3:6] - x[3:6]) / sum(d for d, _ in self._segments)
            if np.all(np.isfinite(residual)):
                self.estimate = np.clip(self.estimate + self.gain * residual, -self.limit_m_s2, self.limit_m_s2)
        self._state, self._segments = measured, None
        return self.estimate.copy()

    def acted(self, segments):
        """Record what acted since the last measurement: ``[(duration_s, command (4,)), ...]`` in order
        (with a compute latency, the previous command first, then the new one)."""
        self._segments = [(float(d), np.asarray(u, dtype=float)) for d, u in segments if d > 0]
