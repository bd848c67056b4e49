"""Rollout weights in float32, written once in the dataflow DSL (numpy golden model and RTL).

Two weightings (:data:`WEIGHTINGS`), as in :mod:`host.mppi.weights` but in float32 throughout:

``normalized`` (the paper, corrected)   w_i = exp(-h (J_i - J_min) / (J_max - J_min)), h > 0
``lambda`` (classic MPPI)               w_i = exp(-(J_i - J_min) / lambda), lambda > 0

J_min and J_max are taken over the finite costs only (:func:`cost_extrema`: of equal values, -0
and +0 included, the one of the lowest rollout index; so the result does not depend on the order
the costs arrive in, and the hardware may take them as they leave the array).
A batch without a finite cost has no weights: the caller flags it (``finite == 0``) and leaves u*
unchanged.

Per cost (:func:`rollout_weight`), with the batch constants of :func:`weight_constants`:

    d = J_i - J_min                                   (>= 0; 0 exactly when J_i == J_min)
    q = (d * k) * r,  r = 1 / (denom * k)             (q = d / denom; :func:`~hw.mppi.reciprocal`)
    a = q * gain                                      (normalized: gain = h, denom = J_max - J_min;
                                                       lambda: gain = 1, denom = lambda)
    w_i = 0 if J_i is not finite, else 1 if d == 0, else exp(-a) (0 where a is NaN)

* **All costs equal** (or one finite cost): J_max - J_min = 0, every finite rollout has d = 0, so
  every finite weight is exactly 1 (u* is their plain average).
* **Tiny spans**: when denom < 2^-64 (a subnormal J_max - J_min, a tiny lambda), d and denom are
  both scaled by k = 2^64 (exact) before the reciprocal, so the normalized q stays in [0, 1] and the
  weights in [exp(-h), 1] however small the span is.
* **Overflowing spans** (J_max - J_min = inf, only for |J| near 3.4e38): r = 0, so q = 0 and w = 1
  for every finite d, and a = NaN (inf * 0) gives 0 for a d that overflowed too.
* The best rollout always has weight 1, so the weight sum is >= 1 whenever ``finite > 0``.
"""

import numpy as np

from hw.dataflow import as_float, as_uint, where

from .exp import exp
from .reciprocal import reciprocal

__all__ = ["WEIGHTINGS", "MODE_NORMALIZED", "MODE_LAMBDA", "is_finite", "cost_extrema", "weight_constants",
           "rollout_weight", "weight_fn", "WEIGHT_INPUTS", "check_weighting", "batch_weights"]

WEIGHTINGS = ("normalized", "lambda")
#: The ``mode`` word of the weight registers: a float32 1.0 selects normalized, 0.0 lambda.
MODE_NORMALIZED, MODE_LAMBDA = np.float32(1.0), np.float32(0.0)
_INF = np.float32(np.inf)
_TINY, _SCALE = np.float32(2.0 ** -64), np.float32(2.0 ** 64)
_ONE, _ZERO = np.float32(1.0), np.float32(0.0)
#: Input groups of the weight datapath: ``j`` one cost (streamed), ``wp`` = [j_min, j_max, mode,
#: temperature] (static; temperature = h for normalized, lambda for lambda).
WEIGHT_INPUTS = {"j": 1, "wp": 4}


def is_finite(x):
    """Whether the float32 ``x`` is finite: its exponent field, read as a float (0, 2^e or inf), is below inf."""
    return as_float(as_uint(x) & 0x7F800000) < _INF


def cost_extrema(costs):
    """``(j_min, j_max, finite)`` of float32 costs (N,): over the finite costs, i ascending.

    A cost replaces the running minimum (maximum) only when strictly below (above) it, starting from
    +inf (-inf), so ``j_min`` is the first finite cost equal to the minimum (-0 and +0 are equal);
    the hardware's first pass makes the same comparisons. No finite cost: (+inf, -inf, 0).
    """
    j = np.asarray(costs, dtype=np.float32)
    ok = is_finite(j)
    if not ok.any():
        return _INF, -_INF, 0
    idx = np.flatnonzero(ok)
    return j[idx[np.argmin(j[idx])]], j[idx[np.argmax(j[idx])]], int(ok.sum())


def weight_constants(j_min, j_max, mode, temperature):
    """Batch constants ``(k, r, gain)`` of the weights (module docstring); static in hardware."""
    normalized = _ZERO < mode
    denom = where(normalized, j_max - j_min, temperature)
    gain = where(normalized, temperature, _ONE)
    k = where(denom < _TINY, _SCALE, _ONE)
    return k, reciprocal(denom * k), gain


def rollout_weight(j, j_min, k, r, gain):
    """w_i of one cost ``j`` (module docstring), given the batch constants."""
    d = j - j_min
    a = ((d * k) * r) * gain
    e = where(a == a, exp(-a), _ZERO)
    return where(is_finite(j), where(d == _ZERO, _ONE, e), _ZERO)


def weight_fn(j, wp):
    """The weight datapath: ``j`` = [J_i], ``wp`` = [j_min, j_max, mode, temperature] -> ``w``."""
    j_min, j_max, mode, temperature = wp
    return {"w": [rollout_weight(j[0], j_min, *weight_constants(j_min, j_max, mode, temperature))]}


def check_weighting(weighting, h, lam):
    """``(mode, temperature)`` float32 for the weight registers, or a ``ValueError`` naming the bad value.

    ``h`` (normalized) or ``lam`` (lambda) must be a finite number > 0 that is also > 0 and finite in
    float32.
    """
    if weighting not in WEIGHTINGS:
        raise ValueError(f"weighting {weighting!r} unknown; expected one of {', '.join(WEIGHTINGS)}")
    name, value = ("h", h) if weighting == "normalized" else ("lam", lam)
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise ValueError(f"weighting {weighting!r} needs a number {name} > 0, not {value!r}")
    with np.errstate(over="ignore"):
        as32 = np.float32(value)
    if not (np.isfinite(value) and value > 0 and np.isfinite(as32) and as32 > 0):
        raise ValueError(f"weighting {weighting!r} needs a finite {name} > 0 (also in float32), not {value!r}")
    return (MODE_NORMALIZED if weighting == "normalized" else MODE_LAMBDA), as32


def batch_weights(costs, weighting="normalized", h=20.0, lam=1.0):
    """``(w, j_min, j_max, finite)``: float32 weights (N,) of float32 costs, the golden model.

    ``w`` is all zeros when no cost is finite (``finite == 0``).
    """
    mode, temperature = check_weighting(weighting, h, lam)
    j = np.asarray(costs, dtype=np.float32)
    j_min, j_max, finite = cost_extrema(j)
    if finite == 0:
        return np.zeros(j.shape, np.float32), j_min, j_max, 0
    with np.errstate(all="ignore"):
        w = weight_fn([j], [j_min, j_max, mode, temperature])["w"][0]
    return np.asarray(w, dtype=np.float32), j_min, j_max, finite
