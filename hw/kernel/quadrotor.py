"""The quadrotor of the paper: rigid-body dynamics (explicit Euler) and MPPI costs, in the dataflow DSL.

State x (13): position p (m, world frame), velocity v (m/s), attitude quaternion q = (w, x, y, z)
(body to world), body angular velocity omega (rad/s). Input u (4): collective thrust T (N) and body
torques tau (N m), as in the paper.

    p' = v
    v' = (T / m) R(q) e3 - g e3 + a_ext
    q' = 1/2 q (x) (0, omega)
    omega' = J^-1 (tau - omega x J omega),   J = diag(Jx, Jy, Jz)

Explicit Euler with dt = 0.02 s (the paper: 25 intervals of 0.02 s). No division, square root or
trigonometry: 2 dt / m, dt / J and the like are folded into float32 constants in
:meth:`Quadrotor.__init__`. The quaternion is not renormalised inside the horizon (25 steps).

a_ext is what the model misses (a wrong mass, wind), as the host's disturbance observer
(:mod:`host.mppi.disturbance`) estimates it; it enters as the runtime parameter ``dv_ext`` = dt a_ext
(float32, m/s per step, world frame), added to the velocity, so the rollouts on the chip predict
with it. A torque term (omega' += alpha_ext) would take three more adds: at fold (4, 4, 1) the
rollout step's 81 add/sub would become 84 (II 21 either way) with the force, 87 (II 22) with both.

Costs (runtime parameters, see :data:`PARAMS`): the running cost L is the weighted squared error of
every state component against the reference state plus the weighted squared deviation of u from the
reference input, plus ``obstacle_penalty`` when the position lies in the closed box
[box_lo, box_hi] (already inflated by the vehicle radius; faces count as inside). The terminal cost
phi(x_H) is the same state error with its own weights plus the same obstacle term. The paper's
Algorithm 1 applies phi to x_{H-1}; that is an off-by-one, and we apply it to x_H, the state after the
last input.
"""

import math
from dataclasses import dataclass

import numpy as np

from hw.dataflow import where

from .model import Model, ParamLayout, tree_sum

__all__ = ["QuadrotorParams", "Quadrotor", "PARAMS", "STATE_NAMES", "INPUT_NAMES"]

STATE_NAMES = ("px", "py", "pz", "vx", "vy", "vz", "qw", "qx", "qy", "qz", "wx", "wy", "wz")
INPUT_NAMES = ("thrust", "tau_x", "tau_y", "tau_z")

#: Runtime parameter vector of the quadrotor kernel (57 float32).
PARAMS = ParamLayout((
    ("x_ref", 13),            # reference state
    ("u_ref", 4),             # reference input (hover thrust, zero torques)
    ("w_x", 13),              # running-cost weights on (x - x_ref)^2
    ("w_u", 4),               # running-cost weights on (u - u_ref)^2
    ("w_terminal", 13),       # terminal-cost weights on (x_H - x_ref)^2
    ("box_lo", 3),            # obstacle box, lower corner (m), inflated by the vehicle radius
    ("box_hi", 3),            # obstacle box, upper corner (m)
    ("obstacle_penalty", 1),  # cost added per step inside the box
    ("dv_ext", 3),            # velocity increment per step from the estimated disturbance (m/s, world)
))


@dataclass(frozen=True)
class QuadrotorParams:
    """Physical parameters; defaults are the AscTec Hummingbird as modelled in ETH's RotorS simulator.

    Source: ethz-asl/rotors_simulator, ``rotors_description/urdf/hummingbird.xacro``: mass 0.68 kg,
    inertia diag(0.007, 0.007, 0.012) kg m^2, arm 0.17 m, rotor thrust constant 8.54858e-6 N s^2,
    moment constant 0.016 m, 838 rad/s maximum rotor speed, so at most 6.0 N per rotor. A ~0.7 kg
    vehicle is gentle enough for MPPI at 50 Hz with thrust-and-torque inputs (a 30 g Crazyflie, with
    Ixx ~1.4e-5 kg m^2, turns too fast for a 0.02 s control period).

    Actuator limits: thrust 0..24 N (4 x 6.0 N), roll/pitch torque +-1.0 N m (0.17 m x 6.0 N),
    yaw torque +-0.19 N m (0.016 m x 2 x 6.0 N).
    """

    mass_kg: float = 0.68
    inertia_kg_m2: tuple = (0.007, 0.007, 0.012)
    gravity_m_s2: float = 9.81
    dt_s: float = 0.02
    u_min: tuple = (0.0, -1.0, -1.0, -0.19)
    u_max: tuple = (24.0, 1.0, 1.0, 0.19)
    radius_m: float = 0.17 + 0.05     # arm plus propeller margin, used to inflate obstacles

    def __post_init__(self):
        """Check every field and store numbers as Python floats and tuples of them, so that equal
        vehicles compare, hash and print equal (``mass_kg=1`` and ``1.0`` are one vehicle)."""
        def number(name, value, check, what):
            if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)) \
                    or not math.isfinite(value) or not check(value):
                raise ValueError(f"QuadrotorParams {name} must be {what}, not {value!r}")
            return float(value)

        def numbers(name, value, n, check, what):
            if isinstance(value, (str, bytes)) or not hasattr(value, "__len__") or len(value) != n:
                raise ValueError(f"QuadrotorParams {name} must be {n} numbers, not {value!r}")
            return tuple(number(name, v, check, what) for v in value)

        positive, finite = (lambda v: v > 0), (lambda v: True)
        fields = {"mass_kg": number("mass_kg", self.mass_kg, positive, "a finite number > 0"),
                  "inertia_kg_m2": numbers("inertia_kg_m2", self.inertia_kg_m2, 3, positive, "finite numbers > 0"),
                  "gravity_m_s2": number("gravity_m_s2", self.gravity_m_s2, finite, "a finite number"),
                  "dt_s": number("dt_s", self.dt_s, positive, "a finite number > 0"),
                  "u_min": numbers("u_min", self.u_min, len(INPUT_NAMES), finite, "finite numbers"),
                  "u_max": numbers("u_max", self.u_max, len(INPUT_NAMES), finite, "finite numbers"),
                  "radius_m": number("radius_m", self.radius_m, lambda v: v >= 0, "a finite number >= 0")}
        for name, value in fields.items():
            object.__setattr__(self, name, value)
        if not all(lo <= hi for lo, hi in zip(self.u_min, self.u_max)):
            raise ValueError(f"QuadrotorParams u_min {self.u_min} must not exceed u_max {self.u_max}")

    @property
    def hover_thrust_n(self):
        return self.mass_kg * self.gravity_m_s2


