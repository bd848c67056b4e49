"""The simulated quadrotor ("the real world"): float64 rigid body, RK4, zero-order-hold inputs.

An implementation independent of the float32 DSL kernel (:mod:`hw.kernel.quadrotor`): same state and
input layout and the same equations of motion,

    p' = v
    v' = (T / m) R(q) e3 - g e3 + f_dist / m
    q' = 1/2 q (x) (0, omega)
    omega' = J^-1 (tau - omega x J omega)

but integrated in float64 with classical Runge-Kutta 4 on a fine sub-step (default 1 ms, i.e. 20
sub-steps per 0.02 s control period), the quaternion renormalised after every RK4 step, and the
command clipped to the actuator limits. The controller's model is explicit Euler at 0.02 s in
float32; the gap between the two is the modelling error any real controller faces.

Optional model mismatch (:class:`PlantConfig` ``mass_scale``, ``inertia_scale``, ``thrust_scale``),
disturbances (a constant world-frame force and a random world-frame force, drawn once per control
period by :meth:`Plant.draw_force` from its own seeded generator) and state-measurement noise
(:meth:`Plant.measure`, another seeded generator) are off by default. They change the simulated
vehicle only; the controller's model stays :class:`QuadrotorParams`.
"""

import math
from dataclasses import dataclass

import numpy as np

from hw.kernel.quadrotor import QuadrotorParams

__all__ = ["PlantConfig", "Plant", "hover_state", "rigid_body_derivative"]


def hover_state(position=(0.0, 0.0, 0.0)):
    """State (13,) float64 at rest at ``position``, level attitude."""
    x = np.zeros(13)
    x[0:3] = position
    x[6] = 1.0
    return x


@dataclass(frozen=True)
class PlantConfig:
    """How the simulated vehicle differs from the controller's model, and how it is integrated.

    Attributes
    ----------
    substep_s : RK4 step (s); must divide every duration passed to :meth:`Plant.hold`.
    mass_scale, inertia_scale : true mass / inertia relative to :class:`QuadrotorParams` (1 = none).
    force_n : constant world-frame disturbance force (N).
    random_force_std_n : standard deviation (N, per axis) of a random world-frame force, drawn by
        :meth:`Plant.draw_force` (once per control period) and held constant in between.
    disturbance_seed : seed of the random force's and the measurement noise's generators (two
        independent streams, both independent of the MPPI sampler).
    thrust_scale : true rotor thrust constant / model one (1 = none): the collective thrust and the
        roll and pitch torques (rotor thrust differences times the arm) act ``thrust_scale`` times
        the clipped command; the yaw torque (rotor drag) is unchanged.
    measurement_noise : standard deviations of the Gaussian noise :meth:`Plant.measure` adds to the
        state the controller sees, per group: (position m, velocity m/s, quaternion component,
        body rate rad/s); the noisy quaternion is renormalised.
    """

    substep_s: float = 0.001
    mass_scale: float = 1.0
    inertia_scale: float = 1.0
    force_n: tuple = (0.0, 0.0, 0.0)
    random_force_std_n: float = 0.0
    disturbance_seed: int = 0
    thrust_scale: float = 1.0
    measurement_noise: tuple = (0.0, 0.0, 0.0, 0.0)


#: State indices of the groups of :attr:`PlantConfig.measurement_noise`.
_NOISE_GROUPS = (slice(0, 3), slice(3, 6), slice(6, 10), slice(10, 13))


def rigid_body_derivative(x, u, mass_kg, inertia_kg_m2, gravity_m_s2, force_n):
    """dx/dt (13 floats) of the rigid-body quadrotor; ``u`` = (thrust N, tau_x, tau_y, tau_z N m).

    Plain Python floats (IEEE double): for 13 numbers that is several times faster than numpy.
    """
    _, _, _, vx, vy, vz, qw, qx, qy, qz, wx, wy, wz = x
    thrust, tx, ty, tz = u
    jx, jy, jz = inertia_kg_m2
    fx, fy, fz = force_n
    a = thrust / mass_kg
    return [vx, vy, vz,
            a * 2.0 * (qx * qz + qw * qy) + fx / mass_kg,
            a * 2.0 * (qy * qz - qw * qx) + fy / mass_kg,
            a * (1.0 - 2.0 * (qx * qx + qy * qy)) + fz / mass_kg - gravity_m_s2,
            0.5 * (-qx * wx - qy * wy - qz * wz),
            0.5 * (qw * wx + qy * wz - qz * wy),
            0.5 * (qw * wy - qx * wz + qz * wx),
            0.5 * (qw * wz + qx * wy - qy * wx),
            (tx - (wy * jz * wz - wz * jy * wy)) / jx,
            (ty - (wz * jx * wx - wx * jz * wz)) / jy,
            (tz - (wx * jy * wy - wy * jx * wx)) / jz]


