"""Shared pieces of the arithmetic cores: shifters, leading-zero count, round to nearest even, pack.

An arithmetic core reduces its operands to a *normalised* result ``(sign, exp_n, sig_n, sticky)``: a
``W``-bit unsigned significand ``sig_n`` whose top bit (bit ``W-1``) weighs ``2**(exp_n - 127)``,
``exp_n`` a signed biased exponent, either normal (top bit set, ``exp_n >= 1``) or subnormal
(``exp_n == 1``, top bit clear), and ``sticky`` set when non-zero bits were already discarded below
``sig_n``. :func:`round_increment` rounds the top 24 bits to nearest, ties to even, into the packed
magnitude; :func:`saturate_pack` turns a magnitude past the largest finite into infinity. Rounding
carries propagate from fraction into exponent, so a subnormal that rounds up becomes the smallest
normal and a value that rounds past the largest finite becomes infinity with no extra case.

Shifters take their amount in *steps* (a power of two), so that a core can split one shift into a
coarse and a fine shift with a register between them.
"""

from amaranth.hdl import Cat, Const, Mux, Signal, signed

__all__ = ["leading_zeros", "shift_left", "shift_right_sticky", "saturate", "round_increment",
           "saturate_pack", "EXP_SHAPE"]

#: Shape of raw and normalised exponents: holds every exponent a binary32 add or multiply produces.
EXP_SHAPE = signed(12)


def leading_zeros(value):
    """Count of leading zeros of ``value`` (``len(value)`` when it is 0), as a balanced tree of muxes."""
    width = len(value)
    size = 1
    while size <= width:       # a power of two strictly above width leaves room for a sentinel 1
        size *= 2
    padded = Cat(Const(0, size - width - 1), Const(1, 1), value)   # sentinel caps the count at width

    def tree(lo, n):           # (all-zero flag, count) of padded[lo : lo + n]
        if n == 1:
            return ~padded[lo], Const(0, 0)
        half = n // 2
        zero_hi, count_hi = tree(lo + half, half)
        zero_lo, count_lo = tree(lo, half)
        return zero_hi & zero_lo, Cat(Mux(zero_hi, count_lo, count_hi), zero_hi)

    return tree(0, size)[1]


def _steps(amount, step):
    """``amount * step`` for a power-of-two ``step``, as a shift amount."""
    if step < 1 or step & (step - 1):
        raise ValueError(f"shift step must be a power of two, not {step!r}")
    return Cat(Const(0, step.bit_length() - 1), amount)


def shift_left(value, amount, step=1):
    """``value << (amount * step)``, truncated to ``len(value)`` bits."""
    return (value << _steps(amount, step))[:len(value)]


def shift_right_sticky(value, amount, step=1):
    """``(value >> (amount * step), any 1 bit shifted out)``; the first keeps ``len(value)`` bits.

    The shifted-out flag is an OR over ``step``-bit groups, each gated by ``amount > group``, so it
    is built beside the shifter rather than after it.
    """
    width = len(value)
    shifted = (value >> _steps(amount, step))[:width]
    groups = range(min(-(-width // step), 2 ** len(amount) - 1))
    dropped = Cat(value[g * step:(g + 1) * step].any() & (amount > g) for g in groups).any()
    return shifted, dropped


def saturate(value, bits):
    """``min(value, 2**bits - 1)`` for an unsigned ``value``, in ``bits`` bits."""
    return Mux(value[bits:].any(), 2 ** bits - 1, value[:bits])


def round_increment(m, exp_n, sig_n, sticky):
    """Round a normalised significand to nearest even; the packed magnitude, before saturation.

    Returns ``(exp_n - 1) * 2**23 + kept + round_up``, where ``kept`` is the top 24
    bits (hidden bit included: exact for normal and subnormal results alike, and the +1 of rounding
    carries into the exponent).
    """
    width = len(sig_n)
    kept = sig_n[width - 24:]                         # hidden bit + 23 fraction bits
    guard = sig_n[width - 25]
    rest = sig_n[:width - 25].any() | sticky
    round_up = guard & (rest | kept[0])
    field = Signal(EXP_SHAPE, name="exp_field")       # exponent field before rounding
    m.d.comb += field.eq(exp_n - 1 + kept[23])
    packed = Signal(len(field) + 24, name="packed")
    m.d.comb += packed.eq(Cat(kept[:23], field) + round_up)
    return packed


def saturate_pack(sign, packed):
    """32 result bits from :func:`round_increment`'s magnitude: infinity from ``0x7F800000`` up."""
    overflow = packed[23:] >= 0xFF
    return Cat(Mux(overflow, 0x7F800000, packed[:31]), sign)
