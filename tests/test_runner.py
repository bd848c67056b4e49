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


def test_verilator_builds_without_public_flat_rw(tmp_path, monkeypatch):
    """sim.runner's Verilator runner overrides cocotb's private ``_build_command`` to drop
    ``--public-flat-rw`` (every internal signal VPI-visible: a model about 6x slower) and makes only the
    top's ports public through a control file, and appends the -O0 make variables to the last command.
    This pins the upstream behaviour it relies on: cocotb's command has the flag (else the override is
    obsolete), the override's has not, the last command is make on Vtop.mk, and both run through
    ``_execute``; a cocotb release that changes any of these fails here, not in a slow simulation."""
    from cocotb_tools.runner import Verilator

    import sim.runner as runner_module
    source = tmp_path / "held_mux.v"
    source.write_text(verilog.convert(HeldMux(), name="held_mux"))
    seen = {}

    def record(self, cmds, cwd):
        seen[type(self)] = cmds
    monkeypatch.setattr(Verilator, "_execute", record)
    build("verilator", [source], "held_mux", tmp_path / "lean")
    upstream = Verilator()
    upstream.build(sources=[source], hdl_toplevel="held_mux", build_dir=tmp_path / "upstream")
    lean, cocotb = seen[runner_module._LeanVerilator][0], seen[Verilator][0]
    assert "--public-flat-rw" in cocotb and "--vpi" in cocotb
    assert "--public-flat-rw" not in lean and "--vpi" in lean
    make, upstream_make = seen[runner_module._LeanVerilator][-1], seen[Verilator][-1]
    assert make[0] == upstream_make[0] == "make" and "Vtop.mk" in upstream_make
    named = lambda cmd, folder: [arg.replace(str(tmp_path / folder), "BUILD") for arg in cmd]
    assert named(make, "lean") == named(upstream_make, "upstream") + list(runner_module.COCOTB_MAKE_VARIABLES)
    control = str(tmp_path / "lean" / "public_top.vlt")
    assert control in lean and 'public_flat_rw -module "held_mux"' in (tmp_path / "lean" / "public_top.vlt").read_text()
