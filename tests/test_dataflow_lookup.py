"""The dataflow DSL's constant-table lookup (``hw.dataflow.lookup``, graph op ``rom``): typing errors,
the golden semantics (index mod the table length), and the ROM of both compilers against numpy on
every entry: amaranth.sim (spatial and folded), Verilator and Icarus, and Verilator lint."""

import numpy as np
import pytest

from hw.dataflow import Datapath, FoldedDatapath, TraceError, as_uint, lookup, trace
from hw.fp import CANONICAL_NAN

from datapath_sim import simulate_datapath

RNG = np.random.default_rng(11)
#: 64 float32 entries with the awkward ones: -0, +-inf, a subnormal, a quiet and a non-canonical NaN.
FLOATS = RNG.normal(0, 10, 64).astype(np.float32)
FLOATS[:6].view(np.uint32)[:] = [0x80000000, 0x7F800000, 0xFF800000, 0x00000001, CANONICAL_NAN, 0x7FA00001]
#: 256 uint32 entries with constant bit columns (31..28 = 0011, 7..4 = 0), which the ROM does not store.
UINTS = (RNG.integers(0, 2 ** 32, 256, dtype=np.uint64).astype(np.uint32) & 0x0FFFFF0F) | 0x30000000
#: A one-entry table: no address bits, every column constant.
ONE = np.array([0xDEADBEEF], np.uint32)


def _tables(x, k, p):
    """Every kind of read: float and uint32 tables, a high index (mod the length), a static index,
    a one-entry table, a table entry into a float core (no NaN: as_uint of a NaN sum is numpy's
    payload on the host, the canonical NaN in hardware), a NaN entry on a guarded output."""
    f = lookup(FLOATS, k[0])
    return {"y": [as_uint(f), lookup(UINTS, k[0] >> 8), lookup(UINTS, p[0]), lookup(ONE, k[1]),
                  as_uint(lookup(FLOATS[32:], k[1]) + x[0]), lookup(UINTS, k[1] ^ p[0])], "f": [f]}


GROUPS = {"x": 1, "k": 2, "p": 1}


def _graph():
    return trace(_tables, GROUPS, static=("p",), uint32=("k", "p"))


