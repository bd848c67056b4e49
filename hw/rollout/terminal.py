"""The terminal stage: J = c_H + phi(x_H), with the rollout index travelling alongside.

Folded (``ii > 1``): the slot is registered first (the last stage's slot leaves in the cycle before a
phase 0, see :mod:`.timing`), so it enters the folded datapath on phase 0; the index travels through
registers shifted once per ``ii`` cycles (:func:`~.phase.strided_delay`).
"""

from amaranth.hdl import Module, Signal
from amaranth.lib import data, wiring
from amaranth.lib.wiring import In, Out

from .interfaces import Cost, Slot
from .phase import phase_counter, strided_delay

__all__ = ["TerminalStage"]


class TerminalStage(wiring.Component):
    """A compiled terminal-cost datapath (ports ``x``, ``c``, ``p``, ``i_valid`` -> ``j``, ``o_valid``).

    Takes the slot on ``up`` in the cycles ``take_up`` is high (the phase in which the stages take
    from upstream: in the other phases the last stage's output is still recirculating), at most
    one per cycle; its cost leaves on ``o_cost`` ``latency`` cycles later (``latency + 1`` folded).
    ``ii``: the datapath's initiation interval (1: spatial).

    Attributes
    ----------
    up : In(:class:`~.interfaces.Slot`).   take_up : In(1).   p : In(ArrayLayout(32, n_params)).
    o_cost : Out(:class:`~.interfaces.Cost`), local rollout index and J; no back-pressure.
    """

    def __init__(self, datapath, latency, nx, n_params, idx_bits, ii=1):
        self._datapath = datapath
        self.latency = latency
        self.ii = ii
        self.idx_bits = idx_bits
        super().__init__({"up": In(Slot(nx, idx_bits)), "take_up": In(1), "p": In(data.ArrayLayout(32, n_params)),
                          "o_cost": Out(Cost(idx_bits))})

    def elaborate(self, platform):
        m = Module()
        m.submodules.datapath = dp = self._datapath
        if self.ii > 1:
            return self._folded(m, dp)
        m.d.comb += [dp.x.eq(self.up.x), dp.c.eq(self.up.c), dp.p.eq(self.p),
                     dp.i_valid.eq(self.up.valid & self.take_up)]
        idx = self.up.idx
        for k in range(self.latency):
            reg = Signal(self.idx_bits, name=f"idx_d{k + 1}", reset_less=True)
            m.d.sync += reg.eq(idx)
            idx = reg
        m.d.comb += [self.o_cost.payload.cost.eq(dp.j), self.o_cost.payload.index.eq(idx),
                     self.o_cost.valid.eq(dp.o_valid)]
        return m

    def _folded(self, m, dp):
        x_r = Signal(len(self.up.x.as_value()), name="x_r", reset_less=True)
        c_r = Signal(32, name="c_r", reset_less=True)
        idx_r = Signal(self.idx_bits, name="idx_r", reset_less=True)
        valid_r = Signal(name="valid_r")
        m.d.sync += [x_r.eq(self.up.x.as_value()), c_r.eq(self.up.c), idx_r.eq(self.up.idx),
                     valid_r.eq(self.up.valid & self.take_up)]
        m.d.comb += [dp.x.eq(x_r), dp.c.eq(c_r), dp.p.eq(self.p), dp.i_valid.eq(valid_r)]
        entering = phase_counter(m, self.ii) == 0
        m.d.comb += [self.o_cost.payload.cost.eq(dp.j), self.o_cost.valid.eq(dp.o_valid),
                     self.o_cost.payload.index.eq(strided_delay(m, idx_r, entering, self.ii, self.latency, "idx"))]
        return m
