"""Operand pairs (uint32 binary32 bit patterns) for checking the float32 cores bit for bit.

Shared by the tests (``tests/test_fp.py``, through :func:`sim.fp.run_op`) and the soak
(:mod:`sim.soak`, ``bench/soak_fp.py``); numpy only, so it lives beside :mod:`.reference`.

Two sources:

* :func:`directed_pairs`: every :data:`NAMED_VALUES` entry crossed with every other, followed by the
  :data:`CONSTRUCTED_CASES` (ties, overflow by rounding, crossings of the normal/subnormal boundary,
  exact cancellation, invalid operations), each with its expected result so the reference itself is
  checked too.
* :func:`random_pairs`: one of the :data:`RANDOM_KINDS` distributions, drawn from a
  ``numpy.random.Generator``; :func:`mixed_pairs` mixes them all, shuffled into one stream.

Every value is built from bit fields or by exact float64 arithmetic, never through a Python ``float``
of a float32 result, so signalling NaNs and subnormals reach the cores unchanged.
"""

from typing import NamedTuple

import numpy as np

__all__ = ["NAMED_VALUES", "CONSTRUCTED_CASES", "RANDOM_KINDS", "DEFAULT_MIX", "directed_pairs",
           "random_pairs", "mixed_pairs", "pack"]

#: Corner-case operands, name -> bit pattern.
NAMED_VALUES = {
    "+0": 0x00000000, "-0": 0x80000000,
    "+min_sub": 0x00000001, "-min_sub": 0x80000001, "sub_2": 0x00000002, "sub_3": 0x00000003,
    "half_min_normal": 0x00400000, "half_min_normal+": 0x00400001,
    "+max_sub": 0x007FFFFF, "-max_sub": 0x807FFFFF, "max_sub-": 0x007FFFFE,
    "+min_normal": 0x00800000, "-min_normal": 0x80800000, "min_normal+": 0x00800001,
    "2min_normal-": 0x00FFFFFF, "2min_normal": 0x01000000,
    "2^-75": 0x1A000000, "2^-64": 0x1F800000, "2^-25": 0x33000000, "2^-24": 0x33800000,
    "2^-23": 0x34000000, "0.1": 0x3DCCCCCD,
    "0.5-": 0x3EFFFFFF, "+0.5": 0x3F000000, "0.5+": 0x3F000001, "0.75": 0x3F400000,
    "1-": 0x3F7FFFFF, "+1": 0x3F800000, "-1": 0xBF800000, "1+": 0x3F800001, "1+2ulp": 0x3F800002,
    "1.5": 0x3FC00000, "2-": 0x3FFFFFFF, "+2": 0x40000000, "-2": 0xC0000000, "3": 0x40400000,
    "pi": 0x40490FDB, "2^23": 0x4B000000, "2^24": 0x4B800000, "2^64": 0x5F800000,
    "2^126": 0x7E800000, "2^127": 0x7F000000, "max-": 0x7F7FFFFE,
    "+max": 0x7F7FFFFF, "-max": 0xFF7FFFFF,
    "+inf": 0x7F800000, "-inf": 0xFF800000,
    "qnan": 0x7FC00000, "-qnan": 0xFFC00000, "-qnan_payload": 0xFFC00001, "qnan_all_ones": 0x7FFFFFFF,
    "snan": 0x7F800001, "snan_a": 0x7FA00000, "-snan": 0xFF800001, "snan_max": 0x7FBFFFFF,
}

_QNAN = 0x7FC00000
_INF = 0x7F800000


class Case(NamedTuple):
    """One hand-constructed operand pair and the result IEEE-754 (our policy) requires."""

    name: str
    op: str
    a: int
    b: int
    expected: int


def _cases(op, rows):
    return [Case(name, op, a, b, z) for name, a, b, z in rows]


