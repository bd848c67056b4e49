"""Flight scenarios as TOML files: load, override (``--set KEY=VALUE``), validate, build the parts.

A scenario is a flat set of dotted fields (TOML tables give the dots: ``[obstacle] lo = [...]`` is
``obstacle.lo``); :data:`FIELDS` lists every field with its type, default and meaning. Everything is
checked when the scenario is loaded, before any simulation starts, and each error names the field.

The obstacle is an axis-aligned box [lo, hi] (m). The cost sees it inflated by the vehicle radius
(:attr:`QuadrotorParams.radius_m`) plus ``obstacle.margin_m`` on every side; the collision check uses
the raw box: clearance =
(signed) distance from the vehicle centre to the raw box minus the radius, collided if clearance < 0.
The cube-inflated cost box contains the sphere-inflated collision region, so a rollout the cost
finds clear of the box never collides.
"""

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

from hw.config import SAMPLING_SOURCES, ArrayConfig
from hw.kernel.quadrotor import QuadrotorParams
from hw.mppi.weights import WEIGHTINGS as CHIP_WEIGHTINGS, check_weighting

from .mppi import (AVERAGING_MODES, CostParams, DisturbanceObserver, MPPIConfig, ReferenceIntegrator, SAMPLING_MODES,
                   WEIGHTINGS, savitzky_golay_coefficients)
from .plant import PlantConfig

__all__ = ["FIELDS", "field_default", "Scenario", "load_scenario", "parse_overrides", "scenario_path", "SCENARIO_DIR"]

#: Where scenario names (``reach``, ``obstacle``) are looked up.
SCENARIO_DIR = Path(__file__).resolve().parents[1] / "scenarios"
_REQUIRED = object()

