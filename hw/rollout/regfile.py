"""The array's register file: x0, the cost parameters p, N and (on chip) the sampling and averaging
words, written by the host at the word addresses of :class:`hw.layout.HostLayout` (its docstring
has the map; ``cfg_addr`` is :data:`hw.layout.CFG_ADDR_BITS` wide).

Other addresses are ignored. A write lands on the clock edge; while ``lock`` is high (the array is
busy) every write is ignored and reported on ``refused``. Writing N announces a batch
(``announce``); a value outside 1 .. NMAX (all 32 bits compared) is stored as N = 0, "no batch",
which the array refuses to start.

Settling: values computed from parameters alone (:attr:`hw.dataflow.Datapath.static_settle_cycles`)
need ``settle_cycles`` cycles to pass through their float cores after p changes. ``settled`` is low
from a write of p (or of a sampling word) until ``settle_cycles`` cycles later (and for that long
after reset).
"""

from amaranth.hdl import Module, Mux, Signal
from amaranth.lib import data, wiring
from amaranth.lib.wiring import In, Out

from .interfaces import Params
from hw.layout import CFG_ADDR_BITS

__all__ = ["RegisterFile"]


class RegisterFile(wiring.Component):
    """x0, p and N behind the host's write port.

    Parameters
    ----------
    layout : :class:`hw.layout.HostLayout`, the addresses and counts of the words.
    settle_cycles : int, cycles ``settled`` stays low after a write of p.

    Attributes
    ----------
    cfg_we, cfg_addr, cfg_data : In, the host's write port.   lock : In(1), ignore writes.
    params : Out(:class:`~.interfaces.Params`), x0 and p.
    n : Out(range(NMAX + 1)), the announced N (0: none, or an invalid one).
    announce : Out(1), N is written this cycle (takes effect at the edge).
    refused : Out(1), a write is ignored this cycle because of ``lock``.
    settled : Out(1), p has been stable for ``settle_cycles`` cycles.
    sampling : Out(ArrayLayout(32, n_sampling)), the sampling words (only when ``n_sampling`` > 0).
    averaging : Out(ArrayLayout(32, n_averaging)), the averaging words (only when ``n_averaging`` > 0;
        writing them does not unsettle the parameters: the averaging unit waits for its own).
    """

    def __init__(self, layout, settle_cycles=0):
        if isinstance(settle_cycles, bool) or not isinstance(settle_cycles, int) or settle_cycles < 0:
            raise ValueError(f"settle_cycles must be a non-negative integer, not {settle_cycles!r}")
        self.layout = layout
        self.settle_cycles = settle_cycles
        nx, n_params, max_rollouts = layout.nx, layout.n_params, layout.max_rollouts
        n_sampling, n_averaging = layout.n_sampling, layout.n_averaging
        members = {
            "cfg_we": In(1), "cfg_addr": In(CFG_ADDR_BITS), "cfg_data": In(32), "lock": In(1),
            "params": Out(Params(nx, n_params)), "n": Out(range(max_rollouts + 1)),
            "announce": Out(1), "refused": Out(1), "settled": Out(1),
        }
        if n_sampling:
            members["sampling"] = Out(data.ArrayLayout(32, n_sampling))
        if n_averaging:
            members["averaging"] = Out(data.ArrayLayout(32, n_averaging))
        super().__init__(members)

    def elaborate(self, platform):
        m = Module()
        lay = self.layout
        write = Signal()
        m.d.comb += [write.eq(self.cfg_we & ~self.lock), self.refused.eq(self.cfg_we & self.lock),
                     self.announce.eq(write & (self.cfg_addr == lay.n_addr))]
        p_write = Signal()
        # An if-chain rather than a Switch: Yosys writes a Switch as a casez without a default,
        # which Verilator flags (CASEINCOMPLETE); unmapped addresses change nothing either way.
        with m.If(write):
            for k in range(lay.nx):
                with m.If(self.cfg_addr == k):
                    m.d.sync += self.params.x0[k].eq(self.cfg_data)
            for k in range(lay.n_params):
                with m.If(self.cfg_addr == lay.params_addr + k):
                    m.d.sync += self.params.p[k].eq(self.cfg_data)
                    m.d.comb += p_write.eq(1)
            for k in range(lay.n_sampling):
                with m.If(self.cfg_addr == lay.sampling_addr + k):
                    m.d.sync += self.sampling[k].eq(self.cfg_data)
                    m.d.comb += p_write.eq(1)
            for k in range(lay.n_averaging):
                with m.If(self.cfg_addr == lay.averaging_addr + k):
                    m.d.sync += self.averaging[k].eq(self.cfg_data)
            with m.If(self.cfg_addr == lay.n_addr):
                ok = (self.cfg_data >= 1) & (self.cfg_data <= lay.max_rollouts)
                m.d.sync += self.n.eq(Mux(ok, self.cfg_data, 0))

        if self.settle_cycles == 0:
            m.d.comb += self.settled.eq(1)
        else:
            wait = Signal(range(self.settle_cycles + 1), init=self.settle_cycles)
            with m.If(p_write):
                m.d.sync += wait.eq(self.settle_cycles)
            with m.Elif(wait != 0):
                m.d.sync += wait.eq(wait - 1)
            m.d.comb += self.settled.eq(wait == 0)
        return m
