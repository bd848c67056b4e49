"""binary32 comparison cores: ``lt``, ``le``, ``eq`` with 1-bit results."""

from amaranth.hdl import Module
from amaranth.lib import wiring
from amaranth.lib.wiring import In, Out

from .float32 import unpack
from .pipeline import CutPlan

__all__ = ["FloatCompare", "COMPARISONS"]

COMPARISONS = ("lt", "le", "eq")


class FloatCompare(wiring.Component):
    """``z = a < b``, ``a <= b`` or ``a == b`` on binary32 values, as IEEE-754 defines them.

    False whenever an operand is a NaN (unordered); ``-0 == +0``.

    Parameters
    ----------
    op : {"lt", "le", "eq"}
    latency : int
        0 (combinational) to :attr:`MAX_LATENCY` = 3. Registers go after the result, then where
        they shorten the longest section (see :class:`~.pipeline.CutPlan`): after the per-half
        magnitude comparisons (two 16-bit carry chains side by side instead of one 31-bit chain),
        after their combination.

    Attributes
    ----------
    a, b : In(32).  i_valid : In(1).  z : Out(1).  o_valid : Out(1).  latency : int.
    """

    a: In(32)
    b: In(32)
    i_valid: In(1)
    z: Out(1)
    o_valid: Out(1)

    #: Estimated delay (ns, ECP5 speed 6) of each section: classify and compare each 16-bit half
    #: of the magnitudes, combine the halves, combine signs and classes into the result.
    SECTION_NS = (3.0, 1.5, 1.5)
    MAX_LATENCY = len(SECTION_NS)

    def __init__(self, op, latency=1):
        if op not in COMPARISONS:
            raise ValueError(f"Comparison must be one of {', '.join(COMPARISONS)}, not {op!r}")
        self.op = op
        self._plan = CutPlan(latency, self.SECTION_NS, op)
        self.latency = latency
        super().__init__()

    def elaborate(self, platform):
        m = Module()
        a = unpack(self.a)
        b = unpack(self.b)
        # Section 0: classes, and each 16-bit half of the magnitudes (and of the raw bits) compared.
        ah, al, bh, bl = a.mag[16:], a.mag[:16], b.mag[16:], b.mag[:16]
        v = self._plan.cut(m, 0, valid=self.i_valid, unordered=a.is_nan | b.is_nan,
                           both_zero=a.is_zero & b.is_zero, a_sign=a.sign, b_sign=b.sign,
                           hi_lt=ah < bh, hi_gt=ah > bh, hi_eq=ah == bh, lo_lt=al < bl, lo_gt=al > bl,
                           same_hi=self.a[16:] == self.b[16:], same_lo=self.a[:16] == self.b[:16])
        # Section 1: the halves combined into the 31-bit magnitude order and raw equality.
        v = self._plan.cut(m, 1, valid=v["valid"], unordered=v["unordered"], both_zero=v["both_zero"],
                           a_sign=v["a_sign"], b_sign=v["b_sign"],
                           mag_lt=v["hi_lt"] | (v["hi_eq"] & v["lo_lt"]),
                           mag_gt=v["hi_gt"] | (v["hi_eq"] & v["lo_gt"]), same=v["same_hi"] & v["same_lo"])
        # Section 2: signs and classes.
        equal = v["same"] | v["both_zero"]
        less = ((v["a_sign"] & ~v["b_sign"] & ~v["both_zero"])
                | (~v["a_sign"] & ~v["b_sign"] & v["mag_lt"])
                | (v["a_sign"] & v["b_sign"] & v["mag_gt"]))
        result = {"lt": less, "le": less | equal, "eq": equal}[self.op] & ~v["unordered"]
        v = self._plan.cut(m, 2, valid=v["valid"], z=result)
        m.d.comb += [self.z.eq(v["z"]), self.o_valid.eq(v["valid"])]
        return m
