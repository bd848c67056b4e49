"""Smoke test of the ECP5 place-and-route flow (hw.synth.implement, ``mppi-accel implement``).

One real Yosys ``synth_ecp5`` + nextpnr-ecp5 run on the smallest core (a compare at latency 1: a few
seconds once YoWASP has compiled its WebAssembly modules, which the first call on a machine does for a
few minutes), then cache hits; the rest is checked without running the tools.
"""

import json

import pytest

from hw.config import ArrayConfig, Fold
from hw.fp import MAX_LATENCY
from hw.synth import ecp5
from hw.synth import implement as impl
from hw.synth.estimate import F_CAP_MHZ, T_FIXED_NS, T_LEVEL_NS, xcup_fmax_estimate
from hw.synth.nextpnr import NextpnrError, RouterWatch, failure_from_log

LATENCY = min(1, MAX_LATENCY["lt"])
JSON_KEYS = ("device", "lut4", "ff", "mult18", "alu54", "dp16kd", "lutram", "lut4_pct", "fmax_mhz", "fmax_best_mhz",
             "critical_path", "seconds", "fits", "rollout_steps_per_s")


def _no_tools(monkeypatch):
    """Make any Yosys or nextpnr start fail the test."""
    def refuse(*args, **kwargs):
        raise AssertionError("a tool was started")
    monkeypatch.setattr("hw.synth.flow.run_yosys", refuse)
    monkeypatch.setattr("hw.synth.hierarchy.run_yosys", refuse)
    monkeypatch.setattr(impl, "run_nextpnr", refuse)


def test_core_placed_routed_then_cached(tmp_path, monkeypatch, capsys):
    kw = {"op": "lt", "latency": LATENCY, "seeds": 1, "cache_dir": tmp_path / "cache", "verilog_dir": tmp_path / "v"}
    first = impl.implement("core", **kw)
    assert first["fits"] and not first["cached"] and first["device"] == "ecp5-85" and first["part"] == "LFE5U-85F"
    assert all(key in first for key in JSON_KEYS)
    assert 20 < first["lut4"] < 1000 and first["mult18"] == 0 and first["dp16kd"] == 0
    assert first["ff"] >= 1 and first["ff"] + first["ff_wrapper"] == first["yosys"]["ff"]
    assert first["ff_wrapper"] >= 64  # both operands registered by the out-of-context wrapper
    cp = first["critical_path"]
    assert cp["logic_ns"] > 0 and cp["routing_ns"] > 0
    assert abs(1000.0 / first["fmax_mhz"] - (cp["logic_ns"] + cp["routing_ns"])) < 0.05  # fmax is that path
    assert first["fmax_mhz"] == first["fmax_best_mhz"] and first["pnr_seconds"][0] > 0

    _no_tools(monkeypatch)  # the second call is served from the cache
    second = impl.implement("core", **kw)
    assert second["cached"] and {k: second[k] for k in ("lut4", "ff", "fmax_mhz", "critical_path")} == \
        {k: first[k] for k in ("lut4", "ff", "fmax_mhz", "critical_path")}

    monkeypatch.setattr(impl, "IMPLEMENT_DIR", tmp_path)  # the CLI, on the same cache: cache/ under it
    from host.cli import main
    assert main(["implement", "--core", "lt", "--latency", str(LATENCY), "--seeds", "1", "--json"]) == 0
    printed = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert printed["fmax_mhz"] == first["fmax_mhz"] and printed["cached"]

    def too_big(*args, **kwargs):  # nextpnr's own refusal becomes "fits": false with both counts
        raise NextpnrError("nextpnr-ecp5 failed", {"MULT18X18D": (292, 156), "TRELLIS_COMB": (10, 83640)})
    monkeypatch.setattr(impl, "run_nextpnr", too_big)
    refused = impl.implement("core", **{**kw, "seeds": 2})  # seed 2 is not cached
    assert not refused["fits"] and refused["fmax_mhz"] is None
    assert "MULT18X18D: needs 292, LFE5U-85F has 156" in refused["message"]
    assert refused["fit_problems"] == [{"resource": "mult18", "needed": 292, "available": 156}]
    assert all(key in refused for key in JSON_KEYS) and refused["lut4"] == first["yosys"]["lut4"]


