"""Test vectors for the exp / reciprocal / weight datapath (:func:`math_fn`): special values mixed in.

Streamed per vector: ``x`` (an exp argument), ``d`` (a reciprocal argument), ``j`` (a cost); static
per segment: ``wp`` = [j_min, j_max, mode, temperature], one segment per batch. Most segments are
real batches (their ``wp`` is :func:`~hw.mppi.weights.cost_extrema` of their own costs): random
costs with inf / NaN mixed in, all costs equal, one finite cost, a subnormal J_max - J_min, an
overflowing one, a tiny lambda; the rest have random bit patterns everywhere.
"""

import numpy as np

from .exp import exp
from .reciprocal import reciprocal
from .weights import MODE_LAMBDA, MODE_NORMALIZED, cost_extrema, weight_fn

__all__ = ["math_fn", "MATH_INPUTS", "math_vectors", "BATCH_KINDS"]

#: Input groups of the combined datapath.
MATH_INPUTS = {"x": 1, "d": 1, "j": 1, "wp": 4}
_SPECIALS = np.array([0x00000000, 0x80000000, 0x7F800000, 0xFF800000, 0x7FC00000, 0xFFC00000, 0x7F800001,
                      0xFFBFFFFF, 0x00000001, 0x80000001, 0x007FFFFF, 0x00800000, 0x7F7FFFFF, 0xFF7FFFFF,
                      0x3F800000, 0xBF800000, 0xC2D20000, 0xC2D00000, 0x42B20000, 0x42B17218, 0xC2CFF1B5],
                     dtype=np.uint32)
BATCH_KINDS = ("random", "inf_nan", "all_equal", "one_finite", "subnormal_span", "overflow_span",
               "tiny_lambda", "no_finite", "bits")


def math_fn(x, d, j, wp):
    """exp(x), 1/d and the weight of j under wp side by side: one datapath for the RTL check."""
    return {"e": [exp(x[0])], "r": [reciprocal(d[0])], **weight_fn(j, wp)}


def _bits(rng, n):
    return rng.integers(0, 1 << 32, n, dtype=np.uint64).astype(np.uint32)


def _args(rng, n):
    """exp arguments and reciprocal arguments: mostly in the domains, some random bits and specials."""
    f32 = lambda v: np.asarray(v, dtype=np.float32).view(np.uint32)
    x = np.concatenate([f32(rng.uniform(-20, 0, n)), f32(rng.uniform(-104, 0, n)), f32(rng.uniform(-104, 89, n)),
                        _bits(rng, n)])
    d = np.concatenate([rng.integers(0x00800000, 0x7F800000, n, dtype=np.uint32), rng.integers(1, 0x00800000, n, dtype=np.uint32),
                        f32(rng.uniform(0.5, 300.0, n)), _bits(rng, n)])
    pick = rng.integers(0, 4 * n, n)
    x[pick[: n // 20]] = rng.choice(_SPECIALS, n // 20)
    d[pick[n // 20: n // 10]] = rng.choice(_SPECIALS, n // 20)
    return x[rng.integers(0, 4 * n, n)], d[rng.integers(0, 4 * n, n)]


def _costs(kind, rng, n):
    """(costs float32 (n,), mode, temperature) of one batch of ``kind``."""
    j = rng.uniform(50.0, 900.0, n).astype(np.float32)
    mode, temp = (MODE_NORMALIZED, np.float32(rng.choice([20.0, 1.0, 0.5, 200.0])))
    if kind == "inf_nan":
        j[rng.integers(0, n, n // 5)] = rng.choice(np.array([np.inf, -np.inf, np.nan], np.float32), n // 5)
    elif kind == "all_equal":
        j[:] = j[0]
    elif kind == "one_finite":
        j[:] = np.inf
        j[rng.integers(0, n)] = np.float32(123.5)
        j[rng.integers(0, n, n // 3)] = np.nan
    elif kind == "subnormal_span":
        base = rng.choice(np.array([0.0, 2.0 ** -140, 2.0 ** -126], np.float32))
        j = (base.view(np.uint32) + rng.integers(0, 2000, n, dtype=np.uint32)).view(np.float32)
    elif kind == "overflow_span":
        j = rng.uniform(-3.4e38, 3.4e38, n).astype(np.float32)
        j[:2] = [-3.4e38, 3.4e38]
    elif kind == "tiny_lambda":
        mode, temp = MODE_LAMBDA, np.float32(rng.choice([2.0 ** -100, 2.0 ** -140, 1e-30, 1.0, 50.0]))
        j = (j * np.float32(1e-30)).astype(np.float32)
    elif kind == "no_finite":
        j[:] = rng.choice(np.array([np.inf, np.nan, -np.inf], np.float32), n)
    elif kind == "random" and rng.random() < 0.5:
        mode, temp = MODE_LAMBDA, np.float32(rng.choice([1.0, 10.0, 0.01]))
    return j, mode, temp


def math_vectors(n, rng, batch=1000):
    """``(streamed, static, segment)`` for :func:`sim.datapath.run_datapath`: n vectors, batches of ``batch``."""
    segments = max(len(BATCH_KINDS), -(-n // batch))
    sizes = np.diff(np.linspace(0, n, segments + 1).astype(int))
    costs, wp = [], []
    for s, size in enumerate(sizes):
        kind = BATCH_KINDS[s % len(BATCH_KINDS)]
        if kind == "bits":
            j = _bits(rng, size).view(np.float32)
            wp.append(_bits(rng, 4))
            wp[-1][2] = rng.choice([MODE_NORMALIZED, MODE_LAMBDA, np.float32(-1.0)]).view(np.uint32)
        else:
            j, mode, temp = _costs(kind, rng, size)
            j_min, j_max, _ = cost_extrema(j)
            wp.append(np.array([j_min, j_max, mode, temp], np.float32).view(np.uint32))
        costs.append(np.asarray(j, np.float32).view(np.uint32))
    x, d = _args(rng, n)
    streamed = {"x": x[:, None], "d": d[:, None], "j": np.concatenate(costs)[:, None]}
    return streamed, {"wp": np.stack(wp)}, np.repeat(np.arange(len(sizes)), sizes)
