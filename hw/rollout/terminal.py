"""The terminal stage: J = c_H + phi(x_H), with the rollout index travelling alongside.

Folded (``ii > 1``): the slot is registered first (the last stage's slot leaves in the cycle before a
phase 0, see :mod:`.timing`), so it enters the folded datapath on phase 0; the index travels through
registers shifted once per ``ii`` cycles (:func:`~.phase.strided_delay`). The parameters p are
copied into registers of the stage's own (``p_r``), so the register file's p nets end at one
flip-flop per bit here instead of at the folded multiplexers' gates spread over the terminal (the
copy took the lowest router2 overuse of the (4, 4, 1) quadrotor array on the ECP5 from 1,474
wires to 131). The copy lags p by one cycle, which no slot can see: the first reaches the terminal
a whole pipeline (K x S loops) after a start, and p cannot change while the array is busy.

Slower (a datapath folded at ``ii`` a multiple of the stages' ``up_ii``, e.g. the quadrotor's
terminal on 1 addsub, 1 mul and 1 cmp unit at II 51 behind (5, 5, 1) stages at II 17): slots arrive
up to one per ``up_ii`` cycles, in a group of at most ``depth``; a FIFO of ``depth`` entries
(``amaranth.lib.fifo.SyncFIFO``) takes them, and the register loads its oldest in the cycle before
each of the datapath's phase 0s. The FIFO never overflows when ``ii <= S x up_ii`` (a stage's
group of ``depth`` slots leaves every ``S x L`` cycles; checked by the caller).
"""

from amaranth.hdl import Cat, Module, Signal
from amaranth.lib import data, wiring
from amaranth.lib.fifo import SyncFIFO
from amaranth.lib.wiring import In, Out

from .interfaces import Cost, Slot
from .phase import check_phase, phase_counter, strided_delay

__all__ = ["TerminalStage"]


class TerminalStage(wiring.Component):
    """A compiled terminal-cost datapath (ports ``x``, ``c``, ``p``, ``i_valid`` -> ``j``, ``o_valid``).

    Takes the slot on ``up`` in the cycles ``take_up`` is high (the phase in which the stages take
    from upstream: in the other phases the last stage's output is still recirculating), at most
    one per cycle; its cost leaves on ``o_cost`` ``latency`` cycles later (``latency + 1`` folded).
    ``ii``: the datapath's initiation interval (1: spatial). ``up_ii``: the stages' (default ``ii``);
    when smaller, ``depth`` (the slots of a stage, at least 1) sizes the FIFO in front.

    Attributes
    ----------
    up : In(:class:`~.interfaces.Slot`).   take_up : In(1).   p : In(ArrayLayout(32, n_params)).
    o_cost : Out(:class:`~.interfaces.Cost`), local rollout index and J; no back-pressure.
    lost : Out(1), a slot arrived at a full FIFO and was dropped this cycle (never, when the FIFO is
        sized as :func:`hw.rollout.assemble.assemble_array` sizes it; the array flags it, ``ERR_LOST``).
    """

    def __init__(self, datapath, latency, nx, n_params, idx_bits, ii=1, up_ii=None, depth=1):
        check_phase(datapath, ii, "terminal stage")
        self._datapath = datapath
        self.latency = latency
        self.ii = ii
        self.up_ii = ii if up_ii is None else up_ii
        if ii % self.up_ii or (ii > self.up_ii and depth < 1):
            raise ValueError(f"terminal II {ii} must be a multiple of the stages' {self.up_ii}, with a FIFO of >= 1 slot")
        self.depth = depth
        self.idx_bits = idx_bits
        super().__init__({"up": In(Slot(nx, idx_bits)), "take_up": In(1), "p": In(data.ArrayLayout(32, n_params)),
                          "o_cost": Out(Cost(idx_bits)), "lost": Out(1)})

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
        nx_bits = len(self.up.x.as_value())
        x_r = Signal(nx_bits, name="x_r", reset_less=True)
        c_r = Signal(32, name="c_r", reset_less=True)
        idx_r = Signal(self.idx_bits, name="idx_r", reset_less=True)
        valid_r = Signal(name="valid_r")
        phase = phase_counter(m, self.ii)
        slot, valid = Cat(self.up.x.as_value(), self.up.c, self.up.idx), self.up.valid & self.take_up
        if self.ii > self.up_ii:                  # a slower datapath: the slots queue
            m.submodules.queue = queue = SyncFIFO(width=len(slot), depth=self.depth)
            m.d.comb += [queue.w_data.eq(slot), queue.w_en.eq(valid),
                         queue.r_en.eq(phase == self.ii - 1), self.lost.eq(valid & ~queue.w_rdy)]
            slot, valid = queue.r_data, queue.r_rdy & (phase == self.ii - 1)
        m.d.sync += [Cat(x_r, c_r, idx_r).eq(slot), valid_r.eq(valid)]
        p_r = Signal.like(self.p, name="p_r", reset_less=True)       # the parameters, copied here
        m.d.sync += p_r.eq(self.p)
        m.d.comb += [dp.x.eq(x_r), dp.c.eq(c_r), dp.p.eq(p_r), dp.i_valid.eq(valid_r)]
        entering = phase == 0
        m.d.comb += [self.o_cost.payload.cost.eq(dp.j), self.o_cost.valid.eq(dp.o_valid),
                     self.o_cost.payload.index.eq(strided_delay(m, idx_r, entering, self.ii, self.latency, "idx"))]
        return m