def test_bad_input_is_named_before_any_tool(tmp_path, monkeypatch, capsys):
    _no_tools(monkeypatch)
    with pytest.raises(ValueError, match="Unknown device 'ecp5-12'"):
        impl.implement("core", device="ecp5-12", op="add", latency=1, cache_dir=tmp_path)
    top = MAX_LATENCY["add"]
    with pytest.raises(ValueError, match=f"from 0 to {top}, not {top + 1}"):
        impl.implement("core", op="add", latency=top + 1, cache_dir=tmp_path)
    with pytest.raises(ValueError, match="stage_size 4 must divide horizon 25"):
        impl.implement("stage", horizon=25, stage_size=4, cache_dir=tmp_path)
    with pytest.raises(ValueError, match="seeds must be an integer >= 1, not 0"):
        impl.implement("core", op="add", seeds=0, cache_dir=tmp_path)
    assert impl.check_request("core", "ecp5-um5g-85", 1, "mul", "max") == (ecp5.DEVICES["ecp5-um5g-85"],
                                                                           MAX_LATENCY["mul"])
    from host.cli import main
    assert main(["implement", "--core", "add", "--latency", "fast"]) == 2
    assert "'fast'" in capsys.readouterr().err
    assert main(["implement", "--unit", "pipeline", "--horizon", "25", "--stage-size", "4"]) == 2
    assert "must divide" in capsys.readouterr().err
    with pytest.raises(ValueError, match="0 'mul' units but the graph has 73"):
        impl.implement("array", fold=Fold(addsub=2, mul=0, cmp=1), cache_dir=tmp_path)
    assert main(["implement", "--unit", "array", "--fold", "addsub=1,mul=1"]) == 2
    assert "0 'cmp' units" in capsys.readouterr().err
    assert main(["implement", "--core", "add", "--fold", "addsub=1,mul=1,cmp=1"]) == 2
    assert "not both" in capsys.readouterr().err
    with pytest.raises(ValueError, match="unknown nextpnr router 'router3'"):
        impl.implement("core", op="add", router="router3", cache_dir=tmp_path)
    assert main(["implement", "--core", "add", "--router", "fast"]) == 2
    assert "unknown nextpnr router 'fast'" in capsys.readouterr().err
    with pytest.raises(ValueError, match="unknown nextpnr placer 'anneal'"):
        impl.implement("core", op="add", placer="anneal", cache_dir=tmp_path)
    assert main(["implement", "--core", "add", "--placer", "quick"]) == 2
    assert "unknown nextpnr placer 'quick'" in capsys.readouterr().err
    for seeds in ([], [1, 1], [0], [2, True]):
        with pytest.raises(ValueError, match="seed"):
            impl.implement("core", op="add", seeds=seeds, cache_dir=tmp_path)
    with pytest.raises(ValueError, match="stall limit .* not 0"):
        impl.implement("core", op="add", stall_iterations=0, cache_dir=tmp_path)
    assert main(["implement", "--core", "add", "--seed", "0"]) == 2
    assert "seed must be an integer >= 1, not 0" in capsys.readouterr().err
    assert main(["implement", "--core", "add", "--stall-iterations", "-3"]) == 2
    assert "not -3" in capsys.readouterr().err


def test_router_and_placer_choices_reach_nextpnr_and_keep_default_commands():
    from hw.synth.nextpnr import nextpnr_command
    default = nextpnr_command("x.json", "ecp5-85", 1, 250.0)
    assert "--router" not in default and "--placer" not in default     # nor in a default run's cache key
    assert nextpnr_command("x.json", "ecp5-85", 1, 250.0, router="router1", placer="heap") == default
    chosen = nextpnr_command("x.json", "ecp5-85", 1, 250.0, router="router2", placer="static")
    assert chosen[chosen.index("--router") + 1] == "router2" and chosen[chosen.index("--placer") + 1] == "static"
    assert [a for a in chosen if a not in ("--router", "router2", "--placer", "static")] == default


def test_iteration_figures_of_an_array():
    """cycles_per_batch_n<N> is checked against amaranth.sim of every kind of array in
    tests/test_array_timing.py; here: the iteration time is those cycles at fmax, a batch more
    takes longer, and there are no figures without a clock or when NMAX < N."""
    cfg = ArrayConfig(horizon=25, stage_size=25, fold=Fold(addsub=4, mul=4, cmp=1))
    figures = impl.iteration_figures(cfg, 100.0)
    cycles = figures["cycles_per_batch_n200"]
    assert figures["iteration_ms_n200"] == round(cycles / (100.0 * 1e3), 4)
    assert impl.iteration_figures(cfg, 100.0, n=199)["cycles_per_batch_n199"] < cycles
    assert figures["ii"] > 1 and impl.iteration_figures(ArrayConfig(), None)["ii"] == 1
    assert impl.iteration_figures(ArrayConfig(max_rollouts=64), 100.0)["cycles_per_batch_n200"] is None
    assert impl.iteration_figures(ArrayConfig(), None)["iteration_ms_n200"] is None


