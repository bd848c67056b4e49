"""Rollout weights from costs, and the weighted average of the sampled sequences.

Two weightings (``WEIGHTINGS``), both computed in float64 from the float32 costs:

``normalized`` (the paper, corrected)
    w_i = exp(-h (J_i - J_min) / (J_max - J_min)), h > 0: the best rollout gets weight 1, the worst
    exp(-h). The paper prints w_i = exp(-h (J_i - J_top) / (J_bot - J_top)) with J_top = max J and
    J_bot = min J; since J_bot - J_top < 0 that is exp(+h (J_i - J_max) / |J_max - J_min|), which
    gives the WORST rollout the largest weight (1) and the best exp(-h): MPPI would then steer toward
    high cost. We swap the roles of min and max. When J_max == J_min every weight is 1.
``median`` (normalized by a robust spread)
    w_i = exp(-h (J_i - J_min) / (J_med - J_min)), J_med the median of the finite costs: as
    ``normalized``, but a few rollouts with very high cost (those through the obstacle box, which
    pay its flat penalty at every step inside) do not set the scale. With ``normalized`` they make
    J_max - J_min large, every rollout that misses the box gets a weight close to 1 and the average
    is nearly the plain mean of the samples (the controller loses its authority exactly next to the
    obstacle); here the median rollout gets exp(-h) whatever the outliers. When J_med == J_min
    (half the batch or more ties with the best) every rollout at J_min gets weight 1, the others 0.
``lambda`` (classic MPPI)
    w_i = exp(-(J_i - J_min) / lambda), lambda > 0 (the temperature, in cost units).

Non-finite costs (inf, NaN: a rollout that overflowed) get weight 0 and take no part in J_min/J_max.
A batch without any finite cost has no weights at all (:func:`rollout_weights` returns ``None``).
"""

import numpy as np

__all__ = ["WEIGHTINGS", "rollout_weights", "weighted_sequence"]

WEIGHTINGS = ("normalized", "median", "lambda")


def rollout_weights(costs, weighting="normalized", h=None, lam=None):
    """Unnormalised weights float64 (N,), or ``None`` when no cost is finite.

    Parameters
    ----------
    costs : (N,) rollout costs J (float32 from the engine).
    weighting : ``"normalized"`` or ``"median"`` (need ``h``), or ``"lambda"`` (needs ``lam``).
    h : the paper's sharpness h > 0.   lam : the temperature lambda > 0.
    """
    j = np.asarray(costs, dtype=np.float64)
    finite = np.isfinite(j)
    if not finite.any():
        return None
    j_min = j[finite].min()
    w = np.zeros_like(j)
    if weighting in ("normalized", "median"):
        if h is None or not h > 0:
            raise ValueError(f"weighting {weighting!r} needs h > 0, not {h!r}")
        top = j[finite].max() if weighting == "normalized" else np.median(j[finite])
        span = top - j_min
        if span == 0:
            w[finite] = 1.0 if weighting == "normalized" else (j[finite] == j_min).astype(np.float64)
        else:
            w[finite] = np.exp(-h * (j[finite] - j_min) / span)
    elif weighting == "lambda":
        if lam is None or not lam > 0:
            raise ValueError(f"weighting 'lambda' needs lambda > 0, not {lam!r}")
        w[finite] = np.exp(-(j[finite] - j_min) / lam)
    else:
        raise ValueError(f"weighting {weighting!r} unknown; expected one of {', '.join(WEIGHTINGS)}")
    return w


def weighted_sequence(weights, u_seq):
    """u*[H, nu] = sum_i w_i u_i / sum_i w_i in float64, over the WHOLE sequence.

    ``weights`` (N,) float64 with at least one positive entry (the best rollout always has weight 1);
    ``u_seq`` (N, H, nu). Rollouts with weight 0 contribute nothing (their inputs are finite anyway).
    numpy's own (pairwise) sums rather than BLAS: the result depends only on the values, never on
    threading or memory alignment, so equal costs give equal bits on every run.
    """
    w = np.asarray(weights, dtype=np.float64)
    u = np.asarray(u_seq, dtype=np.float64)
    return (w[:, None, None] * u).sum(axis=0) / w.sum()