#: Hand-constructed pairs with known results (the comments derive them).
CONSTRUCTED_CASES = (
    _cases("add", [
        # ties: 1 + 2^-24 lies halfway between 1 and 1+ulp -> even 1; (1+ulp) + 2^-24 -> even 1+2ulp
        ("tie_to_even_down", 0x3F800000, 0x33800000, 0x3F800000),
        ("tie_to_even_up", 0x3F800001, 0x33800000, 0x3F800002),
        ("neg_tie_to_even_down", 0xBF800000, 0xB3800000, 0xBF800000),
        ("neg_tie_to_even_up", 0xBF800001, 0xB3800000, 0xBF800002),
        ("just_above_tie", 0x3F800000, 0x33800001, 0x3F800001),
        ("just_below_tie", 0x3F800001, 0x337FFFFF, 0x3F800001),
        # 1 - 2^-25 lies halfway between 1-ulp/2 (odd 0x3F7FFFFF) and 1 -> 1
        ("tie_below_binade", 0x3F800000, 0xB3000000, 0x3F800000),
        # max + half ulp(max) = 2^128 - 2^103: tie, max is odd -> rounds up to inf
        ("overflow_by_rounding_tie", 0x7F7FFFFF, 0x73000000, _INF),
        ("overflow_by_rounding", 0x7F7FFFFF, 0x73000001, _INF),
        ("neg_overflow_by_rounding", 0xFF7FFFFF, 0xF3000000, 0xFF800000),
        ("no_overflow_below_half_ulp", 0x7F7FFFFF, 0x72FFFFFF, 0x7F7FFFFF),
        ("max_plus_max", 0x7F7FFFFF, 0x7F7FFFFF, _INF),
        # the normal/subnormal boundary, both directions
        ("max_sub+min_sub=min_normal", 0x007FFFFF, 0x00000001, 0x00800000),
        ("min_normal-min_sub=max_sub", 0x00800000, 0x80000001, 0x007FFFFF),
        ("max_sub+max_sub", 0x007FFFFF, 0x007FFFFF, 0x00FFFFFE),
        ("normal_difference_subnormal", 0x00800001, 0x80800000, 0x00000001),
        ("min_sub+min_sub", 0x00000001, 0x00000001, 0x00000002),
        # exact cancellation gives +0; only (-0) + (-0) is -0
        ("x+(-x)=+0", 0x3F800000, 0xBF800000, 0x00000000),
        ("(-x)+x=+0", 0xBF800001, 0x3F800001, 0x00000000),
        ("max+(-max)=+0", 0x7F7FFFFF, 0xFF7FFFFF, 0x00000000),
        ("sub+(-sub)=+0", 0x80000001, 0x00000001, 0x00000000),
        ("(-0)+(-0)=-0", 0x80000000, 0x80000000, 0x80000000),
        ("(+0)+(-0)=+0", 0x00000000, 0x80000000, 0x00000000),
        ("1+(-(1-ulp))", 0x3F800000, 0xBF7FFFFF, 0x33800000),
        ("inf+(-inf)=nan", 0x7F800000, 0xFF800000, _QNAN),
        ("inf+max=inf", 0x7F800000, 0xFF7FFFFF, _INF),
        ("snan+1=qnan", 0x7F800001, 0x3F800000, _QNAN),
        ("1+(-qnan_payload)=qnan", 0x3F800000, 0xFFC00001, _QNAN),
    ]) + _cases("sub", [
        ("x-x=+0", 0x3F800000, 0x3F800000, 0x00000000),
        ("(-x)-(-x)=+0", 0xC0490FDB, 0xC0490FDB, 0x00000000),
        ("sub-sub=+0", 0x007FFFFF, 0x007FFFFF, 0x00000000),
        ("(-0)-(+0)=-0", 0x80000000, 0x00000000, 0x80000000),
        ("(+0)-(+0)=+0", 0x00000000, 0x00000000, 0x00000000),
        ("inf-inf=nan", 0x7F800000, 0x7F800000, _QNAN),
        ("inf-(-inf)=inf", 0x7F800000, 0xFF800000, _INF),
        ("min_normal-min_sub", 0x00800000, 0x00000001, 0x007FFFFF),
        ("max_sub-(-min_sub)", 0x007FFFFF, 0x80000001, 0x00800000),
        ("tie_below_binade", 0x3F800000, 0x33000000, 0x3F800000),
        ("overflow_by_rounding_tie", 0x7F7FFFFF, 0xF3000000, _INF),
        ("(-max)-max=-inf", 0xFF7FFFFF, 0x7F7FFFFF, 0xFF800000),
        ("snan-snan=qnan", 0xFF800001, 0x7FA00000, _QNAN),
    ]) + _cases("mul", [
        # ties at the subnormal LSB: min_sub * 0.5 = 2^-150 -> even 0; 3*2^-149 * 0.5 -> even 2*2^-149
        ("sub_tie_to_zero", 0x00000001, 0x3F000000, 0x00000000),
        ("neg_sub_tie_to_neg_zero", 0x80000001, 0x3F000000, 0x80000000),
        ("sub_tie_up", 0x00000003, 0x3F000000, 0x00000002),
        ("sub_tie_down", 0x00000005, 0x3F000000, 0x00000002),
        ("sub_tie_up_7", 0x00000007, 0x3F000000, 0x00000004),
        ("sub_above_tie", 0x00000001, 0x3F000001, 0x00000001),
        ("sub_0.75", 0x00000001, 0x3F400000, 0x00000001),
        # 2^-75 * 2^-75 = 2^-150: tie to 0; just above it rounds up to min_sub
        ("normals_to_sub_tie", 0x1A000000, 0x1A000000, 0x00000000),
        ("normals_to_sub_above_tie", 0x1A000000, 0x1A000001, 0x00000001),
        ("min_sub*min_sub=0", 0x00000001, 0x00000001, 0x00000000),
        # boundary: (1 - 2^-24) * 2^-126 is halfway between max_sub and min_normal -> even min_normal
        ("tie_up_into_min_normal", 0x3F7FFFFF, 0x00800000, 0x00800000),
        ("(2min_normal-)*0.5_tie_up", 0x00FFFFFF, 0x3F000000, 0x00800000),
        ("exact_max_sub", 0x3F7FFFFE, 0x00800000, 0x007FFFFF),
        ("min_normal*0.5", 0x00800000, 0x3F000000, 0x00400000),
        ("max_sub*2", 0x007FFFFF, 0x40000000, 0x00FFFFFE),
        ("min_sub*2^24=2^-125", 0x00000001, 0x4B800000, 0x01000000),
        ("min_normal*(1-ulp/2)", 0x00800000, 0x3F7FFFFF, 0x00800000),
        # normal results: (1+ulp)^2 = 1 + 2ulp + ulp^2 -> 1+2ulp (no tie);
        # (1.5+ulp)(1+ulp) = 1.5 + 2.5ulp + ulp^2 -> just above a tie -> 1.5+3ulp
        ("near_tie", 0x3F800001, 0x3F800001, 0x3F800002),
        ("above_tie", 0x3FC00001, 0x3F800001, 0x3FC00003),
        # (1+ulp) * 1.5 = 1.5 + 1.5ulp: tie between 1.5+ulp (odd) and 1.5+2ulp -> 1.5+2ulp
        ("tie_to_even_up", 0x3F800001, 0x3FC00000, 0x3FC00002),
        # (1+3ulp) * 1.5 = 1.5 + 4.5ulp: tie between 1.5+4ulp (even) and 1.5+5ulp -> 1.5+4ulp
        ("tie_to_even_down", 0x3F800003, 0x3FC00000, 0x3FC00004),
        # overflow: max * (1+ulp) > 2^128 outright; 0x5FAA0004 * 0x5F40C0BC = 1.99999997 * 2^127
        # lies between max and 2^128, above max + half ulp -> rounds up to inf
        ("max*(1+ulp)=inf", 0x7F7FFFFF, 0x3F800001, _INF),
        ("overflow_by_rounding", 0x5FAA0004, 0x5F40C0BC, _INF),
        ("rounds_down_to_max", 0x5FAA0001, 0x5F40C0BF, 0x7F7FFFFF),
        ("rounds_to_max-", 0x5FAA0004, 0x5F40C0BB, 0x7F7FFFFE),
        ("max*1=max", 0x7F7FFFFF, 0x3F800000, 0x7F7FFFFF),
        ("2^64*2^64=inf", 0x5F800000, 0x5F800000, _INF),
        ("-max*2=-inf", 0xFF7FFFFF, 0x40000000, 0xFF800000),
        ("0*inf=nan", 0x00000000, 0x7F800000, _QNAN),
        ("inf*(-0)=nan", 0x7F800000, 0x80000000, _QNAN),
        ("-0*5=-0", 0x80000000, 0x40A00000, 0x80000000),
        ("-inf*-1=inf", 0xFF800000, 0xBF800000, _INF),
        ("snan*0=qnan", 0x7FA00000, 0x00000000, _QNAN),
    ]) + _cases("lt", [
        ("-0<+0", 0x80000000, 0x00000000, 0), ("+0<-0", 0x00000000, 0x80000000, 0),
        ("-min_sub<+min_sub", 0x80000001, 0x00000001, 1), ("-min_sub<-0", 0x80000001, 0x80000000, 1),
        ("nan<1", 0x7FC00000, 0x3F800000, 0), ("1<snan", 0x3F800000, 0x7F800001, 0),
        ("-inf<-max", 0xFF800000, 0xFF7FFFFF, 1), ("max<inf", 0x7F7FFFFF, 0x7F800000, 1),
        ("-2<-1", 0xC0000000, 0xBF800000, 1), ("-1<-2", 0xBF800000, 0xC0000000, 0),
    ]) + _cases("le", [
        ("-0<=+0", 0x80000000, 0x00000000, 1), ("+0<=-0", 0x00000000, 0x80000000, 1),
        ("nan<=nan", 0x7FC00000, 0x7FC00000, 0), ("inf<=inf", 0x7F800000, 0x7F800000, 1),
        ("-qnan<=-inf", 0xFFC00000, 0xFF800000, 0), ("1+<=1", 0x3F800001, 0x3F800000, 0),
        ("-1+<=-1", 0xBF800001, 0xBF800000, 1),
    ]) + _cases("eq", [
        ("-0==+0", 0x80000000, 0x00000000, 1), ("nan==nan", 0x7FC00000, 0x7FC00000, 0),
        ("snan==snan", 0x7F800001, 0x7F800001, 0), ("inf==inf", 0x7F800000, 0x7F800000, 1),
        ("-inf==inf", 0xFF800000, 0x7F800000, 0), ("sub==sub", 0x007FFFFF, 0x007FFFFF, 1),
        ("+min_sub==-min_sub", 0x00000001, 0x80000001, 0),
    ])
)