def test_fit_check_ooc_wrapper_and_log_reading():
    problems = ecp5.fit_problems({"lut4": 90_000, "ff": 10, "mult18": 292, "alu54": 0, "dp16kd": 0, "lutram": 0},
                                 "ecp5-85")
    assert problems == [("lut4", 90_000, 83_640), ("mult18", 292, 156)]
    message = ecp5.does_not_fit_message("quadrotor_rollout_dp", problems, "ecp5-85", "Yosys counts")
    assert "LUT4: needs 90,000, LFE5U-85F has 83,640" in message and "MULT18X18D: needs 292" in message
    assert ecp5.resources({"LUT4": 5, "CCU2C": 2, "TRELLIS_DPR16X4": 1, "TRELLIS_FF": 3, "PFUMX": 1})["lut4"] == 13
    text = ("module m(clk, rst, a, y, v);\n  input clk;\n  wire clk;\n  input rst;\n  input [7:0] a;\n"
            "  output [3:0] y;\n  output v;\nendmodule\n")
    wrapped = impl.ooc_wrapper(text, "m", "ooc_m")
    assert "always @(posedge clk) ooc_in_a <= a;" in wrapped and "ooc_in_rst <= rst" in wrapped
    assert "assign y = ooc_out_y;" in wrapped and ".clk(clk)" in wrapped and "ooc_in_clk" not in wrapped
    error, util = failure_from_log(["Info: Device utilisation:", "Info: \t      MULT18X18D:   292/  156   187%",
                                    "ERROR: Unable to place cell 'x', no BELs remaining to implement cell type "
                                    "'MULT18X18D'"])
    assert util == {"MULT18X18D": (292, 156)} and error.startswith("ERROR: Unable to place")


def test_xcup_clock_estimate():
    assert xcup_fmax_estimate(0) == F_CAP_MHZ
    assert xcup_fmax_estimate(15) == round(1000 / (T_FIXED_NS + 15 * T_LEVEL_NS), 1)
    assert xcup_fmax_estimate(6) > xcup_fmax_estimate(15)
    from host.commands.synth import clock_estimate
    est = clock_estimate({"logic_levels": 15, "pipelines": 2, "stages": 5}, "array")
    assert est["rollout_steps_per_cycle"] == 10 and est["rollout_steps_per_s"] == est["fmax_est_mhz"] * 1e7
    assert clock_estimate({"logic_levels": 15}, "core")["rollout_steps_per_s"] is None


def test_ooc_port_parse_is_the_components_signature():
    """The out-of-context wrapper takes its ports from a text parse of the emitted Verilog
    (:func:`hw.synth.implement.verilog_ports`); on real Amaranth output, a register file (arrays and
    structs in its signature) and a float core, the parse is the component's own signature,
    flattened as Amaranth names top-level ports (the path joined by "__"), plus clk and rst."""
    from amaranth.hdl import Value
    from amaranth.lib.wiring import In

    from hw.emit import to_verilog
    from hw.fp import make_core
    from hw.layout import HostLayout
    from hw.rollout.regfile import RegisterFile
    shape = ArrayConfig(horizon=2, stage_size=1, max_rollouts=4, model="double_integrator", sampling="onchip",
                        averaging="onchip")
    for component, name in ((RegisterFile(HostLayout.of(shape, 2, 1, 5), 2), "regs"), (make_core("add", 2), "add")):
        expected = {("input" if member.flow == In else "output", len(Value.cast(value)), "__".join(map(str, path)))
                    for path, member, value in component.signature.flatten(component)}
        parsed = impl.verilog_ports(to_verilog(component, name), name)
        assert len(parsed) == len(set(parsed)) and set(parsed) == expected | {("input", 1, "clk"), ("input", 1, "rst")}


