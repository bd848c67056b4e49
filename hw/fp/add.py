"""binary32 addition and subtraction core."""

from amaranth.hdl import Cat, Const, Module, Mux, Signal
from amaranth.lib import wiring
from amaranth.lib.wiring import In, Out

from .float32 import CANONICAL_NAN, POS_INF_MAG, unpack
from .pipeline import CutPlan
from .rounding import EXP_SHAPE, leading_zeros, round_increment, saturate, saturate_pack, shift_left, shift_right_sticky

__all__ = ["FloatAdd"]

_GRS = 3   # guard, round and sticky bits below the significand: enough for exact RNE addition
_WIDTH = 24 + _GRS


class FloatAdd(wiring.Component):
    """``z = a + b`` (or ``a - b``) in IEEE-754 binary32, round to nearest even, subnormals kept.

    Exact cancellation gives +0 (-0 only for (-0) + (-0)); inf - inf and any NaN operand give the
    canonical NaN ``0x7FC00000``.

    The datapath is ten sections, each followed by a cut point (see :class:`~.pipeline.CutPlan`):
    classify and compare magnitudes; order the operands; align by multiples of 8 bits; align by
    0-7 bits (sticky bits gathered beside each shift); the 28-bit significand add; the leading-zero
    count (a marker bit caps it where the result turns subnormal); normalise by multiples of 8;
    normalise by 0-7; round to nearest even; saturate to infinity and select special results.

    Parameters
    ----------
    latency : int
        Cycles from operands to result, 0 (combinational) to :attr:`MAX_LATENCY` = 10. The output is
        registered from latency 1; further registers go where they split the estimated path delay
        (:attr:`SECTION_NS`) most evenly.
    subtract : bool
        Compute ``a - b``.

    Attributes
    ----------
    a, b : In(32) operand bits.  i_valid : In(1), travels with the operands.
    z : Out(32) result bits.     o_valid : Out(1), ``i_valid`` delayed by ``latency``.
    latency : int
    """

    a: In(32)
    b: In(32)
    i_valid: In(1)
    z: Out(32)
    o_valid: Out(1)

    #: Estimated delay (ns, ECP5 speed 6) of each section, in dataflow order.
    SECTION_NS = (3.8, 3.1, 3.8, 4.4, 3.8, 6.2, 3.1, 3.1, 6.3, 3.1)
    MAX_LATENCY = len(SECTION_NS)

    def __init__(self, latency=2, *, subtract=False):
        self._plan = CutPlan(latency, self.SECTION_NS, "sub" if subtract else "add")
        self.latency = latency
        self.subtract = subtract
        super().__init__()

    def elaborate(self, platform):
        m = Module()
        cut = lambda index, **values: self._plan.cut(m, index, **values)
        a = unpack(self.a)
        b = unpack(self.b)
        b_sign = ~b.sign if self.subtract else b.sign

        # 0: classify, compare magnitudes, both exponent differences.
        invalid = a.is_nan | b.is_nan | (a.is_inf & b.is_inf & (a.sign != b_sign))
        inf_sign = Mux(a.is_inf, a.sign, b_sign)
        v = cut(0, valid=self.i_valid, special=invalid | a.is_inf | b.is_inf,
                special_z=Mux(invalid, CANONICAL_NAN, Cat(Const(POS_INF_MAG, 31), inf_sign)),
                a_big=a.mag >= b.mag, d_ab=(a.exp - b.exp)[:8], d_ba=(b.exp - a.exp)[:8],
                effective_sub=a.sign != b_sign, a_sign=a.sign, a_exp=a.exp, a_sig=a.sig,
                b_sign=b_sign, b_exp=b.exp, b_sig=b.sig)

        # 1: order by magnitude; the alignment shift, saturated (31 shifts every bit out).
        a_big = v["a_big"]
        v = cut(1, valid=v["valid"], special=v["special"], special_z=v["special_z"],
                effective_sub=v["effective_sub"], big_sign=Mux(a_big, v["a_sign"], v["b_sign"]),
                big_exp=Mux(a_big, v["a_exp"], v["b_exp"]), big_sig=Mux(a_big, v["a_sig"], v["b_sig"]),
                small=Mux(a_big, v["b_sig"], v["a_sig"]) << _GRS,
                shift=saturate(Mux(a_big, v["d_ab"], v["d_ba"]), 5))
        keep = lambda v: {k: v[k] for k in ("valid", "special", "special_z", "effective_sub", "big_sign",
                                            "big_exp", "big_sig")}

        # 2, 3: align the smaller significand, the bits shifted out gathered into a sticky bit.
        small, dropped = shift_right_sticky(v["small"], v["shift"][3:], 8)
        v = cut(2, **keep(v), small=small, dropped=dropped, shift=v["shift"][:3])
        small, dropped = shift_right_sticky(v["small"], v["shift"])
        subtrahend = Cat(small[0] | dropped | v["dropped"], small[1:], Const(0, 1))
        v = cut(3, **keep(v), operand=subtrahend ^ v["effective_sub"].replicate(_WIDTH + 1))

        # 4: add or subtract (big - small = big + ~small + 1). total's top bit weighs 2**(big_exp + 1 - 127),
        # so a left shift by at most big_exp keeps the exponent >= 1: the marker bit caps the count there.
        total = Signal(_WIDTH + 1, name="total")
        m.d.comb += total.eq(Cat(Const(0, _GRS), v["big_sig"]) + v["operand"] + v["effective_sub"])
        marker = Cat(v["big_exp"] == _WIDTH - i for i in range(_WIDTH + 1))
        v = cut(4, **keep(v), total=total, marker=marker)

        # 5: leading zeros; an exact zero is a special result (+0, or the common sign of two zeros).
        zero = v["total"] == 0
        zero_z = Cat(Const(0, 31), ~v["effective_sub"] & v["big_sign"])
        lz = Signal(range(_WIDTH + 2), name="lz")
        m.d.comb += lz.eq(leading_zeros(v["total"] | v["marker"]))
        v = cut(5, valid=v["valid"], special=v["special"] | zero, special_z=Mux(v["special"], v["special_z"], zero_z),
                big_sign=v["big_sign"], big_exp=v["big_exp"], total=v["total"], lz=lz)

        # 6, 7: normalise.
        exp_n = Signal(EXP_SHAPE, name="exp_n")
        m.d.comb += exp_n.eq(v["big_exp"] + 1 - v["lz"])
        v = cut(6, valid=v["valid"], special=v["special"], special_z=v["special_z"], big_sign=v["big_sign"],
                exp_n=exp_n, sig=shift_left(v["total"], v["lz"][3:], 8), lz=v["lz"][:3])
        v = cut(7, valid=v["valid"], special=v["special"], special_z=v["special_z"], big_sign=v["big_sign"],
                exp_n=v["exp_n"], sig=shift_left(v["sig"], v["lz"]))

        # 8: round; 9: saturate and pack, special results.
        packed = round_increment(m, v["exp_n"], v["sig"], Const(0, 1))
        v = cut(8, valid=v["valid"], special=v["special"], special_z=v["special_z"], big_sign=v["big_sign"],
                packed=packed)
        z = Mux(v["special"], v["special_z"], saturate_pack(v["big_sign"], v["packed"]))
        v = cut(9, valid=v["valid"], z=z)
        m.d.comb += [self.z.eq(v["z"]), self.o_valid.eq(v["valid"])]
        return m
