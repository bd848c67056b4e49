"""The terminal stage: J = c_H + phi(x_H), with the rollout index travelling alongside."""

from amaranth.hdl import Module, Signal
from amaranth.lib import data, wiring
from amaranth.lib.wiring import In, Out

from .interfaces import Cost, Slot

__all__ = ["TerminalStage"]


class TerminalStage(wiring.Component):
    """A compiled terminal-cost datapath (ports ``x``, ``c``, ``p``, ``i_valid`` -> ``j``, ``o_valid``).

    Takes the slot on ``up`` in the cycles ``take_up`` is high (the phase in which the stages take
    from upstream: in the other phases the last stage's output is still recirculating), at most
    one per cycle; its cost leaves on ``o_cost`` ``latency`` cycles later.

    Attributes
    ----------
    up : In(:class:`~.interfaces.Slot`).   take_up : In(1).   p : In(ArrayLayout(32, n_params)).
    o_cost : Out(:class:`~.interfaces.Cost`), local rollout index and J; no back-pressure.
    """

    def __init__(self, datapath, latency, nx, n_params, idx_bits):
        self._datapath = datapath
        self.latency = latency
        self.idx_bits = idx_bits
        super().__init__({"up": In(Slot(nx, idx_bits)), "take_up": In(1), "p": In(data.ArrayLayout(32, n_params)),
                          "o_cost": Out(Cost(idx_bits))})

    def elaborate(self, platform):
        m = Module()
        m.submodules.datapath = dp = self._datapath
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