def directed_pairs():
    """All named values crossed all-with-all, then every constructed case (of any op).

    Returns
    -------
    a, b : numpy.ndarray of dtype uint32, same length.
    """
    values = np.array(list(NAMED_VALUES.values()), dtype=np.uint32)
    a, b = (x.ravel() for x in np.meshgrid(values, values, indexing="ij"))
    ca = np.array([case.a for case in CONSTRUCTED_CASES], dtype=np.uint32)
    cb = np.array([case.b for case in CONSTRUCTED_CASES], dtype=np.uint32)
    return np.concatenate([a, ca, cb]), np.concatenate([b, cb, ca])


def pack(sign, exponent, fraction):
    """uint32 patterns from sign (0/1), biased exponent (0..255) and fraction (23 bits) arrays."""
    sign, exponent, fraction = (np.asarray(x, dtype=np.uint64) for x in (sign, exponent, fraction))
    return ((sign << 31) | ((exponent & 0xFF) << 23) | (fraction & 0x7FFFFF)).astype(np.uint32)


def _exact_bits(integer, power):
    """Bits of the float32 ``integer * 2**power``, which the caller guarantees is representable."""
    return np.ldexp(np.asarray(integer, dtype=np.float64), power).astype(np.float32).view(np.uint32)


def _odd(bit_length, rng):
    """Random odd integers (uint64) with exactly ``bit_length`` bits (element-wise, 1..24)."""
    top = np.uint64(1) << (np.asarray(bit_length, dtype=np.uint64) - np.uint64(1))
    low = rng.integers(0, 1 << 24, size=np.shape(bit_length), dtype=np.uint64) & (top - np.uint64(1))
    return top | low | np.uint64(1)


