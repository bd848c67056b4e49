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


def _upper_edge(q):
    """z with P(Z > z) = q, by Newton's method on math.erfc (independent of statistics.NormalDist)."""
    z = math.sqrt(-2 * math.log(q))
    for _ in range(60):
        z -= (q - (1 - _phi(z))) / (math.exp(-z * z / 2) / math.sqrt(2 * math.pi))
    return z


#: Each table entry's probability (per sign): 2047 regular bins, the tail's sub-bins, the last
#: sub-bin's sub-bins; entries 2047 and 3071 stand for bins refined further (never read).
PROBS = np.concatenate([np.full(2047, 2.0 ** -12), [0], np.full(1023, 2.0 ** -22), [0], np.full(1024, 2.0 ** -32)])


def test_table_is_the_bin_means():
    """Each entry lies inside its equal-probability bin, increasing within each level; their mean
    weighted by probability is E|Z| = sqrt(2/pi), their mean square just below 1; the last entry,
    the tail's end, is E[Z | Z > z] at P(Z > z) = 2^-32 (phi(z) / 2^-32), beyond 6 sigma."""
    m = MAGNITUDES.astype(np.float64)
    assert MAGNITUDES.dtype == np.float32 and m.shape == (4096,) and PROBS.sum() == 0.5
    upper = np.array([1 - _phi(z) for z in m])                  # P(Z > entry)
    levels = [(0, 2047, 0.5, 2.0 ** -12), (2048, 3071, 2.0 ** -12, 2.0 ** -22), (3072, 4096, 2.0 ** -22, 2.0 ** -32)]
    for first, stop, top, width in levels:
        k = np.arange(stop - first)
        assert np.all(np.diff(m[first:stop]) > 0)
        assert np.all(upper[first:stop] < top - k * width) and np.all(upper[first:stop] > top - (k + 1) * width)
    assert abs(PROBS @ m * 2 - math.sqrt(2 / math.pi)) < 1e-6 and 1 - 1e-5 < PROBS @ (m * m) * 2 < 1
    # entry 0 by a direct integral of z phi(z) over its bin [0, Phi^-1(2049/4096)]: (1 - e^(-b^2/2)) / sqrt(2 pi) * 4096
    b = m[0] * 2                                                 # bin 0 is nearly uniform in z: b ~ 2 E[Z | bin]
    for _ in range(50):
        b -= (_phi(b) - 2049 / 4096) / (math.exp(-b * b / 2) / math.sqrt(2 * math.pi))
    assert abs((1 - math.exp(-b * b / 2)) / math.sqrt(2 * math.pi) * 4096 - m[0]) < 1e-9
    a = _upper_edge(2.0 ** -32)
    assert TAIL_END == m[-1] and abs(math.exp(-a * a / 2) / math.sqrt(2 * math.pi) * 2 ** 32 - TAIL_END) < 1e-5
    assert TAIL_END > 6


def _expected_draw(w):
    """A draw from its word by the layout table of hw.kernel.noise, in plain numpy integer indexing."""
    index, r2, r3, sign = w % 2048, (w >> 11) % 1024, (w >> 21) % 1024, w >> 31
    address = np.where(index < 2047, index, np.where(r2 < 1023, 2048 + r2, 3072 + r3))
    return np.where(sign == 1, -MAGNITUDES[address], MAGNITUDES[address])


#: Words that reach every level: regular bins (0xFF and 0x7FE: all ones but a bit), the tail bin's
#: sub-bins, the last sub-bin's, both signs.
EDGE_WORDS = np.array([0, 0x0FF, 0x7FE, 0x7FF, 0x7FF | 0x0FF << 11, 0x7FF | 5 << 11, 0x7FF | 1022 << 11, 0x7FF | 1023 << 11,
                       0x7FF | 1023 << 11 | 7 << 21, 0x7FFFFFFF, 0xFFFFFFFF, 0x80000000, 0x800007FF,
                       0xFFDFFFFF], np.uint32)


def test_draws_are_signed_table_entries():
    """A draw is the table entry its word's index, r2 and r3 address (the layout table in
    hw.kernel.noise), with the word's sign bit; the extreme words reach +-TAIL_END."""
    rng = np.random.default_rng(1)
    w = np.concatenate([EDGE_WORDS, rng.integers(0, 2 ** 32, 100_000, dtype=np.uint64).astype(np.uint32)])
    assert np.array_equal(gaussian(w).view(np.uint32), _expected_draw(w).view(np.uint32))
    ends = gaussian(np.array([0x7FFFFFFF, 0xFFFFFFFF], np.uint32))
    assert ends[0] == TAIL_END and ends[1] == -TAIL_END
    assert np.array_equal(gaussian(np.uint32(0x7FF)), MAGNITUDES[2048])      # a numpy scalar word too