class Quadrotor(Model):
    """The quadrotor kernel; the vehicle's physical constants folded into float32 at construction.

    Build it from an array configuration with :meth:`hw.config.ArrayConfig.build_model`, so the
    kernel, the generated RTL and the host's plant all use the configuration's one vehicle.
    """

    name = "quadrotor"
    vehicle_type = QuadrotorParams
    state_names = STATE_NAMES
    input_names = INPUT_NAMES
    params = PARAMS

    def __init__(self, vehicle=QuadrotorParams()):
        self.vehicle = vehicle
        f32 = np.float32
        m, dt, g = vehicle.mass_kg, vehicle.dt_s, vehicle.gravity_m_s2
        jx, jy, jz = vehicle.inertia_kg_m2
        self.dt = f32(dt)
        self.half_dt = f32(dt / 2)
        self.two_dt_over_m = f32(2 * dt / m)
        self.dt_over_m = f32(dt / m)
        self.dt_g = f32(dt * g)
        self.dt_over_j = (f32(dt / jx), f32(dt / jy), f32(dt / jz))
        self.gyro = (f32(dt * (jy - jz) / jx), f32(dt * (jz - jx) / jy), f32(dt * (jx - jy) / jz))

    def step(self, x, u, p):
        px, py, pz, vx, vy, vz, qw, qx, qy, qz, wx, wy, wz = x
        thrust, tau_x, tau_y, tau_z = u
        dt, hdt = self.dt, self.half_dt
        q = self.params.split(p)
        dvx, dvy, dvz = q["dv_ext"]
        # v' = (T/m) R(q) e3 - g e3 + a_ext, with R(q) e3 = (2(xz + wy), 2(yz - wx), 1 - 2(x^2 + y^2))
        a = thrust * self.two_dt_over_m
        vx_n = (vx + dvx) + a * (qx * qz + qw * qy)
        vy_n = (vy + dvy) + a * (qy * qz - qw * qx)
        vz_n = (vz + dvz) + (thrust * self.dt_over_m - a * (qx * qx + qy * qy)) - self.dt_g
        # q' = 1/2 q (x) (0, omega)
        qw_n = qw - hdt * ((qx * wx + qy * wy) + qz * wz)
        qx_n = qx + hdt * ((qw * wx + qy * wz) - qz * wy)
        qy_n = qy + hdt * ((qw * wy - qx * wz) + qz * wx)
        qz_n = qz + hdt * ((qw * wz + qx * wy) - qy * wx)
        # omega' = J^-1 (tau - omega x J omega), J diagonal
        (kx, ky, kz), (gx, gy, gz) = self.dt_over_j, self.gyro
        wx_n = wx + (kx * tau_x + gx * (wy * wz))
        wy_n = wy + (ky * tau_y + gy * (wz * wx))
        wz_n = wz + (kz * tau_z + gz * (wx * wy))
        x_next = [px + dt * vx, py + dt * vy, pz + dt * vz, vx_n, vy_n, vz_n,
                  qw_n, qx_n, qy_n, qz_n, wx_n, wy_n, wz_n]
        cost = tree_sum([self._state_error(x, q["x_ref"], q["w_x"]),
                         tree_sum([w * ((uj - r) * (uj - r)) for uj, r, w in zip(u, q["u_ref"], q["w_u"])]),
                         self._obstacle(x, q)])
        return x_next, cost

    def terminal(self, x, p):
        q = self.params.split(p)
        return self._state_error(x, q["x_ref"], q["w_terminal"]) + self._obstacle(x, q)

    @staticmethod
    def _state_error(x, ref, weights):
        return tree_sum([w * ((xk - r) * (xk - r)) for xk, r, w in zip(x, ref, weights)])

    @staticmethod
    def _obstacle(x, q):
        lo, hi = q["box_lo"], q["box_hi"]
        inside = ((lo[0] <= x[0]) & (x[0] <= hi[0])) & ((lo[1] <= x[1]) & (x[1] <= hi[1])) \
            & ((lo[2] <= x[2]) & (x[2] <= hi[2]))
        return where(inside, q["obstacle_penalty"][0], 0.0)
