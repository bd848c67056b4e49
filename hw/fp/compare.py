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
        0 (combinational) to :attr:`MAX_LATENCY` = 2. Registers go after the result, then after the
        magnitude comparisons (see :class:`~.pipeline.CutPlan`).

    Attributes
    ----------
    a, b : In(32).  i_valid : In(1).  z : Out(1).  o_valid : Out(1).  latency : int.
    """

    a: In(32)
    b: In(32)
    i_valid: In(1)
    z: Out(1)
    o_valid: Out(1)

    #: Estimated delay (ns, ECP5 speed 6) of each section: classify and compare, then combine.
    SECTION_NS = (4.0, 1.5)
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
        v = self._plan.cut(m, 0, valid=self.i_valid, unordered=a.is_nan | b.is_nan,
                           both_zero=a.is_zero & b.is_zero, a_sign=a.sign, b_sign=b.sign,
                           mag_lt=a.mag < b.mag, mag_gt=a.mag > b.mag, same=self.a == self.b)
        equal = v["same"] | v["both_zero"]
        less = ((v["a_sign"] & ~v["b_sign"] & ~v["both_zero"])
                | (~v["a_sign"] & ~v["b_sign"] & v["mag_lt"])
                | (v["a_sign"] & v["b_sign"] & v["mag_gt"]))
        result = {"lt": less, "le": less | equal, "eq": equal}[self.op] & ~v["unordered"]
        v = self._plan.cut(m, 1, valid=v["valid"], z=result)
        m.d.comb += [self.z.eq(v["z"]), self.o_valid.eq(v["valid"])]
        return m