#: key -> (kind, default, check, meaning). kind: "float", "int", "str", "floatsN" (a list of N numbers)
#: or "eachN" (N numbers, or one number for all N); check: "pos" (> 0), "nonneg" (>= 0), a tuple of
#: allowed strings, or None.
FIELDS = {
    "name": ("str", "", None, "scenario name (default: the file's stem)"),
    "description": ("str", "", None, "free text"),
    "duration_s": ("float", 10.0, "pos", "flight time (s)"),
    "initial_position": ("floats3", (0.0, 0.0, 0.0), None, "start, hovering (m)"),
    "target": ("floats3", _REQUIRED, None, "position to reach and hold (m)"),
    "rollouts": ("int", 200, "pos", "N, sampled sequences per control step"),
    "horizon": ("int", 25, "pos", "H, steps per sequence (model step 0.02 s)"),
    "seed": ("int", 0, "nonneg", "seed of the MPPI sampler"),
    "sigma": ("floats4", (1.0, 0.02, 0.02, 0.005), "pos", "sampling std (thrust N, torques N m)"),
    "sampling": ("str", "standard", SAMPLING_MODES, "nominal of the samples (see host.mppi.sampling)"),
    "sampling_source": ("str", "host", SAMPLING_SOURCES, "who draws the inputs: host (numpy) or onchip "
                        "(the stages; the host sends the nominal, see host.mppi.onchip)"),
    "averaging": ("str", "host", AVERAGING_MODES, "who weights the costs and averages u*: host (float64) or "
                  "onchip (the chip's mppi_step, float32; needs sampling_source = onchip and weighting "
                  "normalized or lambda)"),
    "sampling_correlation": ("float", 0.0, "nonneg", "AR(1) correlation of the sampling noise along the horizon, < 1 (0: white)"),
    "weighting": ("str", "normalized", WEIGHTINGS, "rollout weights (see host.mppi.weights)"),
    "h": ("float", 20.0, "pos", "sharpness of the normalized weights"),
    "lambda": ("float", 1.0, "pos", "temperature of the lambda weights (cost units)"),
    "cost.position": ("each3", 40.0, "nonneg", "running weights on position error^2 (x, y, z)"),
    "cost.velocity": ("each3", 2.0, "nonneg", "running weights on velocity error^2"),
    "cost.attitude": ("each4", (5.0, 5.0, 5.0, 50.0), "nonneg", "running weights on quaternion error^2 (w, x, y, z)"),
    "cost.rates": ("each3", (0.5, 0.5, 5.0), "nonneg", "running weights on body-rate^2 (x, y, z)"),
    "cost.input": ("floats4", (0.01, 1.0, 1.0, 1.0), "nonneg", "weights on (u - u_hover)^2"),
    "cost.terminal": ("float", 4.0, "nonneg", "terminal state weights = this x the running ones"),
    "obstacle.lo": ("floats3", None, None, "obstacle box lower corner (m), raw (not inflated)"),
    "obstacle.hi": ("floats3", None, None, "obstacle box upper corner (m)"),
    "obstacle.penalty": ("float", 30.0, "nonneg", "cost per rollout step inside the inflated box"),
    "obstacle.margin_m": ("float", 0.0, "nonneg", "extra inflation of the cost box beyond the radius (m)"),
    "integral.gain": ("float", 0.0, "nonneg", "integral action: gain (1/s) of the reference offset (0: off; host.mppi.integral)"),
    "integral.radius_m": ("float", 0.1, "pos", "integral action only within this distance of the target (m)"),
    "integral.limit_m": ("float", 0.2, "nonneg", "largest reference offset per axis (m)"),
    "observer.gain": ("float", 0.0, "nonneg", "disturbance observer: share of the velocity residual taken per "
                      "control period, <= 1 (0: off; host.mppi.disturbance)"),
    "observer.limit_m_s2": ("float", 3.0, "nonneg", "largest disturbance estimate per axis (m/s^2)"),
    "smoothing.window": ("int", 1, "pos", "Savitzky-Golay window over the averaged sequence, odd (1: off; "
                         "host.mppi.smoothing)"),
    "smoothing.order": ("int", 0, "nonneg", "degree of the Savitzky-Golay fit, below smoothing.window (unless that is 1)"),
    "guide.clearance_m": ("float", 0.0, "nonneg", "detour waypoints this far outside the obstacle's cost box (m; 0: off; host.mppi.guide)"),
    "array.pipelines": ("int", 2, "pos", "P of the RTL array (RTL engines)"),
    "array.stage_size": ("int", 5, "pos", "S of the RTL array; must divide horizon"),
    "timing.control_period_s": ("float", 0.02, "pos", "time between MPPI updates (s)"),
    "timing.compute_latency_s": ("float", 0.0, "nonneg", "measurement-to-actuation delay (s)"),
    "plant.substep_s": ("float", 0.001, "pos", "RK4 step of the simulated vehicle (s)"),
    "plant.mass_scale": ("float", 1.0, "pos", "true mass / model mass"),
    "plant.inertia_scale": ("float", 1.0, "pos", "true inertia / model inertia"),
    "plant.force_n": ("floats3", (0.0, 0.0, 0.0), None, "constant world-frame disturbance (N)"),
    "plant.random_force_std_n": ("float", 0.0, "nonneg", "random force std per axis, per control period (N)"),
    "plant.disturbance_seed": ("int", 0, "nonneg", "seed of the random force and the measurement noise"),
    "plant.thrust_scale": ("float", 1.0, "pos", "true rotor thrust constant / model one (thrust, roll/pitch torque)"),
    "plant.measurement_noise": ("each4", (0.0, 0.0, 0.0, 0.0), "nonneg",
                                "state-measurement noise std (position m, velocity m/s, quaternion, rates rad/s)"),
}


