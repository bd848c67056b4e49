"""sim.runner: what the simulators are told. A multiplexer whose inputs keep their initial values
must show its value from time 0 on Icarus too (Verilator is 2-state and cannot show X)."""

from amaranth.back import verilog
from amaranth.hdl import Module, Signal
from amaranth.lib import wiring
from amaranth.lib.wiring import Out

from sim.runner import build, run_test


class HeldMux(wiring.Component):
    """y = a if sel == 0 else b, with sel, a, b registers that never change from their initial values."""

    y: Out(8)

    def elaborate(self, platform):
        m = Module()
        sel, a, b = Signal(2), Signal(8, init=0x11), Signal(8, init=0x22)
        m.d.sync += [sel.eq(sel), a.eq(a), b.eq(b)]
        with m.Switch(sel):
            with m.Case(0):
                m.d.comb += self.y.eq(a)
            with m.Default():
                m.d.comb += self.y.eq(b)
        return m


def test_icarus_evaluates_combinational_blocks_at_time_zero(tmp_path):
    source = tmp_path / "held_mux.v"
    source.write_text(verilog.convert(HeldMux(), name="held_mux"))
    runner = build("icarus", [source], "held_mux", tmp_path / "build")
    result = tmp_path / "y.txt"
    run_test(runner, "held_mux", "sim.time0_tb", tmp_path / "build", extra_env={"TIME0_RESULT": str(result)})
    assert result.read_text() == "00010001"        # 0x11; Icarus in -g2012 mode shows xxxxxxxx
