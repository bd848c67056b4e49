"""Random stage inputs with the awkward cases mixed in: overflow to inf, NaN and inf states, zero and
subnormal components, positions exactly on obstacle-box faces. All uint32 bit patterns."""

import numpy as np

__all__ = ["stage_vectors"]


def _f32(x):
    return np.asarray(x, dtype=np.float32).view(np.uint32)


def stage_vectors(model, n, n_segments, rng, with_u=True):
    """``(streamed, static, segment)`` for :func:`sim.datapath.run_datapath` and the golden model.

    Rows are grouped in ``n_segments`` segments of equal parameter rows (weights, reference, box).
    """
    nx, nu, n_p = model.nx, model.nu, model.params.size
    x = rng.normal(0.0, 1.0, size=(n, nx)).astype(np.float32)
    c = rng.uniform(0.0, 100.0, size=(n, 1)).astype(np.float32)
    u = rng.normal(0.0, 2.0, size=(n, nu)).astype(np.float32)
    p = rng.uniform(-1.0, 1.0, size=(n_segments, n_p)).astype(np.float32)
    for name, width in model.params.fields:           # weights and penalties are non-negative
        at = model.params.offset(name)
        if name.startswith("w_") or name == "obstacle_penalty":
            p[:, at:at + width] = np.abs(p[:, at:at + width]) * np.float32(10)
    segment = np.repeat(np.arange(n_segments), -(-n // n_segments))[:n]
    xb, cb, ub = _f32(x).copy(), _f32(c).copy(), _f32(u).copy()
    kinds = rng.integers(0, 10, size=n)
    cols = rng.integers(0, nx, size=n)
    for i in range(n):
        k, col = kinds[i], cols[i]
        if k == 0:                                     # huge values: squares overflow to inf
            xb[i, col] = _f32(np.float32(rng.choice([3e19, -3e19, 3.4e38])))
        elif k == 1:                                   # inf and NaN components, quiet and signalling
            xb[i, col] = rng.choice([0x7F800000, 0xFF800000, 0x7FC00000, 0x7F800001, 0xFFA00005])
        elif k == 2:                                   # zeros and subnormals
            xb[i, :] = np.where(rng.random(nx) < 0.5, rng.integers(0, 0x800000, nx), rng.choice([0, 0x80000000], nx))
            ub[i, :] = rng.integers(0, 0x800000, nu) | rng.choice([0, 0x80000000], nu).astype(np.uint32)
        elif k == 3 and "box_lo" in dict(model.params.fields):   # position exactly on a box face
            lo, hi = model.params.offset("box_lo"), model.params.offset("box_hi")
            row = p[segment[i]]
            a, b = np.minimum(row[lo:lo + 3], row[hi:hi + 3]), np.maximum(row[lo:lo + 3], row[hi:hi + 3])
            pos = rng.uniform(a, b).astype(np.float32)
            axis = rng.integers(0, 3)
            pos[axis] = (a if rng.random() < 0.5 else b)[axis]
            xb[i, :3] = _f32(pos)
    if "box_lo" in dict(model.params.fields):          # boxes with lo <= hi for most segments
        lo, hi = model.params.offset("box_lo"), model.params.offset("box_hi")
        a, b = np.minimum(p[:, lo:lo + 3], p[:, hi:hi + 3]), np.maximum(p[:, lo:lo + 3], p[:, hi:hi + 3])
        p[:, lo:lo + 3], p[:, hi:hi + 3] = a, b
        # re-place face points now that the boxes are ordered
        for i in np.nonzero(kinds == 3)[0]:
            row = p[segment[i]]
            axis = cols[i] % 3
            xb[i, axis] = _f32(row[(lo if rng.random() < 0.5 else hi) + axis])
    streamed = {"x": xb, "c": cb}
    if with_u:
        streamed["u"] = ub
    return streamed, {"p": _f32(p)}, segment