def _flatten(table, prefix=""):
    out = {}
    for key, value in table.items():
        if isinstance(value, dict):
            out.update(_flatten(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


def _convert(key, value):
    """Type-check one field; returns the value as int, float, str or a tuple of floats."""
    kind, _, check, _ = FIELDS[key]
    if kind.startswith("each") and not isinstance(value, (list, tuple)):
        value = [value] * int(kind[len("each"):])
        kind = "floats" + kind[len("each"):]
    if kind.startswith(("floats", "each")):
        n = int(kind[-1])
        if not isinstance(value, (list, tuple)) or len(value) != n:
            what = f"a list of {n} numbers" + (" or one number" if kind.startswith("each") else "")
            raise ValueError(f"scenario field {key!r} must be {what}, not {value!r}")
        items = [_number(key, v) for v in value]
    elif kind == "float":
        items = [_number(key, value)]
    elif kind == "int":
        if isinstance(value, bool) or not isinstance(value, int):
            raise ValueError(f"scenario field {key!r} must be an integer, not {value!r}")
        items = [value]
    else:
        if not isinstance(value, str):
            raise ValueError(f"scenario field {key!r} must be a string, not {value!r}")
        if isinstance(check, tuple) and value not in check:
            raise ValueError(f"scenario field {key!r} must be one of {', '.join(check)}, not {value!r}")
        return value
    for v in items:
        if check == "pos" and not v > 0:
            raise ValueError(f"scenario field {key!r} must be > 0, not {value!r}")
        if check == "nonneg" and not v >= 0:
            raise ValueError(f"scenario field {key!r} must be >= 0, not {value!r}")
    return tuple(items) if kind.startswith(("floats", "each")) else items[0]


def field_default(key):
    """The value a scenario gets for ``key`` when nothing sets it, as loaded (tuples of floats for
    lists); ``None`` for a field without a default (required, or off like the obstacle)."""
    default = FIELDS[key][1]
    return None if default is None or default is _REQUIRED else _convert(key, default)


def _number(key, value):
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"scenario field {key!r} must be numeric, not {value!r}")
    if not math.isfinite(value):
        raise ValueError(f"scenario field {key!r} must be finite, not {value!r}")
    return float(value)


def _multiple(key, value, step, step_key):
    n = round(value / step)
    if abs(n * step - value) > 1e-9 * max(1.0, value):
        raise ValueError(f"scenario field {key!r} = {value} s must be a whole multiple of {step_key} = {step} s")
    return n


def parse_overrides(items):
    """``["KEY=VALUE", ...]`` -> dict; VALUE is a TOML value (``[0.2,-0.3,0.4]``, ``1e4``, ``"paper"``).

    A bare word that is not TOML (``sampling=paper``) is taken as a string, to spare shell quoting.
    Unknown keys are rejected when the overrides are applied (:func:`load_scenario`).
    """
    out = {}
    for item in items:
        key, sep, text = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ValueError(f"--set {item!r}: expected KEY=VALUE")
        try:
            value = tomllib.loads(f"v = {text}")["v"]
        except tomllib.TOMLDecodeError:
            if not text.strip().replace("_", "").replace("-", "").isalnum():
                raise ValueError(f"--set {key}: {text!r} is not a TOML value") from None
            value = text.strip()
        out[key] = value
    return out


@dataclass(frozen=True)
class Scenario:
    """A validated scenario: ``values`` maps every key of :data:`FIELDS` to its value."""

    values: dict

    def __getitem__(self, key):
        return self.values[key]

    @property
    def name(self):
        return self.values["name"]

    @property
    def control_steps(self):
        """Number of control periods in the flight."""
        return round(self["duration_s"] / self["timing.control_period_s"])

    @property
    def obstacle(self):
        """The raw box ``(lo, hi)`` (m) or ``None``."""
        lo = self.values["obstacle.lo"]
        return None if lo is None else (lo, self.values["obstacle.hi"])

    def cost_params(self, vehicle=QuadrotorParams()):
        """:class:`CostParams`: hover at the target, the scenario's weights, the box inflated by the radius."""
        w_x = self["cost.position"] + self["cost.velocity"] + self["cost.attitude"] + self["cost.rates"]
        params = CostParams.default(self["target"], vehicle)
        params = CostParams(x_ref=params.x_ref, u_ref=params.u_ref, w_x=w_x, w_u=self["cost.input"],
                            w_terminal=tuple(self["cost.terminal"] * w for w in w_x))
        if self.obstacle is not None:
            r = vehicle.radius_m + self["obstacle.margin_m"]
            lo, hi = self.obstacle
            params = params.with_box([v - r for v in lo], [v + r for v in hi], self["obstacle.penalty"])
        return params

    def mppi_config(self):
        return MPPIConfig(rollouts=self["rollouts"], horizon=self["horizon"], sigma=self["sigma"],
                          sampling=self["sampling"], weighting=self["weighting"], h=self["h"],
                          lam=self["lambda"], seed=self["seed"], sampling_source=self["sampling_source"],
                          correlation=self["sampling_correlation"], averaging=self["averaging"],
                          smoothing_window=self["smoothing.window"], smoothing_order=self["smoothing.order"])

    def reference_integrator(self):
        """:class:`ReferenceIntegrator` of the ``integral.*`` fields (gain 0: the reference stays the target)."""
        return ReferenceIntegrator(self["target"], gain=self["integral.gain"],
                                   period_s=self["timing.control_period_s"], radius_m=self["integral.radius_m"],
                                   limit_m=self["integral.limit_m"])

    def disturbance_observer(self, vehicle=QuadrotorParams()):
        """:class:`DisturbanceObserver` of the ``observer.*`` fields for the controller's ``vehicle``
        (gain 0: off, the estimate stays 0)."""
        return DisturbanceObserver(vehicle, period_s=self["timing.control_period_s"], gain=self["observer.gain"],
                                   limit_m_s2=self["observer.limit_m_s2"])

    def array_config(self, model="quadrotor"):
        """The RTL array this scenario needs: H = horizon, NMAX = rollouts, P and S from ``array.*``,
        sampling from ``sampling_source``, averaging from ``averaging``."""
        return ArrayConfig(pipelines=self["array.pipelines"], horizon=self["horizon"],
                           stage_size=self["array.stage_size"], max_rollouts=self["rollouts"], model=model,
                           sampling=self["sampling_source"], averaging=self["averaging"])

    def plant_config(self):
        return PlantConfig(substep_s=self["plant.substep_s"], mass_scale=self["plant.mass_scale"],
                           inertia_scale=self["plant.inertia_scale"], force_n=self["plant.force_n"],
                           random_force_std_n=self["plant.random_force_std_n"],
                           disturbance_seed=self["plant.disturbance_seed"],
                           thrust_scale=self["plant.thrust_scale"],
                           measurement_noise=self["plant.measurement_noise"])

    def check_engine(self, cfg):
        """``ValueError`` naming the field if the engine's array cannot run this scenario."""
        if self["rollouts"] > cfg.max_rollouts:
            raise ValueError(f"scenario field 'rollouts' = {self['rollouts']} exceeds the array's "
                             f"max_rollouts {cfg.max_rollouts}")
        if self["horizon"] != cfg.horizon:
            raise ValueError(f"scenario field 'horizon' = {self['horizon']} differs from the array's "
                             f"horizon {cfg.horizon}")


def _build(raw, overrides, default_name):
    for key in list(raw) + list(overrides):
        if key not in FIELDS:
            raise ValueError(f"unknown scenario field {key!r}; known fields: {', '.join(FIELDS)}")
    raw.update(overrides)
    values = {}
    for key, (_, default, _, _) in FIELDS.items():
        if raw.get(key) is None:
            if default is _REQUIRED:
                raise ValueError(f"scenario field {key!r} is required")
            values[key] = default
        else:
            values[key] = _convert(key, raw[key])
    values["name"] = values["name"] or default_name
    _check_together(values)
    return Scenario(values)


def _check_together(v):
    """Checks across fields (and the bounds a kind alone cannot say)."""
    if v["averaging"] == "onchip" and v["sampling_source"] != "onchip":
        raise ValueError(f"scenario field 'averaging' = 'onchip' needs 'sampling_source' = 'onchip', not "
                         f"{v['sampling_source']!r}: the chip averages the inputs it drew itself")
    if v["averaging"] == "onchip" and v["weighting"] not in CHIP_WEIGHTINGS:
        raise ValueError(f"scenario field 'weighting' = {v['weighting']!r} is host-only; 'averaging' = 'onchip' "
                         f"has {', '.join(CHIP_WEIGHTINGS)} (or set averaging = host)")
    if v["averaging"] == "onchip":
        try:                                                # the chip's h / lambda are float32 numbers
            check_weighting(v["weighting"], v["h"], v["lambda"])
        except ValueError as error:
            key = "h" if v["weighting"] == "normalized" else "lambda"
            raise ValueError(f"scenario field {key!r}: {error}") from None
    if not v["observer.gain"] <= 1.0:
        raise ValueError(f"scenario field 'observer.gain' must be at most 1 (the whole residual per period), "
                         f"not {v['observer.gain']!r}")
    try:
        savitzky_golay_coefficients(v["smoothing.window"], v["smoothing.order"])
    except ValueError as error:
        key = "smoothing.window" if v["smoothing.window"] % 2 == 0 else "smoothing.order"
        raise ValueError(f"scenario field {key!r}: {error}") from None
    if not v["sampling_correlation"] < 1.0:
        raise ValueError(f"scenario field 'sampling_correlation' must be below 1, not {v['sampling_correlation']!r}")
    if (v["obstacle.lo"] is None) != (v["obstacle.hi"] is None):
        raise ValueError("scenario fields 'obstacle.lo' and 'obstacle.hi' must be given together")
    if v["obstacle.lo"] is not None:
        for axis, lo, hi in zip("xyz", v["obstacle.lo"], v["obstacle.hi"]):
            if not lo < hi:
                raise ValueError(f"scenario field 'obstacle.lo' must be below 'obstacle.hi' on every axis; "
                                 f"{axis}: lo {lo} >= hi {hi}")
    if v["horizon"] % v["array.stage_size"]:
        raise ValueError(f"scenario field 'array.stage_size' = {v['array.stage_size']} must divide "
                         f"'horizon' = {v['horizon']}")
    sub = v["plant.substep_s"]
    _multiple("timing.control_period_s", v["timing.control_period_s"], sub, "plant.substep_s")
    _multiple("timing.compute_latency_s", v["timing.compute_latency_s"], sub, "plant.substep_s")
    _multiple("duration_s", v["duration_s"], v["timing.control_period_s"], "timing.control_period_s")


def scenario_path(name_or_path):
    """A scenario file: the path itself if it exists, else ``scenarios/<name>.toml`` of the project."""
    path = Path(name_or_path)
    if path.is_file():
        return path
    for candidate in (SCENARIO_DIR / f"{name_or_path}.toml", SCENARIO_DIR / str(name_or_path)):
        if candidate.is_file():
            return candidate
    names = sorted(p.stem for p in SCENARIO_DIR.glob("*.toml"))
    raise FileNotFoundError(f"no scenario {str(name_or_path)!r}: not a file, and not one of {', '.join(names)}")


def load_scenario(name_or_path, overrides=None):
    """Read, override and validate a scenario; returns :class:`Scenario` (errors name the field)."""
    path = scenario_path(name_or_path)
    try:
        raw = _flatten(tomllib.loads(path.read_text()))
    except tomllib.TOMLDecodeError as error:
        raise ValueError(f"{path}: {error}") from None
    return _build(raw, dict(overrides or {}), path.stem)