def _signs(n, rng):
    return rng.integers(0, 2, n, dtype=np.uint64)


def _fractions(n, rng):
    return rng.integers(0, 1 << 23, n, dtype=np.uint64)


def _uniform(n, rng):
    """Uniform 32-bit patterns for both operands (NaN/inf about 1 in 256 per operand)."""
    return tuple(rng.integers(0, 1 << 32, n, dtype=np.uint64).astype(np.uint32) for _ in range(2))


def _cancellation(n, rng):
    """Exponents equal or adjacent, fractions close, signs random: massive cancellation for add
    (opposite signs) and for sub (equal signs); a quarter of the pairs have equal magnitudes."""
    ea = rng.integers(0, 255, n)
    fa = _fractions(n, rng)
    eb = np.clip(ea + rng.integers(-1, 2, n), 0, 254)
    delta = np.uint64(1) << rng.integers(0, 23, n).astype(np.uint64)
    fb = np.where(rng.integers(0, 2, n) == 1, fa + delta, fa - delta) & np.uint64(0x7FFFFF)
    fb = np.where(rng.random(n) < 0.25, _fractions(n, rng), fb)
    same = rng.random(n) < 0.25
    eb, fb = np.where(same, ea, eb), np.where(same, fa, fb)
    return pack(_signs(n, rng), ea, fa), pack(_signs(n, rng), eb, fb)


