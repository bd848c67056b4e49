"""Smoke tests of the Yosys synthesis flow (hw.synth), its CLI and the Table-I bench code.

One real Yosys run (the latency-1 ``lt`` comparison, ~10 s on the WebAssembly Yosys once YoWASP has
compiled it; the very first YoWASP call on a machine compiles for ~2.5 min), then cache hits.
"""

import importlib.util
import json
import sys
import time
from pathlib import Path

import pytest

from hw.fp import MAX_LATENCY
from hw.synth import SynthUnit, synthesize
from hw.synth.array import check_shape
from hw.synth.cells import resources
from hw.synth.cores import synth_core
from hw.synth.depth import logic_depth
from hw.synth.hierarchy import instance_counts

REPO = Path(__file__).resolve().parents[1]
KEYS = ("luts", "ffs", "dsps", "bram36", "uram", "lut_pct", "dsp_pct", "logic_levels", "rollouts_per_cycle", "mode")


def _bench():
    spec = importlib.util.spec_from_file_location("synth_table", REPO / "bench" / "synth_table.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_core_synthesis_cache_cli_and_bench(tmp_path, monkeypatch, capsys):
    cache_dir, verilog_dir = tmp_path / "cache", tmp_path / "verilog"
    first = synth_core("lt", 1, cache_dir=cache_dir, verilog_dir=verilog_dir)
    assert not first["cached"] and first["mode"] == "flat"
    assert all(key in first for key in KEYS) and first["rollouts_per_cycle"] is None
    assert 10 < first["luts"] < 500 and first["dsps"] == 0 and first["bram36"] == 0 and first["uram"] == 0
    assert first["ffs"] == 2  # latency 1: the result bit and the valid bit
    assert 1 <= first["logic_levels"] <= first["longest_path"]["cells"]
    assert 0 < first["lut_pct"] < 0.1 and first["timings_s"]["yosys"] > 0

    def no_yosys(*args, **kwargs):
        raise AssertionError("a cached unit ran Yosys")
    with monkeypatch.context() as patch:
        patch.setattr("hw.synth.flow.run_yosys", no_yosys)
        second = synth_core("lt", 1, cache_dir=cache_dir, verilog_dir=verilog_dir)
    assert second["cached"]
    assert {k: second[k] for k in KEYS} == {k: first[k] for k in KEYS}

    from host.cli import main
    monkeypatch.setattr("hw.synth.cache.DEFAULT_CACHE_DIR", cache_dir)
    monkeypatch.setattr("hw.synth.cores.CORE_VERILOG_DIR", verilog_dir)
    assert main(["synth", "--core", "lt", "--latency", "1", "--json"]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed["cached"] and printed["luts"] == first["luts"] and all(key in printed for key in KEYS)
    from hw.synth.estimate import xcup_fmax_estimate
    assert printed["fmax_est_mhz"] == xcup_fmax_estimate(first["logic_levels"]) and printed["rollout_steps_per_s"] is None

    bench = _bench()  # table and plot code, with the real core result standing in for one shape
    row = {**first, "pipelines": 1, "stages": 25, "stage_size": 1, "rollouts_per_cycle": 1.0}      # P / S
    text = "\n".join(bench.table_markdown([row], banner=bench.STAND_IN_BANNER))
    assert "12.58" in text and "STAND-IN" in text
    assert bench.sweep_plot([row], tmp_path / "sweep.png", banner=True).stat().st_size > 1000


def test_bad_values_are_named_before_any_work(tmp_path):
    with pytest.raises(ValueError, match="'foo'"):
        synth_core("foo", cache_dir=tmp_path)
    with pytest.raises(ValueError, match=f"from 0 to {MAX_LATENCY['add']}, not 99"):
        synth_core("add", 99, cache_dir=tmp_path)
    with pytest.raises(ValueError, match="pipelines must be a positive integer, not 0"):
        check_shape(0, 25, 1)
    with pytest.raises(ValueError, match="stage_size 4 must divide horizon 25"):
        check_shape(2, 25, 4)
    assert check_shape(2, 25, 5) == 5
    with pytest.raises(ValueError, match="count of m must be an integer >= 1"):
        SynthUnit((__file__,), "m", 0).check()
    with pytest.raises(FileNotFoundError, match="nowhere.v"):
        synthesize([(("nowhere.v",), "m", 1)], cache_dir=tmp_path)
    with pytest.raises(ValueError, match="mode must be one of"):
        synthesize([((__file__,), "m", 1)], mode="deep", cache_dir=tmp_path)


def test_cell_counting_rules():
    r = resources({"LUT6": 2, "INV": 1, "SRLC32E": 1, "RAM32M": 1, "FDRE": 3, "FDSE": 1, "CARRY4": 3,
                   "MUXF7": 2, "DSP48E2": 1, "RAMB36E2": 1, "RAMB18E2": 1, "URAM288": 1, "$scopeinfo": 4, "sub": 2})
    assert (r["luts"], r["lut_logic"], r["lut_memory"]) == (8, 3, 5)
    assert (r["ffs"], r["carry4"], r["carry8_equiv"], r["muxf"]) == (4, 3, 2, 2)
    assert (r["dsps"], r["bram36"], r["uram"]) == (1, 1.5, 1)
    assert r["other_cells"] == {"sub": 2} and "$scopeinfo" not in r["cells_by_type"]


def test_logic_depth_stops_at_registers():
    def lut(a, y):
        return {"type": "LUT2", "port_directions": {"I0": "input", "I1": "input", "O": "output"},
                "connections": {"I0": [a], "I1": ["0"], "O": [y]}}
    ff = {"type": "FDRE", "port_directions": {"D": "input", "Q": "output"}, "connections": {"D": [4], "Q": [5]}}
    cells = {"l1": lut(2, 3), "l2": lut(3, 4), "ff": ff, "l3": lut(5, 6), "c": {
        "type": "CARRY4", "port_directions": {"S": "input", "O": "output"}, "connections": {"S": [6], "O": [7]}}}
    d = logic_depth({"cells": cells})
    assert d["logic_levels"] == 2 and d["longest_path"] == {"cells": 2, "by_type": {"LUT2": 2}}
    assert d["combinational_loops"] == 0


def test_instance_counts_multiply_down_the_hierarchy():
    from collections import Counter
    modules = {"top": Counter(mid=2, leaf=1), "mid": Counter(leaf=3), "leaf": Counter()}
    assert instance_counts(modules, "top") == {"top": 1, "mid": 2, "leaf": 7}
    with pytest.raises(ValueError, match="'nope'"):
        instance_counts(modules, "nope")


def test_units_from_hierarchy_reads_instance_counts(tmp_path):
    from hw.synth.hierarchy import units_from_hierarchy
    (tmp_path / "leaf.v").write_text("module leaf(input clk, input a, output reg y);\n"
                                     "  always @(posedge clk) y <= ~a;\nendmodule\n")
    (tmp_path / "top.v").write_text("module top(input clk, input a, output y, z);\n  wire t;\n"
                                    "  leaf l0(.clk(clk), .a(a), .y(t));\n  leaf l1(.clk(clk), .a(t), .y(y));\n"
                                    "  leaf l2(.clk(clk), .a(a), .y(z));\nendmodule\n")
    units = units_from_hierarchy([tmp_path / "leaf.v", tmp_path / "top.v"], "top")
    assert [(u.module, u.count, u.blackbox) for u in units] == [("top", 1, ("leaf",)), ("leaf", 3, ())]
    assert units[1].files == (tmp_path / "leaf.v",)


def test_yosys_assertion_retries_with_a_workaround_cached_under_its_own_key(tmp_path, monkeypatch):
    """The ABC9 ``count_id(wire->name) == 0`` bug: the plain script fails, ``rename -unescape`` runs (faked Yosys)."""
    import hw.synth.flow as flow
    from hw.synth.flow import WORKAROUNDS, synth_script
    plain = synth_script(["a.v"], "m", ("b",), False)
    assert "rename" not in plain and "abc9" not in plain
    unescape = synth_script(["a.v"], "m", ("b",), False, "unescape")
    assert unescape == plain.replace("blackbox b\n", "blackbox b\nrename -unescape\n")
    abc = synth_script(["a.v"], "m", (), True, "abc")
    assert "-run :map_luts\n" in abc and "\nabc -luts 2:2,3,6:5,10,20\n" in abc and "-run finalize:\n" in abc
    assert WORKAROUNDS[0] == "unescape"

    (tmp_path / "m.v").write_text("module m(input a, output y);\n  assign y = a;\nendmodule\n")
    scripts = []

    def fake_yosys(script, workdir, log_name="yosys.log"):
        scripts.append(script)
        if "rename -unescape" not in script:
            raise RuntimeError("Yosys failed (exit 1) in x:\n[00003.7] ERROR: Assert `count_id(wire->name) == 0' "
                               "failed in kernel/rtlil.cc:2872.")
        cells = {"l": {"type": "LUT2", "port_directions": {"O": "output"}, "connections": {"O": [2]}}}
        (Path(workdir) / "netlist.json").write_text(json.dumps({"modules": {"m": {"cells": cells}}}))
        return ["[00000.1] 1. Executing SYNTH_XILINX pass."], 0.5

    monkeypatch.setattr(flow, "run_yosys", fake_yosys)
    unit = SynthUnit((tmp_path / "m.v",), "m", 3)
    r = synthesize([unit], mode="per-module", cache_dir=tmp_path / "cache")
    assert len(scripts) == 2 and r["luts"] == 3 and r["workarounds"] == {"m": "unescape"}
    assert r["units"][0]["workaround"] == "unescape" and not r["cached"]
    again = synthesize([unit], mode="per-module", cache_dir=tmp_path / "cache")
    assert len(scripts) == 2 and again["cached"] and again["workarounds"] == {"m": "unescape"}

    def other_error(script, workdir, log_name="yosys.log"):
        raise RuntimeError("Yosys failed (exit 1) in x:\nERROR: syntax error")
    monkeypatch.setattr(flow, "run_yosys", other_error)
    with pytest.raises(RuntimeError, match="syntax error"):  # not a Yosys bug: no retry, no cache entry
        synthesize([unit], mode="per-module", cache_dir=tmp_path / "other")


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="death with the parent is Linux's PR_SET_PDEATHSIG")
def test_tool_dies_with_a_killed_caller(tmp_path):
    """A tool run by :func:`run_bounded` does not outlive the Python that runs it: killed, that Python
    never reaches its timeout, and an orphaned Yosys or nextpnr would run on unbounded in time."""
    import os
    import signal
    import subprocess
    marker = tmp_path / "started"
    child = f"import pathlib, time; pathlib.Path({str(marker)!r}).write_text(str(__import__('os').getpid())); time.sleep(60)"
    caller = subprocess.Popen([sys.executable, "-c", "import sys; from hw.synth.yosys import run_bounded; "
                               f"run_bounded([sys.executable, '-c', {child!r}], '.', 'sleeper', 120)"],
                              cwd=Path(__file__).parent.parent)
    deadline = time.monotonic() + 30
    while not marker.exists() or not marker.read_text():
        assert time.monotonic() < deadline and caller.poll() is None, "the tool never started"
        time.sleep(0.05)
    pid = int(marker.read_text())
    caller.send_signal(signal.SIGKILL)
    caller.wait()
    deadline = time.monotonic() + 10
    while True:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            break                                    # gone with its caller
        with open(f"/proc/{pid}/stat") as stat:      # a zombie awaiting init's reaping counts as gone
            if stat.read().split(") ")[1].startswith("Z"):
                break
        assert time.monotonic() < deadline, f"tool {pid} outlived its killed caller"
        time.sleep(0.05)


def test_zero_memory_init_dropped_for_yosys_only():
    """An all-zero memory's ``initial`` block is dropped (block RAM holds zeros anyway); a memory with
    any other word, and everything else, is kept."""
    from amaranth.back import verilog
    from amaranth.hdl import Module
    from amaranth.lib.memory import Memory
    from hw.synth.flow import drop_zero_memory_init
    m = Module()
    m.submodules.zeros = zeros = Memory(shape=2, depth=64, init=[])
    m.submodules.table = table = Memory(shape=8, depth=4, init=[0, 0, 7, 0])
    ports = []
    for mem in (zeros, table):
        read = mem.read_port(domain="sync")
        ports += [read.addr, read.data]
    write = zeros.write_port()
    ports += [write.addr, write.data, write.en]
    text = verilog.convert(m, ports=ports, name="t")
    assert text.count("initial begin") == 2
    kept = drop_zero_memory_init(text)
    assert kept.count("initial begin") == 1 and "= 8'h07;" in kept and "zeros[63] = 2'h0;" not in kept
    assert "zeros[63] = 2'h0;" in text
    import difflib
    removed = [line[1:].strip() for line in difflib.ndiff(text.splitlines(), kept.splitlines()) if line[:2] in ("- ", "+ ")]
    assert removed == ["initial begin", *(f"zeros[{k}] = 2'h0;" for k in range(64)), "end"]


def test_zero_memory_init_dropped_from_real_output():
    """:func:`hw.synth.flow.drop_zero_memory_init` rewrites Amaranth's Verilog as Yosys writes it: on a
    real memory's output the zero ``initial`` block goes and nothing else changes; a memory with a
    non-zero word keeps its block. A change in the emitted form fails here."""
    from amaranth.hdl import Module
    from amaranth.lib import wiring
    from amaranth.lib.memory import Memory
    from amaranth.lib.wiring import In, Out

    from hw.emit import to_verilog
    from hw.synth.flow import drop_zero_memory_init

    class Table(wiring.Component):
        addr: In(4)
        data: Out(8)

        def __init__(self, init):
            self._init = init
            super().__init__()

        def elaborate(self, platform):
            m = Module()
            m.submodules.mem = mem = Memory(shape=8, depth=16, init=self._init)
            read, write = mem.read_port(), mem.write_port()
            m.d.comb += [read.addr.eq(self.addr), self.data.eq(read.data), write.addr.eq(self.addr),
                         write.data.eq(self.addr), write.en.eq(1)]
            return m

    zero = to_verilog(Table([]), "table")
    dropped = drop_zero_memory_init(zero)
    lines = zero.splitlines()
    first = lines.index("  initial begin")
    block = lines[first:first + 18]                     # initial begin, the 16 words, end
    assert block[-1] == "  end" and all(line.strip() == f"mem[{k}] = 8'h00;" for k, line in enumerate(block[1:-1]))
    assert dropped.splitlines() == lines[:first] + lines[first + 18:]
    ones = to_verilog(Table([1] * 16), "table")
    assert drop_zero_memory_init(ones) == ones and "initial" in ones
