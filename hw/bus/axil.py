"""AXI4-Lite slave handshakes, turned into one-cycle register accesses for a register file.

Write: the address (AW) and data (W) channels are taken independently, each into a one-entry
holding register (``awready`` / ``wready`` high while it is empty). When both are held and no
response is pending, one cycle of ``wr_en`` presents (addr, data, strb); the register file answers
``wr_resp`` combinationally in that same cycle, and the response waits on B until ``bready``.
Read: ``arready`` is high while no read response is pending; the cycle AR transfers, ``rd_en``
presents ``araddr`` and the register file's combinational ``rd_data`` / ``rd_resp`` are registered
onto R until ``rready``.

Latency: a write completes (``bvalid``) 2 cycles after its last channel transfers, a read
(``rvalid``) 1 cycle after AR. One access of each kind is in flight at a time. ``AWPROT`` /
``ARPROT`` are not ports: the accelerator treats every access alike.
"""

from amaranth.hdl import Module, Signal
from amaranth.lib import wiring
from amaranth.lib.wiring import In, Out

__all__ = ["AxiLiteSlave", "axil_members", "OKAY", "SLVERR", "DECERR"]

OKAY, SLVERR, DECERR = 0b00, 0b10, 0b11


def axil_members(addr_bits):
    """AXI4-Lite slave ports (AMD names without prefix), as seen from the slave: name -> member."""
    return {"awaddr": In(addr_bits), "awvalid": In(1), "awready": Out(1),
            "wdata": In(32), "wstrb": In(4), "wvalid": In(1), "wready": Out(1),
            "bresp": Out(2), "bvalid": Out(1), "bready": In(1),
            "araddr": In(addr_bits), "arvalid": In(1), "arready": Out(1),
            "rdata": Out(32), "rresp": Out(2), "rvalid": Out(1), "rready": In(1)}


class AxiLiteSlave(wiring.Component):
    """AXI4-Lite slave front end (see the module docstring for the timing).

    Parameters
    ----------
    addr_bits : width of AWADDR / ARADDR (byte addresses).

    Register-file side: ``wr_en``, ``wr_addr``, ``wr_data``, ``wr_strb`` out and ``wr_resp`` in;
    ``rd_en``, ``rd_addr`` out and ``rd_data``, ``rd_resp`` in.
    """

    def __init__(self, addr_bits):
        self.addr_bits = addr_bits
        super().__init__({**axil_members(addr_bits),
                          "wr_en": Out(1), "wr_addr": Out(addr_bits), "wr_data": Out(32), "wr_strb": Out(4),
                          "wr_resp": In(2),
                          "rd_en": Out(1), "rd_addr": Out(addr_bits), "rd_data": In(32), "rd_resp": In(2)})

    def elaborate(self, platform):
        m = Module()
        aw_full, w_full = Signal(), Signal()
        m.d.comb += [self.awready.eq(~aw_full), self.wready.eq(~w_full)]
        with m.If(self.awvalid & ~aw_full):
            m.d.sync += [aw_full.eq(1), self.wr_addr.eq(self.awaddr)]
        with m.If(self.wvalid & ~w_full):
            m.d.sync += [w_full.eq(1), self.wr_data.eq(self.wdata), self.wr_strb.eq(self.wstrb)]
        m.d.comb += self.wr_en.eq(aw_full & w_full & ~self.bvalid)
        with m.If(self.wr_en):
            m.d.sync += [aw_full.eq(0), w_full.eq(0), self.bvalid.eq(1), self.bresp.eq(self.wr_resp)]
        with m.If(self.bvalid & self.bready):
            m.d.sync += self.bvalid.eq(0)

        m.d.comb += [self.arready.eq(~self.rvalid), self.rd_addr.eq(self.araddr),
                     self.rd_en.eq(self.arvalid & ~self.rvalid)]
        with m.If(self.rd_en):
            m.d.sync += [self.rvalid.eq(1), self.rdata.eq(self.rd_data), self.rresp.eq(self.rd_resp)]
        with m.If(self.rvalid & self.rready):
            m.d.sync += self.rvalid.eq(0)
        return m