def _tiny(n, rng):
    """Exponent field 0 (70 %, a third of them with a short fraction) or 1..3, random sign."""
    exponent = np.where(rng.random(n) < 0.7, 0, rng.integers(1, 4, n))
    fraction = _fractions(n, rng) >> np.where(rng.random(n) < 0.3, rng.integers(8, 23, n), 0).astype(np.uint64)
    return pack(_signs(n, rng), exponent, fraction)


def _subnormal_heavy(n, rng):
    """One operand subnormal or in the lowest binades; the other alike (30 %), of magnitude 2^-7..2^33
    (40 %: products cross the normal/subnormal boundary) or any finite (30 %)."""
    tiny = _tiny(n, rng)
    partner = rng.choice(3, n, p=[0.3, 0.4, 0.3])
    exponent = np.where(partner == 1, rng.integers(120, 161, n), rng.integers(1, 255, n))
    other = np.where(partner == 0, _tiny(n, rng), pack(_signs(n, rng), exponent, _fractions(n, rng)))
    swap = rng.random(n) < 0.5
    return np.where(swap, other, tiny), np.where(swap, tiny, other)


def _add_ties(n, rng):
    """``a`` normal, ``b = m * ulp(a) / 2`` with ``m`` odd of 1..24 bits: unless the sum changes
    binade, ``a + b`` lies exactly halfway between two floats. Operands swap places at random."""
    ea = rng.integers(2, 255, n)
    a = pack(_signs(n, rng), ea, _fractions(n, rng))
    b = _exact_bits(_odd(rng.integers(1, 25, n), rng), ea - 151) | (_signs(n, rng) << 31).astype(np.uint32)
    swap = rng.random(n) < 0.5
    return np.where(swap, b, a), np.where(swap, a, b)


def _mul_tie_normal(n, rng):
    """Significands whose product's odd part has exactly 25 bits: the bit right below the rounding
    point is the only 1 there. Result exponents spread over the normal range."""
    bits = rng.integers(25, 27, n)
    la = rng.integers(bits - 24, 25)
    oa, ob = _odd(la, rng), _odd(bits - la, rng)
    keep = ((oa * ob) >> np.uint64(24)) == 1
    la, lb, oa, ob = la[keep], (bits - la)[keep], oa[keep], ob[keep]
    fa = (oa << (24 - la).astype(np.uint64)) & np.uint64(0x7FFFFF)
    fb = (ob << (24 - lb).astype(np.uint64)) & np.uint64(0x7FFFFF)
    m = int(keep.sum())
    result = rng.integers(-125, 127, m)                          # unbiased exponent of a * b (about)
    ua = rng.integers(np.maximum(-126, result - 127), np.minimum(127, result + 126) + 1)
    return pack(_signs(m, rng), ua + 127, fa), pack(_signs(m, rng), result - ua + 127, fb)


def _mul_tie_subnormal(n, rng):
    """``a * b = o * 2**-150`` with ``o`` odd below 2**24: halfway between two subnormals (or between
    max_sub and min_normal); the operands themselves may be normal or subnormal."""
    la = rng.integers(1, 24, n)
    lb = rng.integers(1, 25 - la)
    xa = rng.integers(-149, 0, n)
    a = _exact_bits(_odd(la, rng), xa)
    b = _exact_bits(_odd(lb, rng), -150 - xa)
    return a | (_signs(n, rng) << 31).astype(np.uint32), b | (_signs(n, rng) << 31).astype(np.uint32)


