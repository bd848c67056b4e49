"""The folding compiler: modulo schedule, bad budgets, and folded datapaths bit-exact against the golden model."""

import dataclasses

import numpy as np
import pytest

from hw.dataflow import FoldedDatapath, check_budget, ii_bound, modulo_schedule, trace, where
from hw.dataflow.modulo import KIND_OF
from hw.fp import DEFAULT_LATENCY, assert_no_flush_to_zero
from hw.kernel import DoubleIntegrator, Quadrotor, rollout_stage_fn, terminal_stage_fn, trace_stages
from hw.kernel.golden import eval_stage

from sim.stage_check import stage_mismatches

from datapath_sim import simulate_datapath

assert_no_flush_to_zero()

MODELS = {"quadrotor": Quadrotor(), "double_integrator": DoubleIntegrator()}
BUDGETS = [(1, 1, 1), (2, 2, 1), (4, 4, 1), (8, 8, 2), (16, 16, 2)]


def budget(t):
    return dict(zip(("addsub", "mul", "cmp"), t))


def stage(model_name, name):
    model = MODELS[model_name]
    graph = trace_stages(model)[0 if name == "rollout" else 1]
    return model, graph, rollout_stage_fn(model) if name == "rollout" else terminal_stage_fn(model)


# -- schedule --------------------------------------------------------------------------------------

