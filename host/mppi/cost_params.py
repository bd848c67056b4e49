"""Runtime parameters the host writes into the accelerator: reference, weights, obstacle box, and the
disturbance estimate the rollouts predict with."""

from dataclasses import dataclass, replace

import numpy as np

from hw.kernel.quadrotor import PARAMS, QuadrotorParams

__all__ = ["CostParams", "NO_BOX"]

#: An empty box (lower corner above the upper one): no position is inside it.
NO_BOX = ((np.inf,) * 3, (-np.inf,) * 3)


def _hover_state(position):
    return tuple(position) + (0.0, 0.0, 0.0) + (1.0, 0.0, 0.0, 0.0) + (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class CostParams:
    """Everything the quadrotor cost reads at run time (see :mod:`hw.kernel.quadrotor`).

    Attributes are tuples of Python floats in the kernel's order; :meth:`to_vector` gives the float32
    parameter vector of :data:`hw.kernel.quadrotor.PARAMS`.
    """

    x_ref: tuple
    u_ref: tuple
    w_x: tuple
    w_u: tuple
    w_terminal: tuple
    box_lo: tuple = NO_BOX[0]
    box_hi: tuple = NO_BOX[1]
    obstacle_penalty: float = 0.0
    dv_ext: tuple = (0.0, 0.0, 0.0)

    @classmethod
    def default(cls, target=(0.0, 0.0, 0.0), vehicle=QuadrotorParams()):
        """Hover at ``target``: position-heavy state weights, light input weights, no obstacle."""
        w_x = (40.0, 40.0, 40.0) + (2.0, 2.0, 2.0) + (5.0, 5.0, 5.0, 5.0) + (0.5, 0.5, 0.5)
        return cls(x_ref=_hover_state(target), u_ref=(vehicle.hover_thrust_n, 0.0, 0.0, 0.0),
                   w_x=w_x, w_u=(0.01, 1.0, 1.0, 1.0), w_terminal=tuple(4.0 * w for w in w_x))

    def with_target(self, target):
        return replace(self, x_ref=_hover_state(target))

    def with_box(self, lo, hi, penalty):
        return replace(self, box_lo=tuple(lo), box_hi=tuple(hi), obstacle_penalty=float(penalty))

    def with_disturbance(self, dv_ext):
        """These parameters with the velocity increment per model step ``dv_ext`` (3, m/s, world frame:
        dt times the estimated external acceleration, :mod:`host.mppi.disturbance`).

        Raises ``ValueError`` naming the values when one is not finite."""
        dv = tuple(float(v) for v in dv_ext)
        if len(dv) != 3 or not all(np.isfinite(dv)):
            raise ValueError(f"dv_ext must be 3 finite numbers (m/s per step), not {tuple(dv_ext)!r}")
        return replace(self, dv_ext=dv)

    def to_vector(self):
        """float32 (PARAMS.size,) in the order of :data:`~hw.kernel.quadrotor.PARAMS`."""
        parts = []
        for name, n in PARAMS.fields:
            value = getattr(self, name)
            value = (value,) if np.isscalar(value) else tuple(value)
            if len(value) != n:
                raise ValueError(f"CostParams.{name} must have {n} values, not {len(value)}: {value!r}")
            parts.extend(value)
        return np.array(parts, dtype=np.float32)