def test_one_call_serves_two_channels():
    """Channels 0, 1 of a step share one Threefry call (words 0, 1), 2, 3 take the next (counter 1 =
    t << 8 | c // 2)."""
    i, t = np.arange(6, dtype=np.uint32), np.uint32(9)
    step = noise_step(np.uint32(7), np.uint32(3), i, t, 7)
    w0, w1 = threefry2x32(np.uint32(7), np.uint32(3), i, np.full(6, (9 << 8) | 2, np.uint32))
    assert np.array_equal(step[4], gaussian(w0)) and np.array_equal(step[5], gaussian(w1))
    for c in range(7):
        assert np.array_equal(sample(7, 3, i, 9, c), step[c]), c
    assert PER_CALL == 2 and CHANNEL_LIMIT == 512
    for bad in (0, 513, 2.0):
        with pytest.raises(ValueError, match=f"nu must be an integer in 1..512, not {bad!r}"):
            noise_step(np.uint32(7), np.uint32(3), i, t, bad)


def test_golden_wraps_without_warnings_and_checks_ranges():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        z = sample(0xFFFFFFFF, 0xFFFFFFFF, np.arange(2 ** 32 - 1000, 2 ** 32, dtype=np.uint64), 2 ** 24 - 1, 511)
    assert z.dtype == np.float32 and z.shape == (1000,) and np.all(np.isfinite(z))
    assert np.array_equal(sample(7, 3, 5, 2, 1), sample(7, 3, 5, 2, 1))       # a pure function
    for kwargs, message in [(dict(t=2 ** 24), "step t 16777216"), (dict(c=512), "channel c 512"),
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
    # per call 2 key adds, 20 rounds, 5 injections of 2 words, 5 static key-schedule adds; per draw
    # one read and two tail tests
    assert (counts["iadd"], counts["xor"], counts["rotl"]) == (2 + 20 + 5 * 2 + 5, 20 + 2, 20)
    assert counts["rom"] == PER_CALL and counts["ieq"] == 2 * PER_CALL
    assert set(counts) <= set(INT_OPS) | {"where"} and not set(INT_OPS) & set(CORE_OPS)   # no float op at all
    assert {graph.nodes[i].dtype for i in graph.outputs["bits"]} == {"uint32"}
    assert {graph.nodes[i].dtype for i in graph.outputs["z"]} == {"float32"}
    datapath = Datapath(graph)
    # as_float of any bits may be a NaN, so the draws are guarded here (in a stage they feed multipliers)
    assert datapath.nan_guarded_outputs == tuple(("z", f) for f in range(PER_CALL))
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
    """Edge and random counters under 8 keys, the 2 draws ``z`` and both Threefry words on all 32 bits."""
    bad, first = _bench().rtl_mismatches(n, simulator)
    assert len(bad) == 0, f"{len(bad)} of {n} differ; {first}"
    record_property("vectors", (f"noise generator on {simulator}", n))


def _all_int_ops(x, k):
    """Every uint32 operation once, and a float round trip through as_uint / as_float."""
    a, b = k
    mixed = where(x[0] < x[1], a ^ 0xDEADBEEF, b)
    same = where(a == b, a, where(a == 0xFFFFFFFF, b, a ^ b))
    return {"y": [a + b, a ^ b, a & b, a | 0x00F0F00F, a << 3, a >> 31, rotl(a, 1), rotl(b, 31), mixed, same,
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
    k[:5] = [[0xFFFFFFFF, 1], [0x80000000, 0xFFFFFFFF], [5, 5], [0xFFFFFFFE, 0xFFFFFFFE], [0x12345678, 0x78]]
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


def _draws_of_words(w):
    return {"z": [gaussian(v) for v in w]}


def test_tail_levels_amaranth_sim():
    """The compiled draw (address selects and the ROM read) against golden on the words of every
    level (amaranth.sim; random counters reach the last level once in 2^21 draws)."""
    from amaranth.sim import Simulator
    dut = Datapath(trace(_draws_of_words, {"w": 2}, uint32=("w",)))
    words = np.concatenate([EDGE_WORDS, EDGE_WORDS[::-1] ^ np.uint32(0x80000000)]).reshape(-1, 2)
    golden = np.stack(_draws_of_words([words[:, 0], words[:, 1]])["z"], axis=1).view(np.uint32)
    got = []

    async def bench(ctx):
        for row in range(len(words) + dut.latency):
            if row < len(words):
                for j in range(2):
                    ctx.set(dut.w[j], int(words[row, j]))
                ctx.set(dut.i_valid, 1)
            await ctx.tick()
            if ctx.get(dut.o_valid):
                got.append([ctx.get(dut.z[j]) for j in range(2)])

    sim = Simulator(dut)
    sim.add_clock(1e-8)
    sim.add_testbench(bench)
    sim.run()
    assert np.array_equal(np.array(got[:len(words)], dtype=np.uint32), golden)
    assert {abs(float(v)) for v in golden.view(np.float32).ravel()} >= {TAIL_END, float(MAGNITUDES[3079])}