def _mul_ties(n, rng):
    """Constructed multiplication ties: about 2/3 with normal results, 1/3 subnormal."""
    parts, have = [], 0
    while have < n - n // 3:
        a, b = _mul_tie_normal(n, rng)
        parts.append((a, b))
        have += a.size
    a = np.concatenate([p[0] for p in parts])[:n - n // 3]
    b = np.concatenate([p[1] for p in parts])[:n - n // 3]
    sa, sb = _mul_tie_subnormal(n // 3, rng)
    return np.concatenate([a, sa]), np.concatenate([b, sb])


def _near_limits(n, rng):
    """Products whose exponent lands near overflow (2/5) or underflow (2/5), sums of two huge values
    (1/5); fractions near all-ones half of the time, so rounding can carry past the limit."""
    mode = rng.choice(3, n, p=[0.4, 0.4, 0.2])
    target = np.where(mode == 0, rng.integers(250, 257, n), rng.integers(-26, 4, n))   # biased result exp
    total = target + 127
    ea = rng.integers(np.maximum(1, total - 254), np.minimum(254, total - 1) + 1)
    eb = total - ea
    huge = mode == 2
    ea, eb = np.where(huge, rng.integers(252, 255, n), ea), np.where(huge, rng.integers(252, 255, n), eb)
    fractions = []
    for _ in range(2):
        near_top = np.uint64(0x7FFFFF) - (_fractions(n, rng) >> rng.integers(10, 24, n).astype(np.uint64))
        fractions.append(np.where(rng.random(n) < 0.5, near_top, _fractions(n, rng)))
    sb = np.where(huge & (rng.random(n) < 0.8), 0, _signs(n, rng))
    sa = np.where(huge, 0, _signs(n, rng))
    return pack(sa, ea, fractions[0]), pack(sb, eb, fractions[1])


_GENERATORS = {"uniform": _uniform, "cancellation": _cancellation, "subnormal": _subnormal_heavy,
               "add_ties": _add_ties, "mul_ties": _mul_ties, "near_limits": _near_limits}
#: Names accepted by :func:`random_pairs`.
RANDOM_KINDS = tuple(_GENERATORS)
#: Share of each kind in :func:`mixed_pairs`.
DEFAULT_MIX = {"uniform": 0.3, "cancellation": 0.15, "subnormal": 0.15, "add_ties": 0.15,
               "mul_ties": 0.15, "near_limits": 0.1}


def random_pairs(kind, n, rng):
    """``n`` random operand pairs of one distribution.

    Parameters
    ----------
    kind : str
        One of :data:`RANDOM_KINDS`: ``"uniform"`` (all 32-bit patterns), ``"cancellation"`` (near-equal
        magnitudes), ``"subnormal"`` (exponent field 0 or tiny), ``"add_ties"`` / ``"mul_ties"`` (exact
        results halfway between two floats), ``"near_limits"`` (near overflow and underflow).
    n : int
        Number of pairs (>= 0).
    rng : numpy.random.Generator

    Returns
    -------
    a, b : numpy.ndarray of dtype uint32, shape ``(n,)``.
    """
    if kind not in _GENERATORS:
        raise ValueError(f"Unknown operand distribution {kind!r}; expected one of {', '.join(RANDOM_KINDS)}")
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
        raise ValueError(f"Number of pairs must be a non-negative integer, not {n!r}")
    if n == 0:
        return np.zeros(0, dtype=np.uint32), np.zeros(0, dtype=np.uint32)
    a, b = _GENERATORS[kind](int(n), rng)
    return a.astype(np.uint32), b.astype(np.uint32)


def mixed_pairs(n, rng, mix=None):
    """``n`` pairs drawn from every kind in the shares of ``mix`` (default :data:`DEFAULT_MIX`), shuffled.

    Returns
    -------
    a, b : numpy.ndarray of dtype uint32, shape ``(n,)``.
    """
    mix = DEFAULT_MIX if mix is None else mix
    weights = np.array(list(mix.values()), dtype=np.float64)
    counts = np.floor(weights / weights.sum() * n).astype(int)
    counts[0] += n - counts.sum()
    parts = [random_pairs(kind, int(count), rng) for kind, count in zip(mix, counts)]
    order = rng.permutation(n)
    return (np.concatenate([p[0] for p in parts])[order], np.concatenate([p[1] for p in parts])[order])
