"""The array's register file: x0, the cost parameters p and the batch size N, written by the host.

Address map of ``cfg_addr`` (8 bits; one float32 or integer word per address):

=====================  =============================================
``0 .. nx-1``          x0[k], the initial state (float32 bits)
``nx .. nx+np-1``      p[k], the cost parameters (float32 bits)
``nx+np`` (``n_addr``) N, the batch size (unsigned integer)
``n_addr+1 ..``        on-chip sampling only (``n_sampling`` words): seed, batch (uint32), sigma[c],
                       u_min[c], u_max[c] (float32 bits), see :func:`hw.kernel.sampling.sampling_register_names`
then                   on-chip averaging only (``n_averaging`` = 3 words, right after the sampling
                       words): AVG_ENABLE (bit 0: 1 = this batch is averaged on chip, u* comes out
                       instead of the costs), AVG_MODE (float32 :data:`hw.mppi.weights.MODE_NORMALIZED`
                       or ``MODE_LAMBDA``), AVG_TEMPERATURE (float32 h or lambda); see :mod:`.array`
=====================  =============================================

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

__all__ = ["RegisterFile", "CFG_ADDR_BITS", "check_address_bits"]

#: Width of the native cfg_addr port (word addresses of the register file; AXI has its own, hw.bus.regmap).
CFG_ADDR_BITS = 8


def check_address_bits(nx, n_params, n_sampling=0, n_averaging=0):
    """Raise ``ValueError`` if the nx + n_params + 1 (+ n_sampling + n_averaging) registers do not fit ``cfg_addr``."""
    registers = nx + n_params + 1 + n_sampling + n_averaging
    if registers > 2 ** CFG_ADDR_BITS:
        extra = f", sampling: {n_sampling}" if n_sampling else ""
        extra += f", averaging: {n_averaging}" if n_averaging else ""
        raise ValueError(f"{registers} registers (x0: {nx}, p: {n_params}, N: 1{extra}) do not fit the "
                         f"{CFG_ADDR_BITS}-bit cfg_addr, which addresses {2 ** CFG_ADDR_BITS}")


class RegisterFile(wiring.Component):
    """x0, p and N behind the host's write port.

    Parameters
    ----------
    nx, n_params : register counts of x0 and p.
    max_rollouts : NMAX, the largest N accepted.
    settle_cycles : int, cycles ``settled`` stays low after a write of p.
    n_sampling : int, sampling words after N (0: host sampling, no such registers).
    n_averaging : int, averaging words after the sampling words (0: host averaging, no such registers).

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
    n_addr : int, the address of N.
    """

    def __init__(self, nx, n_params, max_rollouts, settle_cycles=0, n_sampling=0, n_averaging=0):
        check_address_bits(nx, n_params, n_sampling, n_averaging)
        if isinstance(settle_cycles, bool) or not isinstance(settle_cycles, int) or settle_cycles < 0:
            raise ValueError(f"settle_cycles must be a non-negative integer, not {settle_cycles!r}")
        self.nx, self.n_params, self.max_rollouts = nx, n_params, max_rollouts
        self.settle_cycles = settle_cycles
        self.n_addr = nx + n_params
        self.n_sampling = n_sampling
        self.n_averaging = n_averaging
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
        write = Signal()
        m.d.comb += [write.eq(self.cfg_we & ~self.lock), self.refused.eq(self.cfg_we & self.lock),
                     self.announce.eq(write & (self.cfg_addr == self.n_addr))]
        p_write = Signal()
        # An if-chain rather than a Switch: Yosys writes a Switch as a casez without a default,
        # which Verilator flags (CASEINCOMPLETE); unmapped addresses change nothing either way.
        with m.If(write):
            for k in range(self.nx):
                with m.If(self.cfg_addr == k):
                    m.d.sync += self.params.x0[k].eq(self.cfg_data)
            for k in range(self.n_params):
                with m.If(self.cfg_addr == self.nx + k):
                    m.d.sync += self.params.p[k].eq(self.cfg_data)
                    m.d.comb += p_write.eq(1)
            for k in range(self.n_sampling):
                with m.If(self.cfg_addr == self.n_addr + 1 + k):
                    m.d.sync += self.sampling[k].eq(self.cfg_data)
                    m.d.comb += p_write.eq(1)
            for k in range(self.n_averaging):
                with m.If(self.cfg_addr == self.n_addr + 1 + self.n_sampling + k):
                    m.d.sync += self.averaging[k].eq(self.cfg_data)
            with m.If(self.cfg_addr == self.n_addr):
                ok = (self.cfg_data >= 1) & (self.cfg_data <= self.max_rollouts)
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