@pytest.mark.parametrize("units", BUDGETS)
@pytest.mark.parametrize("name", ["rollout", "terminal"])
@pytest.mark.parametrize("model_name", list(MODELS))
def test_schedule_reaches_bound_and_is_legal(model_name, name, units):
    """II equals the resource bound; no unit issues twice on a phase; every operand is ready in time."""
    _, graph, _ = stage(model_name, name)
    s = modulo_schedule(graph, budget(units), DEFAULT_LATENCY)
    counts = {}
    for node in graph.nodes:
        if node.op in KIND_OF:
            counts[KIND_OF[node.op]] = counts.get(KIND_OF[node.op], 0) + 1
    assert s.ii == max(-(-n // budget(units)[k]) for k, n in counts.items()) == ii_bound(graph, budget(units))
    slots = [(s.unit[i], s.issue[i] % s.ii) for i in range(len(graph.nodes)) if s.unit[i] is not None]
    assert len(slots) == len(set(slots)) == sum(counts.values())
    for node in graph.nodes:
        at = s.issue[node.index]
        for a in node.args:
            assert s.ready[a] is None or at is None or s.ready[a] <= at
        if node.op in KIND_OF:
            assert s.ready[node.index] == s.issue[node.index] + DEFAULT_LATENCY[node.op]
    assert s.interleave == -(-s.latency // s.ii)


def _links(graph, s):
    """(producer, reading unit) pairs of a schedule: a unit's result or a non-static node, read by a unit."""
    return {(s.unit[a] or a, s.unit[n.index]) for n in graph.nodes if s.unit[n.index] is not None
            for a in n.args if s.ready[a] is not None}


@pytest.mark.parametrize("units", [(2, 2, 1), (5, 5, 1), (8, 8, 2)])
@pytest.mark.parametrize("name", ["rollout", "terminal"])
def test_binding_by_affinity(name, units):
    """Fewer producer -> unit connections than the same issue cycles with each op on the lowest free
    unit of its row."""
    _, graph, _ = stage("quadrotor", name)
    s = modulo_schedule(graph, budget(units), DEFAULT_LATENCY)
    rows, lowest = {}, []
    for node in graph.nodes:
        if s.unit[node.index] is None:
            lowest.append(None)
            continue
        kind = s.unit[node.index][0]
        taken = rows.setdefault((kind, s.issue[node.index] % s.ii), set())
        column = min(set(range(budget(units)[kind])) - taken)
        taken.add(column)
        lowest.append((kind, column))
    ours, theirs = len(_links(graph, s)), len(_links(graph, dataclasses.replace(s, unit=tuple(lowest))))
    assert ours < theirs if name == "rollout" else ours <= theirs     # greedy: no better on some terminals


@pytest.mark.parametrize("units", [(1, 1, 1), (5, 5, 1)])
def test_storage_is_per_reader(units):
    """Every unit reads stored values only from chains of its own, enabled by its own phase, and a
    chain is as long as its reader's latest read needs (counted here from the schedule alone)."""
    _, graph, _ = stage("quadrotor", "rollout")
    dp = FoldedDatapath(graph, budget(units), DEFAULT_LATENCY)
    s = dp.schedule
    expected = {}
    for node in graph.nodes:
        if s.unit[node.index] is not None:
            for a in node.args:
                late = s.issue[node.index] - (s.ready[a] if s.ready[a] is not None else s.issue[node.index])
                if late > 0:
                    key = (a, s.unit[node.index])
                    expected[key] = max(expected.get(key, 0), -(-late // s.ii))
    assert {k: d for k, d in dp.chains.items() if k[1] != "out" and k[1][0] != "logic"} == expected
    for (kind, u, _), (sources, _) in dp.operand_ports.items():
        for key, j in sources:
            assert j < 0 or (key[1] == (kind, u) and dp.chain_owners[key] == (kind, u) and j < dp.chains[key])


def _rtlil_cells(text):
    """The cells of an RTLIL text: a list of (type, {port: connection text})."""
    import re
    cells = []
    for body in re.findall(r"\n\s*cell (\S+) \S+\n(.*?)\n\s*end\n", text, re.S):
        kind, lines = body
        cells.append((kind, dict(re.findall(r"connect \\(\w+) (.*)", lines))))
    return cells


def test_multiplexer_lanes_have_their_own_enables():
    """Each 32-bit operand multiplexer is MUX_LANES lanes of 8 bits: the gates of a lane are enabled
    by registers of that lane only, and each unit has a phase ring per lane to load them from
    (distinct inputs, so Yosys, which merges registers of equal inputs, keeps them apart: the
    (5, 5, 1) array's synth_ecp5 netlist keeps 1,166 nets of lane 3)."""
    import re
    from amaranth.back import rtlil
    from hw.dataflow.fold import MUX_LANES
    graph = trace_stages(MODELS["double_integrator"])[0]
    dp = FoldedDatapath(graph, {"addsub": 2, "mul": 2, "cmp": 0}, DEFAULT_LATENCY)
    text = rtlil.convert(dp, name="dut")
    cells = _rtlil_cells(text)
    enable = re.compile(r"^\{ (\\(\w+)_en(\d+)(?:_l(\d))? \[0\] ?)+\}$")
    gated = 0
    for kind, conn in cells:                 # every gate of a multiplexer: one lane's bits, its enable
        m = enable.match(conn.get("B", ""))
        if kind == "$and" and m:
            lane = int(m.group(4) or 0)
            assert conn["B"].count("[0]") == 32 // MUX_LANES, conn
            if not re.match(r"^8'[01]{8}$", conn["A"]):           # a constant's byte, else a word's
                hi, lo = map(int, re.search(r"\[(\d+):(\d+)\]$", conn["A"]).groups())
                assert (hi - lo + 1, lo % 32) == (32 // MUX_LANES, 8 * lane), (conn["A"], lane)
            gated += 1
    muxes = {(kind, u, k): len(srcs) for (kind, u, k), (srcs, _) in dp.operand_ports.items() if len(srcs) > 1}
    assert gated == MUX_LANES * sum(muxes.values()) and MUX_LANES == 4
    for kind, u in {(kind, u) for kind, u, _ in muxes}:      # a phase ring per unit and lane
        for lane in range(MUX_LANES):
            ring = f"{kind}{u}_phase" + (f"_l{lane}" if lane else "")
            assert re.search(rf"wire width {dp.ii} (init \d+ )?\\{ring}\n", text), ring
    assert dp.select_bits == MUX_LANES * sum(muxes.values()) + dp.ii * dp.units_used["addsub"]


def _register_rings(text, module):
    """For each register (``$dff``) of ``module`` in an RTLIL text: its output wire's name -> the
    phase-ring wires (``*phase*``) its input is computed from, through logic, not through registers."""
    import re
    body = re.search(rf"\nmodule \\{module}\n(.*?)\nend\n", text, re.S).group(1)
    names = lambda expr: set(re.findall(r"(\\\w+|\$\d+)", expr))
    sources, dffs = {}, {}                      # net -> nets it is computed from; register Q -> D
    for kind, lines in re.findall(r"\n\s*cell (\S+) \S+\n(.*?)\n\s*end\n", body, re.S):
        conn = dict(re.findall(r"connect \\(\w+) (.*)", lines))
        if kind == "$dff":
            dffs.update({q: conn["D"] for q in names(conn["Q"])})
        else:
            ins = set().union(*(names(v) for k, v in conn.items() if k not in ("Y", "Q")))
            for y in names(conn.get("Y", "")):
                sources.setdefault(y, set()).update(ins)
    for proc in re.findall(r"\n\s*process \S+\n(.*?)\n\s*end\n(?=\s*(?:attribute|cell|process|wire|connect|$))", body, re.S):
        conds = set().union(*(names(c) for c in re.findall(r"switch (.*)", proc)), set())
        for lhs, rhs in re.findall(r"assign (\S+(?: \[[\d:]+\])?) (.*)", proc):
            for y in names(lhs):
                sources.setdefault(y, set()).update(names(rhs) | conds)
    for lhs, rhs in re.findall(r"\n  connect (\S+(?: \[[\d:]+\])?) (.*)", body):
        for y in names(lhs):
            sources.setdefault(y, set()).update(names(rhs))

    def rings(expr):
        seen, todo, found = set(), list(names(expr)), set()
        while todo:
            net = todo.pop()
            if net in seen:
                continue
            seen.add(net)
            if "phase" in net:
                found.add(net.lstrip("\\"))
            elif net not in dffs:                 # stop at registers
                todo += sources.get(net, ())
        return found
    return {q.lstrip("\\"): rings(d) for q, d in dffs.items()}


def test_storage_enables_have_a_ring_of_their_own():
    """A storage chain's write enable is loaded from its owner's storage ring (``<unit>_phase_w``)
    alone, and a multiplexer's enables from the lane rings alone: no enable register of one can
    equal one of the other (Yosys merges registers of equal inputs), so a multiplexer's lane-0
    enable never drives a chain's clock enables (in the (4, 4, 1) quadrotor, up to 754 loads)."""
    from amaranth.back import rtlil
    graph = trace_stages(MODELS["double_integrator"])[0]
    dp = FoldedDatapath(graph, {"addsub": 2, "mul": 2, "cmp": 0}, DEFAULT_LATENCY)
    rings = _register_rings(rtlil.convert(dp, name="dut"), "dut")
    writes = {q: r for q, r in rings.items() if q.endswith("_we")}
    enables = {q: r for q, r in rings.items() if "_en" in q and not q.endswith("_we")}
    assert len(writes) > 10 and len(enables) > 10
    for q, found in writes.items():
        assert len(found) == 1 and next(iter(found)).endswith("_phase_w"), (q, found)
    for q, found in enables.items():
        assert found and not any(r.endswith("_phase_w") for r in found), (q, found)


# -- bad budgets -----------------------------------------------------------------------------------

@pytest.mark.parametrize("bad, message", [
    ({"addsub": 1, "mul": 0, "cmp": 1}, "0 'mul' units but the graph has 73"),
    ({"addsub": 1, "mul": 1}, "0 'cmp' units but the graph has 6"),
    ({"addsub": -1, "mul": 1, "cmp": 1}, "'addsub' must be a non-negative integer, not -1"),
    ({"addsub": 1.5, "mul": 1, "cmp": 1}, "'addsub' must be a non-negative integer, not 1.5"),
    ({"addsub": 1, "mul": True, "cmp": 1}, "'mul' must be a non-negative integer, not True"),
    ({"addsub": 1, "mul": 1, "cmp": 1, "div": 1}, "Unknown unit kind 'div'"),
    ({"add": 1, "mul": 1, "cmp": 1}, "Unknown unit kind 'add'"),
    ((1, 1, 1), "must map unit kinds"),
])
def test_bad_budget_is_named(bad, message):
    graph = trace_stages(MODELS["quadrotor"])[0]
    with pytest.raises(ValueError, match=message):
        FoldedDatapath(graph, bad)


def test_budget_without_graph_allows_unused_kinds():
    assert check_budget({"mul": 2}) == {"addsub": 0, "mul": 2, "cmp": 0}
    graph = trace_stages(MODELS["double_integrator"])[0]        # no comparisons: cmp may be 0
    assert FoldedDatapath(graph, {"addsub": 1, "mul": 1}).ii == 22


def test_config_fold():
    from hw.config import Fold
    fold = Fold.parse("addsub=4, mul=4, cmp=1").check_model("quadrotor")
    assert fold == Fold(4, 4, 1) and fold.tag == "f4_4_1" and str(fold) == "addsub=4,mul=4,cmp=1"
    assert Fold.parse("addsub=2,mul=3").check_model("double_integrator").budget == {"addsub": 2, "mul": 3, "cmp": 0}
    with pytest.raises(ValueError, match="quadrotor rollout stage: .*0 'cmp' units"):
        Fold(cmp=0).check_model("quadrotor")
    with pytest.raises(ValueError, match="'mul' must be a non-negative integer, not -2"):
        Fold(mul=-2)
    with pytest.raises(ValueError, match="'cmp' must be a non-negative integer, not 1.0"):
        Fold(cmp=1.0)
    for text, message in [("addsub=4,div=1", "Unknown unit kind 'div'"), ("mul=two", "not 'two'"),
                          ("addsub=1,addsub=2", "'addsub' given twice"), ("mul:4", "not KIND=UNITS"),
                          ("addsub=4@x,mul=1,cmp=1", "'addsub' units .* must be an integer, not 'x'"),
                          ("addsub=4@11,mul=1,cmp=1", "addsub units must be an integer from 0 to 10, not 11"),
                          ("addsub=1,mul=1,cmp=1@4", "cmp units must be an integer from 0 to 3, not 4")]:
        with pytest.raises(ValueError, match=message):
            Fold.parse(text)
    with pytest.raises(ValueError, match="mul units must be an integer from 0 to 11, not -1"):
        Fold(mul_latency=-1)


def test_config_fold_latencies():
    """A fold's unit latencies (``@``): parsed and printed back, in the tag, and what the array's
    datapaths are built at (kinds without one at the maximum)."""
    from hw.config import ArrayConfig, Fold
    from hw.fp import MAX_LATENCY
    from hw.rollout.assemble import array_timing
    fold = Fold.parse("addsub=4@4,mul=4@5,cmp=1")
    assert fold == Fold(4, 4, 1, addsub_latency=4, mul_latency=5) and str(fold) == "addsub=4@4,mul=4@5,cmp=1"
    assert fold.tag == "f4_4_1_l4_5_3" and Fold(4, 4, 1).latencies == MAX_LATENCY
    assert fold.latencies == {"add": 4, "sub": 4, "mul": 5, "lt": 3, "le": 3, "eq": 3}
    cfg = ArrayConfig(horizon=4, stage_size=2, max_rollouts=16, fold=fold)
    rollout, terminal = trace_stages(cfg.build_model())
    timing = array_timing(cfg)
    expected = FoldedDatapath(rollout, budget((4, 4, 1)), fold.latencies)
    assert (timing.ii, timing.rollout_latency) == (expected.ii, expected.latency)
    assert timing.rollout_latency < array_timing(ArrayConfig(horizon=4, stage_size=2, max_rollouts=16,
                                                             fold=Fold(4, 4, 1))).rollout_latency


def test_shared_unit_needs_one_latency():
    graph = trace_stages(MODELS["double_integrator"])[0]
    with pytest.raises(ValueError, match="sharing a 'addsub' unit need one latency"):
        FoldedDatapath(graph, budget((1, 1, 1)), latencies={"sub": 3})


# -- amaranth.sim: a tiny graph with every kind of operation ------------------------------------------

def _tiny(x, p):
    a = x[0] * x[1] - p[0]
    b = x[2] + a * x[0]
    hit = (a < b) & ~(x[0] == p[0]) | (x[1] <= a)
    return {"y": [where(hit, a, b) * b, -x[2], x[1]], "z": [b - a]}


@pytest.mark.parametrize("units, ii", [((1, 1, 1), None), ((2, 1, 1), None), ((3, 2, 2), None), ((3, 2, 2), 5)])
def test_tiny_graph_amaranth_sim(units, ii):
    """Bit-exact, at the resource bound and at a larger II (as the array folds its terminal stage)."""
    graph = trace(_tiny, {"x": 3, "p": 1}, static=("p",))
    dp = FoldedDatapath(graph, budget(units), latencies={"add": 3, "sub": 3, "lt": 2, "le": 2, "eq": 2}, ii=ii)
    assert dp.ii == (ii or dp.ii_bound)
    if ii is not None:
        with pytest.raises(ValueError, match=f"integer >= the resource bound {dp.ii_bound}, not 1"):
            modulo_schedule(graph, budget(units), dp.latencies, ii=1)
    rng = np.random.default_rng(list(units))
    x = rng.normal(0, 2, size=(40, 3)).astype(np.float32).view(np.uint32)
    x[::7, 1] = 0x7FA00001                                            # a signalling NaN passed through
    p = np.array([0.5], dtype=np.float32).view(np.uint32)
    rtl = simulate_datapath(dp, {"x": x}, {"p": p})
    golden = eval_stage(_tiny, x=x, p=p)
    assert dp.nan_guarded_outputs == (("y", 1), ("y", 2))
    assert dp.interleave > 1                                          # sets really overlap in flight
    for g, bits in golden.items():
        assert rtl[g].shape == bits.shape
        np.testing.assert_array_equal(rtl[g], bits)


# -- Verilator / Icarus: folded stages against the golden model, all 32 bits ---------------------------

#: (model, simulator, budget) -> vectors per stage: what the suite runs, the most shared budget of the
#: small model on both simulators and the quadrotor at (4, 4, 1) (each Verilator build of a folded
#: quadrotor stage costs about a minute; the folded arrays of tests/test_array.py cover more budgets).
#: ``bench/fold_bit_exact.py`` runs the full counts at three budgets.
CASES = {("double_integrator", "verilator", (1, 1, 1)): 2_000,
         ("double_integrator", "icarus", (1, 1, 1)): 300,
         ("quadrotor", "verilator", (4, 4, 1)): 2_000}


def folded_stage_mismatches(model_name, name, simulator, units, n, seed=11):
    """Run ``n`` stage vectors through the folded stage; returns (mismatching rows, inf/NaN outputs)."""
    rng = np.random.default_rng([seed, n, len(name), *units])
    tag = "_".join(map(str, units))
    return stage_mismatches(MODELS[model_name], name, simulator, n, rng, f"{model_name}_{name}_fold_{tag}",
                            budget=budget(units))


@pytest.mark.parametrize("name", ["rollout", "terminal"])
@pytest.mark.parametrize("model_name, simulator, units", list(CASES))
def test_folded_stage_bit_exact(model_name, simulator, units, name, record_property):
    n = CASES[model_name, simulator, units]
    mismatches, specials = folded_stage_mismatches(model_name, name, simulator, units, n)
    print(f"{model_name} {name} folded {units} on {simulator}: {n} vectors, {specials} inf/NaN outputs, "
          f"{mismatches} mismatching rows")
    assert mismatches == 0
    assert specials > 0                              # the special cases really reached the outputs
    record_property("vectors", (f"{simulator} folded {model_name} {name}", n))


def test_report_stage_fold(capsys):
    from host.cli import main
    assert main(["report-stage", "--model", "double_integrator", "--fold", "addsub=1,mul=1"]) == 0
    text = capsys.readouterr().out
    assert "rollout stage folded onto addsub 1, mul 1, cmp 0 units" in text and "II 22 cycles (bound 22)" in text
    assert "operand ports by values selected" in text and "operand ports by producers reached" in text
    assert main(["report-stage", "--fold", "addsub=1,mul=1"]) != 0            # the quadrotor compares
    assert "0 'cmp' units but the graph has 6" in capsys.readouterr().err
    assert main(["report-stage", "--model", "double_integrator", "--fold", "addsub=1@4,mul=1@6"]) == 0
    assert "'add': 4, 'sub': 4, 'mul': 6" in capsys.readouterr().out
    assert main(["report-stage", "--fold", "addsub=1@11,mul=1,cmp=1"]) != 0
    assert "addsub units must be an integer from 0 to 10, not 11" in capsys.readouterr().err


@pytest.mark.parametrize("units", [(1, 1, 1), (4, 4, 1), (5, 5, 1)])
def test_port_source_histograms_count_the_producers_of_every_read(units):
    """The producers each operand port reaches, recomputed from the graph and the schedule alone: the
    unit (or input, logic, constant) of every argument a unit reads on that operand."""
    graph = trace_stages(Quadrotor())[0]
    dp = FoldedDatapath(graph, dict(zip(("addsub", "mul", "cmp"), units)))
    s, nodes = dp.schedule, graph.nodes
    expected = {}
    for node in nodes:
        if s.unit[node.index] is not None:
            for k, a in enumerate(node.args):
                where_from = s.unit[a] or {"input": "input", "const": "const"}.get(nodes[a].op, "logic")
                expected.setdefault((*s.unit[node.index], k), set()).add(where_from)
    got = dp.port_sources()
    assert {port: producers for port, (_, producers) in got.items()} == {p: len(v) for p, v in expected.items()}
    assert all(values >= producers for values, producers in got.values())
    report = dp.report()
    assert sum(report["producers_per_port"].values()) == sum(report["values_per_port"].values()) == len(expected)
    assert sum(n * c for n, c in report["values_per_port"].items()) == sum(v for v, _ in got.values())


@pytest.mark.parametrize("units", [(1, 1, 1), (3, 2, 2)])
def test_folded_verilog_lint_clean(units, tmp_path):
    """Every table and multiplexer is a complete case statement; no width or unused-signal warnings."""
    from sim.datapath import hierarchical_datapath
    from sim.lint import lint_modules
    graph = trace(_tiny, {"x": 3, "p": 1}, static=("p",))
    _, library = hierarchical_datapath(graph, "tiny_fold_" + "_".join(map(str, units)), budget=budget(units))
    report = lint_modules(library.write(tmp_path), jobs=1)
    assert report.count == 0, report.summary()


def test_integer_ops_folded_amaranth_sim():
    """The noise tests' graph with every uint32 op, folded, against numpy (amaranth.sim)."""
    from test_noise import _all_int_ops
    graph = trace(_all_int_ops, {"x": 2, "k": 2}, uint32=("k",))
    dp = FoldedDatapath(graph, budget((1, 1, 1)))
    rng = np.random.default_rng(5)
    x = rng.normal(0, 4, (30, 2)).astype(np.float32)
    k = rng.integers(0, 2 ** 32, (30, 2), dtype=np.uint64).astype(np.uint32)
    k[:2] = [[0xFFFFFFFF, 1], [0x80000000, 0xFFFFFFFF]]
    with np.errstate(over="ignore"):
        golden = np.stack([np.asarray(v).view(np.uint32) if np.asarray(v).dtype == np.float32 else v
                           for v in _all_int_ops([x[:, 0], x[:, 1]], [k[:, 0], k[:, 1]])["y"]], axis=1)
    rtl = simulate_datapath(dp, {"x": x.view(np.uint32), "k": k}, {})
    np.testing.assert_array_equal(rtl["y"], golden)