def _vectors(n=512):
    """Indices that reach every entry of both tables, with random high bits; 4 static rows."""
    j = np.arange(n, dtype=np.uint32)
    high = RNG.integers(0, 2 ** 18, n, dtype=np.uint64).astype(np.uint32)
    k0 = (high << 14) | ((j & 255) << 8) | (j & 63)
    k1 = RNG.integers(0, 2 ** 32, n, dtype=np.uint64).astype(np.uint32)
    x = RNG.normal(0, 10, (n, 1)).astype(np.float32)
    p = np.array([[0], [255], [0xFFFFFFFF], [0x12345678]], np.uint32)
    return x.view(np.uint32), np.stack([k0, k1], axis=1), p, np.repeat(np.arange(4), n // 4)


def _golden(x, k, p, segment):
    with np.errstate(all="ignore"):
        out = _tables([x[:, 0].view(np.float32)], [k[:, 0], k[:, 1]], [p[segment, 0]])
    y = np.stack([np.broadcast_to(np.asarray(v).view(np.uint32), (len(k),)) for v in out["y"]], axis=1)
    f = out["f"][0].view(np.uint32).copy()
    f[((f & 0x7F800000) == 0x7F800000) & ((f & 0x7FFFFF) != 0)] = CANONICAL_NAN     # the output's NaN guard
    return {"y": y, "f": f[:, None]}


def test_golden_is_numpy_indexing_mod_length():
    idx = np.array([0, 63, 64, 65, 2 ** 32 - 1], np.uint32)
    assert np.array_equal(lookup(FLOATS, idx).view(np.uint32), FLOATS[[0, 63, 0, 1, 63]].view(np.uint32))
    assert lookup(UINTS, np.uint32(256 + 7)) == UINTS[7] and lookup(ONE, np.uint32(5)) == ONE[0]
    assert lookup(FLOATS, idx).dtype == np.float32 and lookup(UINTS, idx).dtype == np.uint32


def _bad_length(x, k, p):
    return {"y": [lookup(np.zeros(48, np.uint32), k[0])]}


def _bad_dtype(x, k, p):
    return {"y": [lookup(np.zeros(64), k[0])]}


def _float_index(x, k, p):
    return {"y": [lookup(UINTS, x[0])]}


def _traced_table(x, k, p):
    return {"y": [lookup(k, k[0])]}


@pytest.mark.parametrize("fn, needle", [(_bad_length, "power-of-two number of entries in 1..65536, not 48"),
                                        (_bad_dtype, "uint32 or float32 array, not float64"),
                                        (_float_index, "lookup() at a float32 index"),
                                        (_traced_table, "lookup() of a traced table")])
def test_bad_tables_and_indices_refused_naming_the_line(fn, needle):
    with pytest.raises(TraceError, match=needle.replace("(", r"\(").replace(")", r"\)")) as info:
        trace(fn, GROUPS, static=("p",), uint32=("k", "p"))
    assert __file__ in str(info.value)
    with pytest.raises(TraceError, match="index must be uint32"):
        lookup(UINTS, np.arange(3))                       # the golden model checks the index too


def test_rom_is_one_registered_cycle_and_guarded_when_a_nan_can_pass():
    graph = _graph()
    assert graph.op_counts()["rom"] == 6
    dp = Datapath(graph)
    assert dp.latency == 3, dp.report()                  # rom (1) + add (2 by default)
    assert dp.nan_guarded_outputs == (("f", 0),)         # FLOATS holds a non-canonical NaN
    clean = trace(lambda x, k, p: {"f": [lookup(FLOATS[6:38], k[0])]}, GROUPS, static=("p",), uint32=("k", "p"))
    assert Datapath(clean).nan_guarded_outputs == ()


def _check(rtl, golden, what):
    for g in golden:
        bad = np.nonzero(np.any(rtl[g] != golden[g], axis=1))[0]
        assert len(rtl[g]) == len(golden[g]) and not len(bad), (
            f"{what}: {len(bad)} rows of {g} differ; first {bad[:1]}: rtl {rtl[g][bad[:1]]} golden {golden[g][bad[:1]]}")


@pytest.mark.parametrize("budget", [None, {"addsub": 1}], ids=["spatial", "folded"])
def test_every_entry_amaranth_sim(budget):
    """Both compilers' ROMs read every entry of both tables (a wrong entry fails here), one static row."""
    x, k, p, segment = _vectors(512)
    graph = _graph()
    dp = Datapath(graph) if budget is None else FoldedDatapath(graph, budget, ii=3)
    rtl = simulate_datapath(dp, {"x": x, "k": k}, {"p": p[2]})
    _check(rtl, _golden(x, k, p, np.full(len(k), 2)), "amaranth.sim")


@pytest.mark.parametrize("simulator, budget", [("verilator", None), ("icarus", None), ("verilator", {"addsub": 1})],
                         ids=["verilator", "icarus", "verilator-folded"])
def test_every_entry_on_the_simulators(simulator, budget, record_property):
    """The emitted Verilog (Memory as ROM) on the simulators, static rows switched between segments."""
    from sim.datapath import run_datapath
    x, k, p, segment = _vectors(512)
    name = "lookup_dp" if budget is None else "lookup_fold_dp"
    rtl = run_datapath(_graph(), name, {"x": x, "k": k}, {"p": p}, segment, simulator, budget=budget)
    _check(rtl, _golden(x, k, p, segment), simulator)
    record_property("vectors", (f"lookup (ROM) datapath on {simulator}", len(k)))


@pytest.mark.parametrize("budget", [None, {"addsub": 1}], ids=["spatial", "folded"])
def test_rom_lints_clean(budget, tmp_path):
    from sim.datapath import hierarchical_datapath
    from sim.lint import lint_modules
    _, library = hierarchical_datapath(_graph(), "lookup_lint" + ("" if budget is None else "_fold"), budget=budget)
    report = lint_modules(library.write(tmp_path), jobs=1)
    assert report.count == 0, report.summary()
