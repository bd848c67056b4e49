"""Detour waypoints round the obstacle box, on the host: the reference MPPI tracks while the way is blocked.

MPPI with a 0.5 s horizon sees about 0.2 m ahead. When the straight line to the target crosses the
obstacle's cost box, every sampled rollout that heads for the target ends in the box or in front of
it, and the quadratic position cost has a local minimum in front of the wall: the vehicle parks there
(0.48 m short) or finds the way round only after seconds of drifting along the face. A wider or
shifted wall makes it worse, as the randomized campaign showed. The guide gives MPPI an intermediate
reference it can see, and changes nothing in the kernel or the RTL (the reference is a runtime
parameter):

- the segment from the measured position p to the target t is clear of the cost box [lo, hi] (the
  raw box inflated by the vehicle radius and ``obstacle.margin_m``): the reference is t;
- otherwise, for each axis a and side (lo_a - c or hi_a + c, c = ``clearance_m``) the three-leg
  path p -> w1 -> w2 -> t with w1 = p and w2 = t, both with coordinate a moved to that side: w1 -> w2
  runs outside the box's slab in a, p -> w1 and w2 -> t move along a only; of the paths whose legs
  are all clear, the shortest is taken (none: the reference stays the target), and the reference is w1 until p has left
  the box's slab in a (p_a beyond lo_a or hi_a), then w2. As soon as the straight segment from p to t
  is clear, the reference is the target again.

The choice is made afresh at every control step from the measured position only (no memory), so
two engines that give the same commands give the same references.
"""

import numpy as np

__all__ = ["segment_hits_box", "detour_reference"]


def segment_hits_box(a, b, lo, hi):
    """Whether the segment from ``a`` to ``b`` (3,) meets the closed box [lo, hi] (slab test, float64)."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    lo, hi = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
    d = b - a
    t0, t1 = 0.0, 1.0
    for k in range(3):
        if d[k] == 0.0:
            if not lo[k] <= a[k] <= hi[k]:
                return False
            continue
        u0, u1 = (lo[k] - a[k]) / d[k], (hi[k] - a[k]) / d[k]
        t0, t1 = max(t0, min(u0, u1)), min(t1, max(u0, u1))
        if t0 > t1:
            return False
    return True


def detour_reference(position, target, lo, hi, clearance_m):
    """The reference position (3,) float64: ``target`` when the way is clear, else a detour waypoint.

    Parameters
    ----------
    position : (3,) measured position p (m).   target : (3,) the target t (m).
    lo, hi : (3,) the cost box (m), already inflated.   clearance_m : c > 0, how far outside it (m).
    """
    p, t = np.asarray(position, dtype=np.float64), np.asarray(target, dtype=np.float64)
    lo, hi = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
    if not segment_hits_box(p, t, lo, hi):
        return t.copy()
    best = None
    for axis in range(3):
        for side in (lo[axis] - clearance_m, hi[axis] + clearance_m):
            w1, w2 = p.copy(), t.copy()
            w1[axis] = w2[axis] = side
            if segment_hits_box(p, w1, lo, hi) or segment_hits_box(w2, t, lo, hi):
                continue
            length = np.linalg.norm(w1 - p) + np.linalg.norm(w2 - w1) + np.linalg.norm(t - w2)
            if best is None or length < best[0]:
                best = (length, axis, w1, w2)
    if best is None:
        return t.copy()
    _, axis, w1, w2 = best
    outside = p[axis] < lo[axis] or p[axis] > hi[axis]
    return w2 if outside else w1
