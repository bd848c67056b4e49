"""Randomized scenario variants (``--randomize target``, ``--randomize obstacle``), seeded and reproducible.

A variant is a few scenario fields drawn from the run's seed (its own generator stream, independent of
the MPPI sampler and the plant's disturbances), returned as overrides so that the scenario validates
them like any ``--set`` value, and recorded in the run file.

Ranges (uniform draws, around the scenario file's own values):

- ``target``: each coordinate of ``target`` shifted by up to +-:data:`TARGET_JITTER_M`.
- ``obstacle``: the box centre shifted by up to +-:data:`OBSTACLE_SHIFT_M` per axis (x, y, z); its
  size along each axis scaled by a factor in :data:`OBSTACLE_SCALE` (for the wall of
  ``obstacle.toml``, 1 cm thick in x, 40 cm in y and z: centre x 0.23-0.27 m, y and z 0.15-0.35 m;
  thickness 0.5-2 cm; 30-50 cm wide and tall).

Both keep the start and the target outside the box the cost sees (the raw box inflated by the
vehicle radius plus ``obstacle.margin_m``) by at least :data:`KEEP_OUT_M`: a draw that violates it
is drawn again (up to :data:`MAX_DRAWS` times), so the distribution is the uniform one restricted to
the feasible set. Without that, the target could sit inside the penalised region and no flight could
succeed.
"""

import numpy as np

from hw.kernel.quadrotor import QuadrotorParams

__all__ = ["RANDOMIZABLE", "draw_variant", "TARGET_JITTER_M", "OBSTACLE_SHIFT_M", "OBSTACLE_SCALE",
           "KEEP_OUT_M", "MAX_DRAWS"]

RANDOMIZABLE = ("target", "obstacle")
#: Largest shift of each target coordinate (m).
TARGET_JITTER_M = 0.25
#: Largest shift of the obstacle box centre per axis (x, y, z) (m).
OBSTACLE_SHIFT_M = (0.02, 0.10, 0.10)
#: Range of the factor applied to the obstacle's size per axis (x, y, z).
OBSTACLE_SCALE = ((0.5, 2.0), (0.75, 1.25), (0.75, 1.25))
#: Least distance (m) of the start and the target outside the inflated (cost) box.
KEEP_OUT_M = 0.01
#: Draws before giving up on a feasible variant.
MAX_DRAWS = 1000
#: Generator stream of the variant draws: ``default_rng([seed, _STREAM])``.
_STREAM = 7


def _outside(point, lo, hi, by):
    """Whether ``point`` lies outside the box [lo - by, hi + by]."""
    p = np.asarray(point)
    return bool(np.any(p < np.asarray(lo) - by) or np.any(p > np.asarray(hi) + by))


def draw_variant(scenario, randomize, seed, vehicle=QuadrotorParams()):
    """Overrides ``{field: [floats]}`` of the variant of ``scenario`` for ``seed`` (``{}`` if none).

    ``ValueError`` if ``obstacle`` is asked of a scenario without one, or if no feasible draw is found.
    """
    randomize = tuple(randomize)
    if not randomize:
        return {}
    if "obstacle" in randomize and scenario.obstacle is None:
        raise ValueError(f"--randomize obstacle: scenario {scenario.name!r} has no obstacle")
    rng = np.random.default_rng([seed, _STREAM])
    start = np.asarray(scenario["initial_position"])
    inflate = vehicle.radius_m + scenario["obstacle.margin_m"]
    for _ in range(MAX_DRAWS):
        out = {}
        target = np.asarray(scenario["target"])
        if "target" in randomize:
            target = target + rng.uniform(-TARGET_JITTER_M, TARGET_JITTER_M, 3)
            out["target"] = target.tolist()
        if scenario.obstacle is None:
            return out
        lo, hi = (np.asarray(v) for v in scenario.obstacle)
        if "obstacle" in randomize:
            centre = (lo + hi) / 2 + rng.uniform(-1.0, 1.0, 3) * np.asarray(OBSTACLE_SHIFT_M)
            half = (hi - lo) / 2 * np.array([rng.uniform(a, b) for a, b in OBSTACLE_SCALE])
            lo, hi = centre - half, centre + half
            out["obstacle.lo"], out["obstacle.hi"] = lo.tolist(), hi.tolist()
        if _outside(start, lo - inflate, hi + inflate, KEEP_OUT_M) and \
                _outside(target, lo - inflate, hi + inflate, KEEP_OUT_M):
            return out
    raise ValueError(f"--randomize {' '.join(randomize)}: no variant of {scenario.name!r} keeps the start and "
                     f"the target outside the obstacle in {MAX_DRAWS} draws (seed {seed})")