def test_router_watch_stops_a_stalled_router2_only():
    watch = RouterWatch(stall_iterations=3)
    line = "Info:     iter={} wires=5000 overused={} overuse={} archfail=NA"
    assert watch("Info: Running main router loop...") is None
    said = [watch(line.format(i, o, 2 * o)) for i, o in enumerate([900, 400, 150, 160, 155, 150], start=1)]
    assert said[:5] == [None] * 5                   # equal to the least is no progress: stop 3 after iteration 3
    assert "150 overused wires (iteration 3)" in said[5] and "150 at iteration 6" in said[5]
    converging = RouterWatch(stall_iterations=2)
    assert all(converging(line.format(i, o, o)) is None for i, o in enumerate([10, 10, 5, 5, 1, 0, 0, 0], start=1))


FAKE_NEXTPNR = """#!{python}
import json, sys, time
args = sys.argv[1:]
if "--version" in args:
    print("fake-nextpnr 0.0"); sys.exit(0)
seed = int(args[args.index("--seed") + 1])
report = args[args.index("--report") + 1]
print("Info: Device utilisation:", file=sys.stderr)
print("Info: \t          TRELLIS_COMB:    40/83640     0%", file=sys.stderr, flush=True)
if seed in {routed}:
    util = {{"TRELLIS_COMB": {{"used": 40, "available": 83640}}}}
    json.dump({{"utilization": util, "fmax": {{"clk": {{"achieved": 100.0 + seed, "constraint": 250.0}}}},
               "critical_paths": []}}, open(report, "w"))
    sys.exit(0)
for i in range(1, 100000):                      # router2 that levels off at 131 overused wires, for ever
    print(f"Info:     iter={{i}} wires=9000 overused={{max(131, 1000 - 100 * i)}} overuse=400 archfail=NA",
          file=sys.stderr, flush=True)
    time.sleep(0.002)
"""


def test_a_seed_that_does_not_route_is_reported_in_bounded_time(tmp_path, monkeypatch, capsys):
    """A stand-in nextpnr (``MPPI_NEXTPNR_ECP5``) routes seeds 2 and 4 and stalls on the others: the
    stalled runs are stopped after the stall limit and reported with their least overused wire
    count; fmax is the median of the routed seeds alone; ``--seed N`` runs that seed only."""
    import sys
    from hw.synth import nextpnr
    fake = tmp_path / "nextpnr"
    fake.write_text(FAKE_NEXTPNR.format(python=sys.executable, routed="{2, 4}"))
    fake.chmod(0o755)
    monkeypatch.setenv("MPPI_NEXTPNR_ECP5", str(fake))
    nextpnr.nextpnr_binary.cache_clear()
    nextpnr.nextpnr_version.cache_clear()
    try:
        kw = {"op": "lt", "latency": LATENCY, "cache_dir": tmp_path / "cache", "stall_iterations": 20}
        result = impl.implement("core", seeds=[1, 2, 3, 4], **kw)
        for seed in ("1", "3"):         # 131 first at iteration 9: stopped 20 iterations later, not at 99,999
            assert "131 overused wires (iteration 9)" in result["unrouted_reasons"][seed]
            assert "131 at iteration 29" in result["unrouted_reasons"][seed]
        assert result["routed_by_seed"] == {"1": False, "2": True, "3": False, "4": True}
        assert result["routed_seeds"] == 2 and result["overused_by_seed"] == {"1": 131, "3": 131}
        assert result["fmax_by_seed"] == {"1": None, "2": 102.0, "3": None, "4": 104.0}
        assert result["fmax_mhz"] == 103.0 and result["fmax_best_mhz"] == 104.0 and result["lut4"] == 40
        monkeypatch.setattr(impl, "IMPLEMENT_DIR", tmp_path)
        from host.cli import main
        assert main(["implement", "--core", "lt", "--latency", str(LATENCY), "--seed", "3",
                     "--stall-iterations", "20", "--json"]) == 1              # cached: no seed routed
        out = capsys.readouterr().out
        printed = json.loads(out.strip().splitlines()[-1])
        assert printed["seeds"] == [3] and printed["routed_seeds"] == 0 and printed["fmax_mhz"] is None
        assert "3: not routed (131 overused wires)" in out and "no seed routed" in out
        assert main(["implement", "--core", "lt", "--latency", str(LATENCY), "--seed", "4", "--stall-iterations",
                     "20"]) == 0
        assert "routed      1 of 1 seed(s) (4: 104.0 MHz)" in capsys.readouterr().out
    finally:
        nextpnr.nextpnr_binary.cache_clear()
        nextpnr.nextpnr_version.cache_clear()
