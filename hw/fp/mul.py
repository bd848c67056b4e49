"""binary32 multiplication core."""

from amaranth.hdl import Cat, Const, Module, Mux, Signal
from amaranth.lib import wiring
from amaranth.lib.wiring import In, Out

from .float32 import BIAS, CANONICAL_NAN, POS_INF_MAG, unpack
from .pipeline import CutPlan
from .rounding import EXP_SHAPE, leading_zeros, round_increment, saturate, saturate_pack, shift_left, shift_right_sticky

__all__ = ["FloatMul"]

_LOW = 18     # the significands split at bit 18: four products that each fit one 18 x 18 DSP multiplier
_WINDOW = 26  # product bits kept for rounding: 24 + guard + round; the rest goes into the sticky bit


class FloatMul(wiring.Component):
    """``z = a * b`` in IEEE-754 binary32, round to nearest even, subnormals kept.

    0 * inf and any NaN operand give the canonical NaN ``0x7FC00000``; the sign of zero and infinite
    results is the XOR of the operand signs.

    A subnormal operand is normalised *before* the product (two subnormals always give +-0), so the
    48-bit product of two normal significands has at most one leading zero; only a result below the
    normal range needs a (26-bit) right shift. The datapath is eleven sections, each followed by a cut
    point (see :class:`~.pipeline.CutPlan`): classify (the subnormal operand, if any, goes first); its
    leading-zero count; normalise it by multiples of 8, then by 0-7 bits (and the exponent); the four
    partial products (18 x 18, 6 x 18, 18 x 6, 6 x 6: one DSP multiplier each); the two middle
    products summed; the top 30 product bits; select the window by the top bit and shift by
    multiples of 8 for underflow; shift by 0-7; round to nearest even; saturate and pack.

    Parameters
    ----------
    latency : int
        Cycles from operands to result, 0 (combinational) to :attr:`MAX_LATENCY` = 11. The output is
        registered from latency 1; further registers go where they split the estimated path delay
        (:attr:`SECTION_NS`) most evenly.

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
    SECTION_NS = (3.1, 5.6, 3.5, 3.5, 6.9, 3.8, 4.4, 4.4, 3.8, 6.3, 3.1)
    MAX_LATENCY = len(SECTION_NS)

    def __init__(self, latency=2):
        self._plan = CutPlan(latency, self.SECTION_NS, "mul")
        self.latency = latency
        super().__init__()

    def elaborate(self, platform):
        m = Module()
        cut = lambda index, **values: self._plan.cut(m, index, **values)
        a = unpack(self.a)
        b = unpack(self.b)
        sign = a.sign ^ b.sign

        # 0: classify. Products of two subnormals (< 2**-252) round to zero; otherwise at most one
        # operand, x, is subnormal and y is normal (or zero, itself a special result).
        a_sub = ~a.sig[23]
        b_sub = ~b.sig[23]
        invalid = a.is_nan | b.is_nan | (a.is_inf & b.is_zero) | (a.is_zero & b.is_inf)
        infinite = a.is_inf | b.is_inf
        zero = a.is_zero | b.is_zero | (a_sub & b_sub)
        special_z = Mux(invalid, CANONICAL_NAN, Cat(Mux(infinite, POS_INF_MAG, 0), sign))
        exp_sum = Signal(EXP_SHAPE, name="exp_sum")       # signed, so the bias subtraction cannot wrap
        m.d.comb += exp_sum.eq(a.exp + b.exp)
        v = cut(0, valid=self.i_valid, special=invalid | infinite | zero, special_z=special_z, sign=sign,
                exp_sum=exp_sum, x=Mux(a_sub, a.sig, b.sig), y=Mux(a_sub, b.sig, a.sig))
        keep = lambda v, *names: {k: v[k] for k in ("valid", "special", "special_z", "sign") + names}

        # 1: x's leading zeros; 2, 3: normalise x. The exponent of product bit 46 is
        # e = exp_sum - 127 - lz; for either position of the top product bit (46: exponent e, 47: e + 1)
        # the core needs the exponent and the right shift into the subnormal range (1 - exponent, when
        # that is positive). Each is one add of lz to a term of exp_sum formed beside the count.
        exp_sum = v["exp_sum"]
        v = cut(1, **keep(v, "x", "y"), lz=leading_zeros(v["x"]),
                e_46=exp_sum - BIAS, e_47=exp_sum - (BIAS - 1), r_46=(BIAS + 1) - exp_sum, r_47=BIAS - exp_sum)
        terms = {name: Signal(EXP_SHAPE, name=name) for name in ("e_46", "e_47", "r_46", "r_47")}
        m.d.comb += [terms[name].eq(v[name] - v["lz"]) for name in ("e_46", "e_47")]
        m.d.comb += [terms[name].eq(v[name] + v["lz"]) for name in ("r_46", "r_47")]
        v = cut(2, **keep(v, "y"), **terms, x=shift_left(v["x"], v["lz"][3:], 8), lz=v["lz"][:3])
        # 3: a positive r (its low 11 bits then hold it whole) is a right shift, saturated at 31; else 0.
        under = {top: v[f"r_{top}"] > 0 for top in (46, 47)}
        v = cut(3, **keep(v, "y"), x=shift_left(v["x"], v["lz"]),
                **{f"shift_{top}": Mux(under[top], saturate(v[f"r_{top}"][:11], 5), 0) for top in (46, 47)},
                **{f"exp_{top}": Mux(under[top], 1, v[f"e_{top}"]) for top in (46, 47)})
        exps = ("shift_46", "shift_47", "exp_46", "exp_47")

        # 4: the four partial products; 5, 6: their sum (only bits 18 and up need an adder).
        x, y = v["x"], v["y"]
        v = cut(4, **keep(v, *exps), lo=x[:_LOW] * y[:_LOW], mid_a=x[_LOW:] * y[:_LOW], mid_b=x[:_LOW] * y[_LOW:],
                hi=x[_LOW:] * y[_LOW:])
        v = cut(5, **keep(v, *exps), mid=v["mid_a"] + v["mid_b"], lo_sticky=v["lo"][:_LOW].any(),
                top=Cat(v["lo"][_LOW:], v["hi"]))
        product = Signal(48 - _LOW, name="product_hi")          # product bits 18..47
        m.d.comb += product.eq(v["top"] + v["mid"])
        v = cut(6, **keep(v, *exps), product=product, lo_sticky=v["lo_sticky"])

        # 7, 8: the 26-bit window under the top bit, shifted right for underflow; sticky below it.
        p, top47 = v["product"], v["product"][-1]
        shift = Mux(top47, v["shift_47"], v["shift_46"])
        window = Mux(top47, p[-_WINDOW:], p[-_WINDOW - 1:-1])
        below = v["lo_sticky"] | p[:48 - _WINDOW - 1 - _LOW].any() | (top47 & p[48 - _WINDOW - 1 - _LOW])
        window, dropped = shift_right_sticky(window, shift[3:], 8)
        v = cut(7, **keep(v), exp_n=Mux(top47, v["exp_47"], v["exp_46"]), window=window, sticky=below | dropped,
                shift=shift[:3])
        window, dropped = shift_right_sticky(v["window"], v["shift"])
        v = cut(8, **keep(v, "exp_n"), window=window, sticky=v["sticky"] | dropped)

        # 9: round; 10: saturate and pack, special results.
        packed = round_increment(m, v["exp_n"], v["window"], v["sticky"])
        v = cut(9, **keep(v), packed=packed)
        z = Mux(v["special"], v["special_z"], saturate_pack(v["sign"], v["packed"]))
        v = cut(10, valid=v["valid"], z=z)
        m.d.comb += [self.z.eq(v["z"]), self.o_valid.eq(v["valid"])]
        return m
