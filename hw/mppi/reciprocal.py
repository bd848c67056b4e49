"""1 / d in float32, written once in the dataflow DSL (numpy golden model and RTL from one source).

Defined for every float32 d: 1/(+-0) = +-inf, 1/(+-inf) = +-0, NaN -> NaN, the sign carried over;
subnormal d are handled exactly (results above the largest float become inf), and results below
2^-126 (|d| > 2^126) come out subnormal. The weights use it on spans and temperatures (positive,
normal or subnormal) and on the weight sum (>= 1); ``bench/mppi_math_accuracy.py`` measures it.

Construction (add, sub, mul, lt, eq, where and the uint32 ops; no divider, no FMA)
----------------------------------------------------------------------------------
1. a = |d| (clear the sign bit); a subnormal or zero a is scaled by 2^24 first (exact), and the
   result by 2^24 at the end.
2. Split a = m 2^(E - 127), m in [1, 2), with bit masks: ``m = as_float(frac | 0x3F800000)``, and
   ``s = as_float((E << 23) ^ 0x7F800000) = 2^(128 - E)`` (E = 0 gives inf, E = 255 gives 0).
3. 1/m: a linear start ``24/17 - 8/17 m`` (relative error <= 1/17), two Newton steps
   ``y + y (1 - m y)`` (error about 1.2e-5), then one last Newton step whose residual 1 - m y is
   computed exactly: m and y are split into 12-bit halves with a bit mask (``& 0xFFFFF000``), the
   four partial products are exact, and ``1 - mh yh`` is exact (Sterbenz), so the last step rounds
   only once, at its final add: the result is within 0.5 ulp + about 2e-4 ulp of 1/m.
4. ``1/d = ((y * 0.5) * s) * k`` (k = 2^24 for a subnormal d, else 1): the first product is exact,
   the second rounds only when the result is subnormal, the third only on overflow.

Cost: 14 mul, 12 add/sub, 2 compares, 2 selects, bit masks (wires and one LUT level); latency 43
cycles at the default core latencies (``Datapath(...).report()``).
"""

import numpy as np

from hw.dataflow import as_float, as_uint, where

__all__ = ["reciprocal"]

_SMALLEST_NORMAL = np.float32(2.0 ** -126)
_TWO24 = np.float32(2.0 ** 24)
_ONE = np.float32(1.0)
_START = (np.float32(24.0 / 17.0), np.float32(8.0 / 17.0))      # 1/m ~ 24/17 - 8/17 m on [1, 2)
_NAN = np.float32(np.nan)


def _high_half(v):
    """``v`` with the low 12 of its 24 significant bits cleared (exact halves: v = high + (v - high))."""
    return as_float(as_uint(v) & 0xFFFFF000)


def reciprocal(d):
    """1/d of a float32 value (numpy array or traced): module docstring for the steps and specials."""
    bits = as_uint(d)
    sign = bits & 0x80000000
    a = as_float(bits & 0x7FFFFFFF)
    subnormal = a < _SMALLEST_NORMAL
    k = where(subnormal, _TWO24, _ONE)
    b = as_uint(a * k)
    m = as_float((b & 0x007FFFFF) | 0x3F800000)
    s = as_float((b & 0x7F800000) ^ 0x7F800000)
    y = _START[0] - _START[1] * m
    for _ in range(2):
        y = y + y * (_ONE - m * y)
    mh, yh = _high_half(m), _high_half(y)
    ml, yl = m - mh, y - yh
    residual = (((_ONE - mh * yh) - mh * yl) - ml * yh) - ml * yl
    y = y + y * residual
    magnitude = ((y * np.float32(0.5)) * s) * k
    return where(d == d, as_float(as_uint(magnitude) | sign), _NAN)
