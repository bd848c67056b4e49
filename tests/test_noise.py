"""The counter-based noise generator (hw.kernel.noise) and the DSL's uint32 operations it is made of:
known-answer vectors, typing errors, quick statistics, RTL against golden on all 32 bits."""

import importlib.util
import inspect
import warnings
from pathlib import Path

import numpy as np
import pytest

import math

from hw.dataflow import INT_OPS, Datapath, TraceError, as_float, as_uint, rotl, trace, where
from hw.dataflow.graph import CORE_OPS
from hw.kernel.noise import (CHANNEL_LIMIT, MAGNITUDES, NOISE_INPUTS, PER_CALL, TAIL_END, gaussian, noise_stage,
                             noise_step, sample, threefry2x32)

#: Random123 ``kat_vectors``, threefry2x32 20 rounds: (ctr0, ctr1, key0, key1) -> (out0, out1).
THREEFRY_KAT = (((0x00000000, 0x00000000, 0x00000000, 0x00000000), (0x6B200159, 0x99BA4EFE)),
                ((0xFFFFFFFF, 0xFFFFFFFF, 0xFFFFFFFF, 0xFFFFFFFF), (0x1CB996FC, 0xBB002BE7)),
                ((0x243F6A88, 0x85A308D3, 0x13198A2E, 0x03707344), (0xC4923A9C, 0x483DF7A0)))


def _noise_graph():
    return trace(noise_stage, NOISE_INPUTS, static=("key",), uint32=("key", "ctr"))


