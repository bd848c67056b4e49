"""The AXI top: an AXI4-Lite register file and two AXI4-Stream ports around the rollout array.

A shell, not a rewrite: the array (:class:`hw.rollout.array.RolloutArray`, or the black box of its
emitted module) keeps its ports and host protocol; this component drives them from the bus.

Ports (AMD's names, so IP packagers infer the interfaces): ``aclk``; ``aresetn`` (active low,
synchronous); ``s_axil_*`` (AXI4-Lite slave, :mod:`hw.bus.axil`, register map
:mod:`hw.bus.regmap`); ``s_axis_u_*`` (input sequences, S beats per rollout, beat s the rollout's iteration s: K * nu
float32, word k * nu + c is channel c at step k * S + s, as the array's ``i_u``); ``m_axis_cost_*`` (64-bit beats:
rollout index in [15:0], cost float32 bits in [63:32], ``tlast`` on the batch's N-th cost); ``irq``
(level high while STATUS.DONE and CTRL.IRQ_EN are set; cleared by writing 1 to STATUS.DONE).

Input back-pressure: ``s_axis_u_tready`` is high only while idle with fewer than N * S beats taken
(and not in a cycle that writes a register to the array), so no beat is ever dropped; a beat whose
``tlast`` differs from "this is beat N * S" sets STATUS.ERR_TLAST. A new batch needs N written again.
With on-chip sampling the batch's input is one rollout's S beats (the nominal, TLAST on the last) and the sampling
registers (SEED, BATCH, SIGMA_c, U_MIN_c, U_MAX_c) write through to the array's. With on-chip
averaging so do AVG_ENABLE, AVG_MODE and AVG_TEMPERATURE; a batch started with AVG_ENABLE bit 0 set
sends H * nu + 4 result words on ``m_axis_cost`` (index k in [15:0], the word in [63:32]: u*[t][c]
at k = t * nu + c, then J_min, J_max, weight sum, finite), ``tlast`` and DONE on the last of them,
and COST_COUNT counts them.

Soft reset (CTRL.SOFT_RESET): one cycle later the array and every register of the map reset, as
on ``aresetn``; the AXI4-Lite handshakes are not reset, so the write that asked for it completes.
A stream beat in flight at that moment is abandoned (``m_axis_cost_tvalid`` falls).
"""

from amaranth.hdl import Cat, ClockDomain, Const, DomainRenamer, Module, Mux, Signal
from amaranth.lib import data, wiring
from amaranth.lib.wiring import In, Out

from .axil import DECERR, OKAY, SLVERR, AxiLiteSlave, axil_members
from .regmap import (AXIL_ADDR_BITS, CTRL_IRQ_EN, CTRL_SOFT_RESET, CTRL_START, STATUS_BUSY, STATUS_DONE,
                     STATUS_ERR_INDEX, STATUS_ERR_LOST, STATUS_ERR_START, STATUS_ERR_TLAST)

__all__ = ["AxiTop", "COST_BEAT_BITS"]

COST_BEAT_BITS = 64


