"""exp(x) in float32, written once in the dataflow DSL (numpy golden model and RTL from one source).

Every float32 x has a defined result: NaN -> NaN, -inf and x < -104 -> +0 (through the subnormals:
exp(x) < 2^-150 rounds to 0), +inf and x > 88.73 -> +inf, exp(+-0) = 1 exactly. The weights use
x in [-h, 0] and -inf (:mod:`hw.mppi.weights`); ``bench/mppi_math_accuracy.py`` measures the error
against float64 over that domain, the underflow range and the whole finite range.

Construction (add, sub, mul, lt, where and the uint32 ops; no FMA, no divider)
------------------------------------------------------------------------------
1. Clamp x to [-105, 89] (two compares, two selects; NaN passes through): outside, the result is
   already 0 or inf, and inside the integer n below stays in [-151, 128].
2. Range reduction: ``t = x * log2(e) + 1.5 * 2^23`` rounds x / ln 2 to the nearest integer n in the
   low bits of ``t`` (the magic-number trick), ``nf = t - 1.5 * 2^23`` is n exactly, and
   ``r = (x - nf * LN2_HI) - nf * LN2_LO`` (Cody-Waite: LN2_HI has 15 significant bits, so
   ``nf * LN2_HI`` and the first subtraction are exact), |r| <= 0.3466 (a little more when
   x * log2(e) rounds).
3. Polynomial: ``exp(r) = 1 + (r + r^2 p(r))`` with p of degree 4 (Horner), a float32 minimax fit of
   (exp(r) - 1 - r) / r^2 on |r| <= 0.3535 (relative error of the fit 3.5e-9 = 0.06 ulp). Adding
   the 1 last keeps the rounding of the small terms below the final ulp.
4. Scaling by 2^n in two exact steps so the only rounding is the last multiply, also when the
   result is subnormal: for x < 0, ``(e * 2^(n + 64)) * 2^-64``; for x >= 0, ``(e * 2^(n - 64)) * 2^64``
   (overflow to inf). 2^(n +- 64) is built from the bits of ``t``: ``(as_uint(t) + bias) << 23``.

Cost: 11 mul, 10 add/sub, 3 compares, 4 selects, 2 uint32 adds (and wires); latency 40 cycles at the
default core latencies (``Datapath(...).report()``).
"""

import numpy as np

from hw.dataflow import as_float, as_uint, where

__all__ = ["exp", "EXP_CLAMP", "EXP_POLY"]

#: x is clamped to this range first; outside it exp is 0 (below, < 2^-150) or inf (above).
EXP_CLAMP = (np.float32(-105.0), np.float32(89.0))
_LOG2E = np.float32(1.4426950408889634)
_MAGIC = np.float32(12582912.0)                 # 1.5 * 2^23: t = x log2(e) + MAGIC rounds to an integer
_MAGIC_BITS = 0x4B400000                        # as_uint(MAGIC); as_uint(t) = MAGIC_BITS + n
_LN2_HI = np.float32(0.693359375)               # 0x3F317200: 15 significant bits, nf * LN2_HI exact
_LN2_LO = np.float32(np.log(2.0) - 0.693359375)
#: p(r) = c2 + c3 r + c4 r^2 + c5 r^3 + c6 r^4, float32 (exp(r) = 1 + r + r^2 p(r)).
EXP_POLY = tuple(np.float32(v) for v in (0.49999994, 0.16666509, 0.04166853, 0.008370127, 0.0013811612))
_TWO64, _TWO_M64 = np.float32(2.0 ** 64), np.float32(2.0 ** -64)


def _bias(n_plus):
    """uint32 constant c with ((MAGIC_BITS + n) + c) = n + 127 + n_plus (mod 2^32)."""
    return (127 + n_plus - _MAGIC_BITS) % (1 << 32)


def exp(x):
    """e^x of a float32 value (numpy array or traced): module docstring for the steps and specials."""
    lo, hi = EXP_CLAMP
    x = where(x < lo, lo, x)
    x = where(hi < x, hi, x)
    t = x * _LOG2E + _MAGIC
    nf = t - _MAGIC
    r = (x - nf * _LN2_HI) - nf * _LN2_LO
    c2, c3, c4, c5, c6 = EXP_POLY
    p = (((c6 * r + c5) * r + c4) * r + c3) * r + c2
    e = (r * r) * p + r + np.float32(1.0)
    negative = x < np.float32(0.0)
    n_bits = as_uint(t)
    biased = where(negative, n_bits + _bias(64), n_bits + _bias(-64))        # n + 191 or n + 63
    first = as_float(biased << 23)                                        # 2^(n + 64) or 2^(n - 64)
    return (e * first) * where(negative, _TWO_M64, _TWO64)
