"""Integral action on the host: a reference offset that integrates the position error.

MPPI plans with the controller's model, which knows neither a wrong mass nor a constant wind, so
against such a plant it holds a steady offset (about 7.5 cm for mass +10 %, inertia +20 %, 0.3 N
wind): the planned trajectories all end at the reference, the real vehicle sags short of it. The
classic remedy is integral action; here it changes nothing in the kernel or the RTL: the reference
position written into the cost parameters each control step is

    r_k = target + o_k,    o_{k+1} = clip(o_k + gain * T * (target - p_k), -limit, +limit)

with p_k the measured position and T the control period. The offset integrates only while the
vehicle is within ``radius_m`` of the target (conditional integration: a detour round an obstacle
would otherwise wind the offset up to its limit), and each axis is clipped to ``limit_m``. With
``gain = 0`` (the default) the reference is the target and the controller is unchanged.
"""

from dataclasses import dataclass, field

import numpy as np

__all__ = ["ReferenceIntegrator"]


@dataclass
class ReferenceIntegrator:
    """Integrates the position error into an offset of the reference position (see the module).

    Attributes
    ----------
    target : (3,) the position to hold (m).
    gain : integral gain (1/s), >= 0; 0 disables the integrator.
    period_s : control period T (s), > 0.
    radius_m : integrate only while |target - p| < radius_m (m), > 0.
    limit_m : largest offset per axis (m), >= 0.
    offset : (3,) the current offset o_k (m).
    """

    target: tuple
    gain: float = 0.0
    period_s: float = 0.02
    radius_m: float = 0.1
    limit_m: float = 0.2
    offset: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self):
        if not (np.isfinite(self.gain) and self.gain >= 0):
            raise ValueError(f"ReferenceIntegrator gain must be a finite number >= 0, not {self.gain!r}")
        for name in ("period_s", "radius_m"):
            if not (np.isfinite(getattr(self, name)) and getattr(self, name) > 0):
                raise ValueError(f"ReferenceIntegrator {name} must be a finite number > 0, not {getattr(self, name)!r}")
        if not (np.isfinite(self.limit_m) and self.limit_m >= 0):
            raise ValueError(f"ReferenceIntegrator limit_m must be a finite number >= 0, not {self.limit_m!r}")
        self.target = np.asarray(self.target, dtype=np.float64)
        self.offset = np.asarray(self.offset, dtype=np.float64).copy()

    @property
    def reference(self):
        """The reference position r_k = target + o_k (m), float64 (3,)."""
        return self.target + self.offset

    def update(self, position):
        """Fold the measured position p_k (3,) into the offset; returns the new reference (3,)."""
        error = self.target - np.asarray(position, dtype=np.float64)
        if self.gain > 0 and np.linalg.norm(error) < self.radius_m:
            self.offset = np.clip(self.offset + self.gain * self.period_s * error, -self.limit_m, self.limit_m)
        return self.reference