class AxiTop(wiring.Component):
    """AXI4-Lite + AXI4-Stream top around a rollout array (see the module docstring).

    Parameters
    ----------
    array : the array component, or a black box with its ports; it runs in this top's reset
        domain (``aresetn`` or soft reset).
    regmap : :class:`hw.bus.regmap.RegisterMap` of the array's shape; its
        :attr:`~hw.bus.regmap.RegisterMap.layout` gives the array's own register addresses, the input
        beats and the result words.
    """

    def __init__(self, array, regmap):
        self._array, self.regmap = array, regmap
        u_bits = 32 * regmap.layout.beat_words
        members = {"aclk": In(1), "aresetn": In(1)}
        members.update({f"s_axil_{name}": member for name, member in axil_members(AXIL_ADDR_BITS).items()})
        members.update({"s_axis_u_tdata": In(u_bits), "s_axis_u_tvalid": In(1), "s_axis_u_tready": Out(1),
                        "s_axis_u_tlast": In(1),
                        "m_axis_cost_tdata": Out(COST_BEAT_BITS), "m_axis_cost_tvalid": Out(1),
                        "m_axis_cost_tready": In(1), "m_axis_cost_tlast": Out(1), "irq": Out(1)})
        super().__init__(members)

    def elaborate(self, platform):
        m = Module()
        rm, arr = self.regmap, self._array
        lay = rm.layout
        nx, n_p, nmax = lay.nx, lay.n_params, lay.max_rollouts

        # Clocks: ``sync`` (bus handshakes) resets on aresetn; ``core`` (array, registers) also on soft reset.
        soft_reset = Signal()
        m.domains.sync = sync = ClockDomain(local=True)
        m.domains.core = core = ClockDomain(local=True)
        m.d.comb += [sync.clk.eq(self.aclk), sync.rst.eq(~self.aresetn),
                     core.clk.eq(self.aclk), core.rst.eq(~self.aresetn | soft_reset)]
        m.submodules.array = DomainRenamer("core")(arr)
        m.submodules.axil = bus = AxiLiteSlave(AXIL_ADDR_BITS)
        for name, member in axil_members(AXIL_ADDR_BITS).items():           # s_axil_<name> <-> the slave's <name>
            port, inner = getattr(self, f"s_axil_{name}"), getattr(bus, name)
            m.d.comb += inner.eq(port) if member.flow == In else port.eq(inner)

        # Registers of the map (core domain).
        n = Signal(range(nmax + 1))
        u_count = Signal(range(lay.input_beats(nmax) + 1))
        cost_count = Signal(range(max(nmax, lay.result_words) + 1))
        irq_en, done, err_tlast = Signal(), Signal(), Signal()
        x0 = Signal(data.ArrayLayout(32, nx))
        p = Signal(data.ArrayLayout(32, n_p))
        n_s, n_a = lay.n_sampling, lay.n_averaging
        sampling = Signal(data.ArrayLayout(32, max(n_s, 1)))
        averaging = Signal(data.ArrayLayout(32, max(n_a, 1)))
        out_words = Mux(averaging[0][0], lay.result_words, n) if n_a else n   # beats on m_axis_cost per batch
        beats = lay.input_beats(n)                             # input beats a batch needs (n * S or S)
        busy = arr.busy

        # Writes: decode, answer, then act only on OKAY.
        word = lambda byte_addr: Cat(Const(0, 2), byte_addr[2:])       # AXI: the low address bits of a
        addr, wdata = word(bus.wr_addr), bus.wr_data                   # 32-bit access are the strobes' business
        start_ok = ~busy & (n != 0) & (u_count == beats)
        start_bit = (wdata & CTRL_START).any() & ~(wdata & CTRL_SOFT_RESET).any()    # soft reset wins
        resp = Signal(2)
        ok = Signal()
        m.d.comb += [bus.wr_resp.eq(resp), ok.eq(bus.wr_en & (resp == OKAY))]
        with m.Switch(addr):
            for reg in rm.registers:
                with m.Case(reg.offset):
                    if reg.access == "ro":
                        m.d.comb += resp.eq(SLVERR)
                    else:
                        refuse = bus.wr_strb != 0xF
                        if reg.busy_locked:
                            refuse |= busy
                        if reg.name == "N":
                            refuse |= (wdata == 0) | (wdata > nmax)
                        if reg.name == "CTRL":
                            refuse |= start_bit & ~start_ok
                        m.d.comb += resp.eq(Mux(refuse, SLVERR, OKAY))
            with m.Default():
                m.d.comb += resp.eq(DECERR)

        cfg_we = Signal()
        start = Signal()
        m.d.comb += arr.cfg_data.eq(wdata)
        with m.If(ok):
            for k in range(nx):
                with m.If(addr == rm.x0(k)):
                    m.d.core += x0[k].eq(wdata)
                    m.d.comb += [cfg_we.eq(1), arr.cfg_addr.eq(k)]
            for k in range(n_p):
                with m.If(addr == rm.params(k)):
                    m.d.core += p[k].eq(wdata)
                    m.d.comb += [cfg_we.eq(1), arr.cfg_addr.eq(lay.params_addr + k)]
            for k in range(n_s):
                with m.If(addr == rm.sampling(k)):
                    m.d.core += sampling[k].eq(wdata)
                    m.d.comb += [cfg_we.eq(1), arr.cfg_addr.eq(lay.sampling_addr + k)]
            for k in range(n_a):
                with m.If(addr == rm.averaging_reg(k)):
                    m.d.core += averaging[k].eq(wdata)
                    m.d.comb += [cfg_we.eq(1), arr.cfg_addr.eq(lay.averaging_addr + k)]
            with m.If(addr == rm["N"].offset):
                m.d.core += [n.eq(wdata), u_count.eq(0), done.eq(0), err_tlast.eq(0)]
                m.d.comb += [cfg_we.eq(1), arr.cfg_addr.eq(lay.n_addr)]
            with m.If(addr == rm["CTRL"].offset):
                m.d.core += irq_en.eq((wdata & CTRL_IRQ_EN).any())
                m.d.sync += soft_reset.eq((wdata & CTRL_SOFT_RESET).any())
                m.d.comb += start.eq(start_bit)
            with m.If(addr == rm["STATUS"].offset):
                with m.If((wdata & STATUS_DONE).any()):
                    m.d.core += done.eq(0)
                with m.If((wdata & STATUS_ERR_TLAST).any()):
                    m.d.core += err_tlast.eq(0)
        with m.If(soft_reset):
            m.d.sync += soft_reset.eq(0)
        m.d.comb += [arr.cfg_we.eq(cfg_we), arr.start.eq(start)]
        with m.If(start):
            m.d.core += cost_count.eq(0)

        # Reads.
        at = lambda mask, value: value << (mask.bit_length() - 1)           # a field at its mask's lsb
        status = (at(STATUS_BUSY, busy) | at(STATUS_DONE, done) | at(STATUS_ERR_START, arr.error[:3])
                  | at(STATUS_ERR_TLAST, err_tlast) | at(STATUS_ERR_LOST, arr.error[3])
                  | at(STATUS_ERR_INDEX, arr.error[4]))
        values = {"CTRL": irq_en << 2, "STATUS": status, "N": n, "U_COUNT": u_count, "COST_COUNT": cost_count}
        values.update({f"X0_{k}": x0[k] for k in range(nx)})
        values.update({f"PARAMS_{k}": p[k] for k in range(n_p)})
        values.update({name: sampling[k] for k, name in enumerate(rm.sampling_names)})
        values.update({name: averaging[k] for k, name in enumerate(rm.averaging_names)})
        with m.Switch(word(bus.rd_addr)):
            for reg in rm.registers:
                with m.Case(reg.offset):
                    value = reg.value if reg.value is not None else values[reg.name]
                    m.d.comb += [bus.rd_data.eq(value), bus.rd_resp.eq(OKAY)]
            with m.Default():
                m.d.comb += [bus.rd_data.eq(0), bus.rd_resp.eq(DECERR)]

        # Input stream: back-pressure instead of the array's drop-and-flag; TLAST checked.
        in_ok, open_ = Signal(), Signal()
        m.d.comb += [open_.eq(~busy & (u_count < beats) & ~cfg_we & ~start),
                     self.s_axis_u_tready.eq(open_ & arr.i_u.ready),
                     in_ok.eq(self.s_axis_u_tvalid & self.s_axis_u_tready),
                     arr.i_u.valid.eq(self.s_axis_u_tvalid & open_), arr.i_u.payload.eq(self.s_axis_u_tdata)]
        with m.If(in_ok):
            m.d.core += u_count.eq(u_count + 1)
            with m.If(self.s_axis_u_tlast != (u_count + 1 == beats)):
                m.d.core += err_tlast.eq(1)

        # Output stream: (index, cost), TLAST on the N-th cost (averaged on chip: the last result word),
        # which also raises DONE.
        out = arr.o_cost
        last = cost_count + 1 == out_words
        m.d.comb += [self.m_axis_cost_tdata.eq(Cat(out.payload.index, Const(0, 16), out.payload.cost)),
                     self.m_axis_cost_tvalid.eq(out.valid), out.ready.eq(self.m_axis_cost_tready),
                     self.m_axis_cost_tlast.eq(last)]
        with m.If(out.valid & out.ready):
            m.d.core += cost_count.eq(cost_count + 1)
            with m.If(last):
                m.d.core += done.eq(1)
        m.d.comb += self.irq.eq(done & irq_en)
        return m
