"""Smoothing of the averaged sequence: a Savitzky-Golay filter over the horizon, fed the applied past.

The weighted average u* of N sampled sequences carries the sampling noise of its estimate: each
step's average is an independent draw around the optimum (white sampling), so the command chatters
from one control step to the next (thrust total variation 398 N over the 10 s obstacle flight at
N = 200, 886 N at N = 50). A least-squares polynomial of degree ``order`` fitted over ``window``
neighbouring steps and evaluated at the centre keeps every trend of degree <= order exactly and
averages the noise over the window. Before step 0 the window sees the commands actually applied
(the last ``window // 2`` of them, the initial command until there are that many), so the first
input, the one that is applied, is filtered with its past instead of extrapolated; after the last
step it sees the last step repeated (as the warm start's shift repeats it).

Chosen over colored (AR(1)) sampling noise and over a smaller update step, by golden flights of the
randomized obstacle at N = 200 (seeds 1-4, thrust total variation median, successes): this filter
(window 9, order 2) 70 N, 4/4; AR(1) noise a = 0.9 189 N, 2/4 (a = 0.95 157 N, 1/4: slow noise
explores the hover badly); a step u_nom + 0.6 (u* - u_nom) 279 N, 4/4 (0.3 diverges); a plain
5-step moving average 49 N, 4/4 but at 9 steps 2/4 (its lag). At N = 50 (seeds 1-10) it lifts the
randomized obstacle from 7/10 to 10/10.

The filter runs on the host in float64 on the bits the engine returned, so two engines that return
identical u* (or identical costs) still fly byte-identical flights. Its weights are partly negative,
so unlike the average it can leave the actuator limits by a fraction of a window's swing; the plant
clips what it applies and the samples are clipped before any rollout (the shipped flights command
2.2-12.2 N of the 0-24 N thrust range and at most 0.09 of the +-1 N m torques).
"""

from collections import deque

import numpy as np

__all__ = ["savitzky_golay_coefficients", "SequenceSmoother"]


def savitzky_golay_coefficients(window, order):
    """Weights (window,) float64 of the centred least-squares fit of degree ``order``, evaluated at the centre.

    ``window`` odd >= 1, order >= 0 and below the window unless the window is 1 (off: the weight 1)
    (``ValueError`` naming the value otherwise). The weights sum to 1 and reproduce any polynomial
    of degree <= order exactly.
    """
    if isinstance(window, bool) or not isinstance(window, (int, np.integer)) or window < 1 or window % 2 == 0:
        raise ValueError(f"smoothing window must be an odd integer >= 1 (1: off), not {window!r}")
    if isinstance(order, bool) or not isinstance(order, (int, np.integer)) or order < 0:
        raise ValueError(f"smoothing order must be an integer >= 0, not {order!r}")
    if window == 1:
        return np.ones(1)
    if not order < window:
        raise ValueError(f"smoothing order must be below the window ({window}), not {order!r}")
    offsets = np.arange(window, dtype=np.float64) - window // 2
    return np.linalg.pinv(np.vander(offsets, int(order) + 1, increasing=True))[0]


class SequenceSmoother:
    """The filter of a controller: ``smooth(u_star)`` returns the sequence to apply and warm-start from.

    Parameters
    ----------
    window, order : see :func:`savitzky_golay_coefficients`; window 1 returns u* unchanged.
    initial_command : (nu,) the command applied before the first control step (the history's fill).
    """

    def __init__(self, window, order, initial_command):
        self.coefficients = savitzky_golay_coefficients(window, order)
        self.window = int(window)
        half = self.window // 2
        self.applied = deque([np.asarray(initial_command, dtype=np.float64)] * half, maxlen=half)

    def smooth(self, u_star):
        """The filtered (H, nu) float64 sequence; records its step 0 as the command applied now."""
        u_star = np.asarray(u_star, dtype=np.float64)
        if self.window == 1:
            return u_star.copy()
        half = self.window // 2
        past = np.array(self.applied, dtype=np.float64).reshape(half, u_star.shape[1])
        padded = np.concatenate([past, u_star, np.repeat(u_star[-1:], half, axis=0)])
        windows = np.lib.stride_tricks.sliding_window_view(padded, self.window, axis=0)   # (H, nu, window)
        out = windows @ self.coefficients
        self.applied.append(out[0].copy())
        return out

    def keep(self, command):
        """Record ``command`` as applied now without a new sequence (a batch without a finite cost)."""
        if self.window > 1:
            self.applied.append(np.asarray(command, dtype=np.float64).copy())