def _bench():
    path = Path(__file__).resolve().parent.parent / "bench" / "noise_stats.py"
    spec = importlib.util.spec_from_file_location("noise_stats", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_threefry_known_answers():
    for (c0, c1, k0, k1), expected in THREEFRY_KAT:
        words = [np.array([v], np.uint32) for v in (k0, k1, c0, c1)]
        got = threefry2x32(*words)
        assert [int(w[0]) for w in got] == list(expected), [hex(int(w[0])) for w in got]


def _phi(z):
    """The N(0, 1) CDF by math.erfc: independent of the table's statistics.NormalDist."""
    return 0.5 * math.erfc(-z / math.sqrt(2))


def test_table_is_the_bin_means():
    """Each entry lies inside its equal-probability bin, increasing; their mean is E|Z| = sqrt(2/pi)
    (the bins' means average to the half-normal's), their mean square just below 1."""
    m = MAGNITUDES.astype(np.float64)
    assert MAGNITUDES.dtype == np.float32 and m.shape == (2048,) and np.all(np.diff(m) > 0)
    cdf = np.array([_phi(z) for z in m]) * 4096 - 2048          # position of each entry in bins
    assert np.all(cdf > np.arange(2048)) and np.all(cdf < np.arange(1, 2049))
    assert abs(m.mean() - math.sqrt(2 / math.pi)) < 1e-6 and 0.99996 < (m * m).mean() < 0.99998
    # entry 0 by a direct integral of z phi(z) over its bin [0, Phi^-1(2049/4096)]: (1 - e^(-b^2/2)) / sqrt(2 pi) * 4096
    b = m[0] * 2                                                 # bin 0 is nearly uniform in z: b ~ 2 E[Z | bin]
    for _ in range(50):
        b -= (_phi(b) - 2049 / 4096) / (math.exp(-b * b / 2) / math.sqrt(2 * math.pi))
    assert abs((1 - math.exp(-b * b / 2)) / math.sqrt(2 * math.pi) * 4096 - m[0]) < 1e-9
    assert TAIL_END == m[-1] and abs(TAIL_END - 3.7392) < 1e-4


def test_draws_are_signed_table_entries():
    """Draw f of a call: the 11 index bits and the sign bit of the layout table in hw.kernel.noise."""
    rng = np.random.default_rng(1)
    w0, w1 = (rng.integers(0, 2 ** 32, 1000, dtype=np.uint64).astype(np.uint32) for _ in range(2))
    fields = [(w0 & 0x7FF, w0 >> 11 & 1), (w0 >> 12 & 0x7FF, w0 >> 23 & 1), (w1 & 0x7FF, w1 >> 11 & 1),
              (w1 >> 12 & 0x7FF, w1 >> 23 & 1), (w0 >> 24 | (w1 >> 24 & 7) << 8, w1 >> 27 & 1)]
    for f, (index, sign) in enumerate(fields):
        expected = np.where(sign == 1, -MAGNITUDES[index], MAGNITUDES[index])
        assert np.array_equal(gaussian(w0, w1, f).view(np.uint32), expected.view(np.uint32)), f
    ends = gaussian(np.array([0x7FF, 0xFFF], np.uint32), np.array([0, 0], np.uint32), 0)
    assert ends[0] == TAIL_END and ends[1] == -TAIL_END
    with pytest.raises(ValueError, match="draw 5 of a Threefry call"):
        gaussian(w0, w1, 5)


def test_one_call_serves_five_channels():
    """Channels 0..4 of a step share one Threefry call, 5..9 take the next (counter 1 = t << 8 | c // 5)."""
    i, t = np.arange(6, dtype=np.uint32), np.uint32(9)
    step = noise_step(np.uint32(7), np.uint32(3), i, t, 7)
    w0, w1 = threefry2x32(np.uint32(7), np.uint32(3), i, np.full(6, (9 << 8) | 1, np.uint32))
    assert np.array_equal(step[6], gaussian(w0, w1, 1))
    for c in range(7):
        assert np.array_equal(sample(7, 3, i, 9, c), step[c]), c
    assert PER_CALL == 5 and CHANNEL_LIMIT == 1280
    for bad in (0, 1281, 2.0):
        with pytest.raises(ValueError, match=f"nu must be an integer in 1..1280, not {bad!r}"):
            noise_step(np.uint32(7), np.uint32(3), i, t, bad)


def test_golden_wraps_without_warnings_and_checks_ranges():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        z = sample(0xFFFFFFFF, 0xFFFFFFFF, np.arange(2 ** 32 - 1000, 2 ** 32, dtype=np.uint64), 2 ** 24 - 1, 1279)
    assert z.dtype == np.float32 and z.shape == (1000,) and np.all(np.isfinite(z))
    assert np.array_equal(sample(7, 3, 5, 2, 1), sample(7, 3, 5, 2, 1))       # a pure function
    for kwargs, message in [(dict(t=2 ** 24), "step t 16777216"), (dict(c=1280), "channel c 1280"),
                            (dict(seed=-1), "seed -1"), (dict(batch=2 ** 32), "batch 4294967296")]:
        args = dict(seed=1, batch=2, i=3, t=4, c=0) | kwargs
        with pytest.raises(ValueError, match=message):
            sample(**args)
    with pytest.raises(TypeError, match="float64"):
        sample(1.5, 2, 3, 4, 0)


def _mix_add(x, k):
    return {"y": [x[0] + as_float(k[0]) + k[0]]}


def _mix_const(x, k):
    return {"y": [k[0] ^ 1.5]}


def _mix_where(x, k):
    return {"y": [where(x[0] < x[1], x[0], k[0])]}


def _shift_traced(x, k):
    return {"y": [k[0] << k[1]]}


def _sub_uint(x, k):
    return {"y": [k[0] - k[1]]}


def _uint_const_range(x, k):
    return {"y": [k[0] + 2 ** 32]}


@pytest.mark.parametrize("fn, needle, marker", [
    (_mix_add, "'add' mixes float32 and uint32", "as_float(k[0]) + k[0]"), (_mix_const, "mixes uint32 and float32", "^ 1.5"),
    (_mix_where, "mixes uint32 and float32", "where(x[0]"), (_shift_traced, "constant integer in 1..31", "<< k[1]"),
    (_sub_uint, "'sub' of uint32 values", "k[0] - k[1]"), (_uint_const_range, "out of range", "2 ** 32")])
def test_type_errors_name_op_and_line(fn, needle, marker):
    with pytest.raises(TraceError) as info:
        trace(fn, {"x": 2, "k": 2}, uint32=("k",))
    lines, start = inspect.getsourcelines(fn)
    line = start + next(i for i, text in enumerate(lines) if marker in text)
    assert needle in str(info.value) and f"{__file__}:{line}" in str(info.value), str(info.value)


def test_int_ops_are_plain_logic():
    graph = _noise_graph()
    counts = graph.op_counts()
    assert counts["iadd"] == 37 and counts["xor"] == 22 and counts["rotl"] == 20 and counts["rom"] == 5
    assert set(counts) <= set(INT_OPS) and not set(INT_OPS) & set(CORE_OPS)       # no float op at all
    assert {graph.nodes[i].dtype for i in graph.outputs["bits"]} == {"uint32"}
    assert {graph.nodes[i].dtype for i in graph.outputs["z"]} == {"float32"}
    datapath = Datapath(graph)
    # as_float of any bits may be a NaN, so the draws are guarded here (in a stage they feed multipliers)
    assert datapath.nan_guarded_outputs == tuple(("z", f) for f in range(5))
    # 26 chained adders (the first key add, 20 rounds, 5 injections; one per cycle) + 1 ROM read
    assert datapath.latency == 27, datapath.report()


def test_quick_statistics():
    """200,000 draws; bounds about 5 standard errors. Fails on three broken generators: 6
    Threefry rounds (neighbouring seeds correlated at 0.048), the table scaled by 1.01 (variance
    1.021), draws 0 and 1 reading the same bits (neighbouring channels correlated at 0.33)."""
    stats = _bench().noise_statistics(200_000)
    n = stats["draws"]
    assert abs(stats["mean"]) < 5 / np.sqrt(n) and abs(stats["variance"] - 1) < 5 * np.sqrt(2 / n)
    assert stats["ks"] < 0.006
    for axis, r in stats["corr"].items():
        assert abs(r) < 5 / np.sqrt(stats["pairs"][axis]), (axis, r)


@pytest.mark.parametrize("simulator, n", [("verilator", 100_000), ("icarus", 10_000)])
def test_noise_rtl_bit_exact(simulator, n, record_property):
    """Edge and random counters under 8 keys, the 5 draws ``z`` and both Threefry words on all 32 bits."""
    bad, first = _bench().rtl_mismatches(n, simulator)
    assert len(bad) == 0, f"{len(bad)} of {n} differ; {first}"
    record_property("vectors", (f"noise generator on {simulator}", n))


def _all_int_ops(x, k):
    """Every uint32 operation once, and a float round trip through as_uint / as_float."""
    a, b = k
    mixed = where(x[0] < x[1], a ^ 0xDEADBEEF, b)
    return {"y": [a + b, a ^ b, a & b, a | 0x00F0F00F, a << 3, a >> 31, rotl(a, 1), rotl(b, 31), mixed,
                  as_uint(x[0] * x[1]), as_float(as_uint(x[0]) ^ 0x80000000) + x[1], b & 0xFFFF]}


def test_all_int_ops_amaranth_sim():
    """Each integer op against numpy on uint32 arrays, through the compiled datapath (amaranth.sim)."""
    from amaranth.sim import Simulator
    graph = trace(_all_int_ops, {"x": 2, "k": 2}, uint32=("k",))
    dut = Datapath(graph)
    rng = np.random.default_rng(3)
    n = 64
    x = rng.normal(0, 4, (n, 2)).astype(np.float32)
    k = rng.integers(0, 2 ** 32, (n, 2), dtype=np.uint64).astype(np.uint32)
    k[:2] = [[0xFFFFFFFF, 1], [0x80000000, 0xFFFFFFFF]]
    with np.errstate(over="ignore"):
        golden = np.stack([np.asarray(v).view(np.uint32) if np.asarray(v).dtype == np.float32 else v
                           for v in _all_int_ops([x[:, 0], x[:, 1]], [k[:, 0], k[:, 1]])["y"]], axis=1)
    got = []

    async def bench(ctx):
        for row in range(n + dut.latency):
            if row < n:
                for j in range(2):
                    ctx.set(dut.x[j], int(x[row, j].view(np.uint32)))
                    ctx.set(dut.k[j], int(k[row, j]))
                ctx.set(dut.i_valid, 1)
            await ctx.tick()
            if ctx.get(dut.o_valid):
                got.append([ctx.get(dut.y[j]) for j in range(golden.shape[1])])

    sim = Simulator(dut)
    sim.add_clock(1e-8)
    sim.add_testbench(bench)
    sim.run()
    assert np.array_equal(np.array(got[:n], dtype=np.uint32), golden)