class Plant:
    """The float64 quadrotor; ``hold(x, u, duration_s)`` applies ``u`` (zero-order hold) for a while.

    Parameters
    ----------
    vehicle : :class:`QuadrotorParams` (mass, inertia, gravity, actuator limits).
    config : :class:`PlantConfig`.
    """

    def __init__(self, vehicle=QuadrotorParams(), config=PlantConfig()):
        if not config.substep_s > 0:
            raise ValueError(f"plant substep_s must be > 0, not {config.substep_s!r}")
        self.vehicle = vehicle
        self.config = config
        self.mass_kg = vehicle.mass_kg * config.mass_scale
        self.inertia_kg_m2 = np.asarray(vehicle.inertia_kg_m2, dtype=float) * config.inertia_scale
        self._inertia = tuple(self.inertia_kg_m2.tolist())
        self.u_min = np.asarray(vehicle.u_min, dtype=float)
        self.u_max = np.asarray(vehicle.u_max, dtype=float)
        if len(config.measurement_noise) != 4 or not all(s >= 0 for s in config.measurement_noise):
            raise ValueError(f"plant measurement_noise must be 4 values >= 0, not {config.measurement_noise!r}")
        if not config.thrust_scale > 0:
            raise ValueError(f"plant thrust_scale must be > 0, not {config.thrust_scale!r}")
        self._actuation = np.array([config.thrust_scale, config.thrust_scale, config.thrust_scale, 1.0])
        self._rng = np.random.default_rng(config.disturbance_seed)
        self._noise_rng = np.random.default_rng([config.disturbance_seed, 1])

    def substeps(self, duration_s):
        """Number of sub-steps in ``duration_s``; ``ValueError`` if it is not a whole number of them."""
        n = round(duration_s / self.config.substep_s)
        if n < 1 or abs(n * self.config.substep_s - duration_s) > 1e-9:
            raise ValueError(f"duration {duration_s!r} s is not a positive multiple of the plant sub-step "
                             f"{self.config.substep_s} s")
        return n

    def draw_force(self):
        """The disturbance force (3,) N for the next control period: constant part plus a random draw."""
        force = np.asarray(self.config.force_n, dtype=float)
        if self.config.random_force_std_n > 0:
            force = force + self._rng.normal(0.0, self.config.random_force_std_n, 3)
        return force

    def missing_acceleration(self, x, u_cmd, force_n):
        """The acceleration (3,) m/s^2 a model of the nominal vehicle without forces misses at state
        ``x`` under ``u_cmd``: ``force_n`` over the true mass, plus the thrust's share the true mass
        and thrust constant change, (thrust_scale T / m_true - T / m_model) R(q) e3."""
        thrust = float(np.clip(u_cmd[0], self.u_min[0], self.u_max[0]))
        w, qx, qy, qz = (float(v) for v in x[6:10])
        r_e3 = np.array([2 * (qx * qz + w * qy), 2 * (qy * qz - w * qx), 1 - 2 * (qx * qx + qy * qy)])
        scale = self.config.thrust_scale / self.mass_kg - 1.0 / self.vehicle.mass_kg
        return scale * thrust * r_e3 + np.asarray(force_n, dtype=float) / self.mass_kg

    def measure(self, x):
        """The state the controller sees: ``x`` (13,) plus the configured measurement noise, float64.

        Without noise, ``x`` itself (no draw, so the noise generator never shifts a noiseless flight).
        """
        x = np.asarray(x, dtype=float)
        if not any(self.config.measurement_noise):
            return x
        noise = np.concatenate([self._noise_rng.normal(0.0, std, sl.stop - sl.start)
                                for std, sl in zip(self.config.measurement_noise, _NOISE_GROUPS)])
        y = x + noise
        y[6:10] /= np.linalg.norm(y[6:10])
        return y

    def rk4_step(self, x, u, dt_s, force_n=(0.0, 0.0, 0.0)):
        """One RK4 step of ``dt_s`` (x and u: sequences of floats, u already clipped); returns a list.

        The quaternion is renormalised afterwards (RK4 does not preserve its norm).
        """
        args = (u, self.mass_kg, self._inertia, self.vehicle.gravity_m_s2, tuple(force_n))
        k1 = rigid_body_derivative(x, *args)
        k2 = rigid_body_derivative([a + 0.5 * dt_s * b for a, b in zip(x, k1)], *args)
        k3 = rigid_body_derivative([a + 0.5 * dt_s * b for a, b in zip(x, k2)], *args)
        k4 = rigid_body_derivative([a + dt_s * b for a, b in zip(x, k3)], *args)
        x = [a + dt_s / 6.0 * (b1 + 2.0 * b2 + 2.0 * b3 + b4) for a, b1, b2, b3, b4 in zip(x, k1, k2, k3, k4)]
        norm = math.sqrt(x[6] * x[6] + x[7] * x[7] + x[8] * x[8] + x[9] * x[9])
        x[6:10] = [q / norm for q in x[6:10]]
        return x

    def hold(self, x, u_cmd, duration_s, force_n=None, positions=None):
        """Apply ``u_cmd`` (clipped to the actuator limits, then scaled by ``thrust_scale``) for
        ``duration_s``; returns the new state (13,).

        ``force_n``: the disturbance force (3,) N over this interval (default: the constant
        ``config.force_n``; use :meth:`draw_force` once per control period for the random part).
        ``positions``, if a list, receives the position (3 floats) after every sub-step (for collision
        checks between control instants).
        """
        u = (np.clip(np.asarray(u_cmd, dtype=float), self.u_min, self.u_max) * self._actuation).tolist()
        x = np.asarray(x, dtype=float).tolist()
        force = list(self.config.force_n if force_n is None else np.asarray(force_n, dtype=float).tolist())
        dt_s = self.config.substep_s
        for _ in range(self.substeps(duration_s)):
            x = self.rk4_step(x, u, dt_s, force)
            if positions is not None:
                positions.append(x[0:3])
        return np.array(x)
