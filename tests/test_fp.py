"""Bit-exact tests of the float32 cores: RTL (via :func:`sim.fp.run_op`) against :data:`hw.fp.REFERENCE`.

Every result is compared on all 32 bits as ``uint32``. Random vectors: :data:`RANDOM_PAIRS` per op per
latency, a mix of every distribution in :mod:`hw.fp.vectors`, seeded per (simulator, op, latency) from
:data:`SEED` (override with the environment variable ``FP_TEST_SEED``). Directed vectors run on both
simulators at every latency tested.
"""

import gc
import os
import re
import warnings

import numpy as np
import pytest
from amaranth.hdl import UnusedElaboratable

import sim.fp
import sim.runner
import sim.soak
from hw.fp.vectors import CONSTRUCTED_CASES, NAMED_VALUES, RANDOM_KINDS, directed_pairs, mixed_pairs, random_pairs
from hw.fp import (DEFAULT_LATENCY, MAX_LATENCY, OPS, REFERENCE, FloatAdd, FloatCompare, FloatMul,
                   assert_no_flush_to_zero, make_core)
from hw.fp.pipeline import best_cuts
from hw.fp.reference import ref_add, ref_eq, ref_le, ref_lt, ref_mul, ref_sub

# The golden model is only golden with IEEE subnormals in this process.
assert np.finfo(np.float32).smallest_subnormal != 0
assert_no_flush_to_zero()

SEED = int(os.environ.get("FP_TEST_SEED", "20250614"))
SIMULATORS = ("verilator", "icarus")
#: Random pairs per op at each latency tested, per simulator.
RANDOM_PAIRS = {"verilator": 100_000, "icarus": 10_000}   # per latency setting
#: Minimum random pairs per op the suite must check, summed over its two or more latency settings.
REQUIRED_RANDOM = {"verilator": 200_000, "icarus": 20_000}
SHOWN_MISMATCHES = 10


def latencies(simulator, op):
    """Latencies tested: the default and the maximum (every cut registered, so a value that skips a
    cut shows) everywhere, plus 0 (combinational) on Icarus, quick to build: one Verilator build
    fewer per op, the suite's time unchanged."""
    chosen = [DEFAULT_LATENCY[op], MAX_LATENCY[op]] + ([0] if simulator == "icarus" else [])
    return sorted(set(chosen))


CONFIGS = [pytest.param(s, op, lat, id=f"{s}-{op}-l{lat}") for s in SIMULATORS for op in OPS
           for lat in latencies(s, op)]


def simulate(op, a, b, simulator, latency):
    """:func:`sim.fp.run_op` (parallel-safe: the runner locks a build and gives each run its own directory)."""
    return sim.fp.run_op(op, a, b, simulator=simulator, latency=latency)


def assert_bit_exact(op, a, b, rtl, latency, simulator):
    """Fail, listing the first mismatching pairs in hex, unless ``rtl`` equals the reference bit for bit."""
    ref = REFERENCE[op](a, b)
    assert rtl.dtype == np.uint32 and rtl.shape == ref.shape, f"RTL returned {rtl.dtype} {rtl.shape}"
    bad = np.flatnonzero(rtl != ref)
    lines = [f"  a=0x{a[i]:08X} b=0x{b[i]:08X} rtl=0x{rtl[i]:08X} ref=0x{ref[i]:08X}"
             for i in bad[:SHOWN_MISMATCHES]]
    assert bad.size == 0, (f"{op} latency {latency} on {simulator}: {bad.size} of {a.size} results differ "
                           f"from the reference; first {len(lines)}:\n" + "\n".join(lines))


# --- RTL against the reference ---------------------------------------------------------------------

@pytest.mark.parametrize("simulator, op, latency", CONFIGS)
def test_random(simulator, op, latency, record_property):
    rng = np.random.default_rng([SEED, SIMULATORS.index(simulator), OPS.index(op), latency])
    a, b = mixed_pairs(RANDOM_PAIRS[simulator], rng)
    assert a.size == RANDOM_PAIRS[simulator]
    assert_bit_exact(op, a, b, simulate(op, a, b, simulator, latency), latency, simulator)
    record_property("vectors", (f"{simulator} {op} random", a.size))


@pytest.mark.parametrize("simulator, op, latency", CONFIGS)
def test_directed(simulator, op, latency, record_property):
    a, b = directed_pairs()
    assert_bit_exact(op, a, b, simulate(op, a, b, simulator, latency), latency, simulator)
    record_property("vectors", (f"{simulator} {op} directed", a.size))


def test_random_vector_totals():
    """The plan checks at least the required random pairs per op (shown in the terminal summary)."""
    for simulator in SIMULATORS:
        for op in OPS:
            tested = latencies(simulator, op)
            assert len(tested) >= 2, (simulator, op, tested)
            total = RANDOM_PAIRS[simulator] * len(tested)
            assert total >= REQUIRED_RANDOM[simulator], (simulator, op, total)


# --- inputs rejected before any simulator starts ---------------------------------------------------

@pytest.fixture
def no_simulator(monkeypatch):
    """Make any attempt to build or run a core fail the test."""
    def forbidden(*args, **kwargs):
        raise AssertionError("a simulator was started for invalid input")
    for module in (sim.fp, sim.runner):
        for name in ("build_core", "build", "run_test", "stream_vectors"):
            if hasattr(module, name):
                monkeypatch.setattr(module, name, forbidden)
    yield


_A = np.arange(4, dtype=np.uint32)

BAD_RUN_OP = [
    pytest.param(dict(op="div"), ValueError, "'div'", id="op-div"),
    pytest.param(dict(op="ADD"), ValueError, "'ADD'", id="op-ADD"),
    pytest.param(dict(op=None), ValueError, "None", id="op-None"),
    pytest.param(dict(latency=-1), ValueError, re.escape("not -1"), id="latency--1"),
    pytest.param(dict(latency=99), ValueError, re.escape("not 99"), id="latency-99"),
    pytest.param(dict(latency=1.5), ValueError, re.escape("not 1.5"), id="latency-1.5"),
    pytest.param(dict(latency=True), ValueError, re.escape("not True"), id="latency-True"),
    pytest.param(dict(op="lt", latency=MAX_LATENCY["lt"] + 1), ValueError, f"not {MAX_LATENCY['lt'] + 1}",
                 id="lt-latency-above-max"),
    pytest.param(dict(simulator="modelsim"), ValueError, "'modelsim'", id="simulator-modelsim"),
    pytest.param(dict(a=_A.astype(np.float32)), TypeError, "float32", id="dtype-float32"),
    pytest.param(dict(b=_A.astype(np.int64)), TypeError, "int64", id="dtype-int64"),
    pytest.param(dict(a=[0, 1, 2, 3]), TypeError, "list", id="list-operand"),
    pytest.param(dict(b=_A[:3]), ValueError, r"\(4,\) and \(3,\)", id="shape-mismatch"),
    pytest.param(dict(a=_A.reshape(2, 2), b=_A.reshape(2, 2)), ValueError, r"\(2, 2\)", id="2-d"),
]


@pytest.mark.parametrize("change, error, named", BAD_RUN_OP)
def test_run_op_rejects(change, error, named, no_simulator):
    args = dict(op="add", a=_A, b=_A, simulator="verilator", latency=None) | change
    with pytest.raises(error, match=named):
        sim.fp.run_op(**args)


def assert_rejected(construct, message):
    """``construct()`` must raise ``ValueError`` matching ``message``. The half-built core is collected
    here with Amaranth's UnusedElaboratable warning silenced (it would surface in some later test)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UnusedElaboratable)
        try:
            construct()
        except ValueError as error:
            text = str(error)
        else:
            pytest.fail(f"no ValueError (expected one matching {message!r})")
        gc.collect()
    assert re.search(message, text), f"{text!r} does not match {message!r}"


@pytest.mark.parametrize("construct", [
    pytest.param(FloatAdd, id="FloatAdd"), pytest.param(FloatMul, id="FloatMul"),
    pytest.param(lambda latency: FloatAdd(latency, subtract=True), id="FloatSub"),
    pytest.param(lambda latency: FloatCompare("le", latency), id="FloatCompare"),
    pytest.param(lambda latency: make_core("eq", latency), id="make_core")])
@pytest.mark.parametrize("latency", [-1, 99, 1.5, True, "2"], ids=repr)
def test_core_rejects_latency(construct, latency):
    assert_rejected(lambda: construct(latency), re.escape(f"not {latency!r}"))


@pytest.mark.parametrize("core", [FloatAdd, FloatMul, FloatCompare], ids=lambda c: c.__name__)
def test_cut_plans(core):
    """Each latency registers that many cuts, the output first; the estimated longest piece never grows."""
    delays = core.SECTION_NS
    assert core.MAX_LATENCY == len(delays)
    longest = []
    for latency in range(core.MAX_LATENCY + 1):
        cuts = sorted(best_cuts(delays, latency))
        assert len(cuts) == latency and (latency == 0 or cuts[-1] == len(delays) - 1), (latency, cuts)
        bounds = [-1] + cuts + ([] if latency else [len(delays) - 1])
        longest.append(max(sum(delays[lo + 1:hi + 1]) for lo, hi in zip(bounds, bounds[1:])))
    assert longest == sorted(longest, reverse=True), longest
    assert sorted(best_cuts((1, 1, 1, 1), 2)) == [1, 3] and sorted(best_cuts((5, 1, 1, 1), 2)) == [0, 3]


def test_compare_rejects_unknown_op():
    assert_rejected(lambda: FloatCompare("ne", 1), "'ne'")


# --- the reference itself --------------------------------------------------------------------------

def _bits(*values):
    return np.array(values, dtype=np.uint32)


def test_reference_policy():
    qnan, snan, neg_payload = 0x7FC00000, 0x7F800001, 0xFFC00001
    assert ref_add(_bits(snan, neg_payload, 0x7F800000), _bits(0x3F800000, 0, 0xFF800000)).tolist() == [qnan] * 3
    assert ref_mul(_bits(0, 0x7FA00000), _bits(0x7F800000, 0x3F800000)).tolist() == [qnan] * 2
    assert ref_add(_bits(1, 0x807FFFFF), _bits(0, 0x80000001)).tolist() == [1, 0x80800000]   # no FTZ
    assert ref_lt(_bits(0x80000000), _bits(0)).tolist() == [0]
    assert ref_le(_bits(0x80000000), _bits(0)).tolist() == [1]
    assert ref_eq(_bits(0x80000000, qnan, snan), _bits(0, qnan, snan)).tolist() == [1, 0, 0]
    assert all(REFERENCE[op](_bits(1), _bits(2)).dtype == np.uint32 for op in OPS)


@pytest.mark.parametrize("op", OPS)
def test_constructed_cases_match_reference(op):
    cases = [c for c in CONSTRUCTED_CASES if c.op == op]
    got = REFERENCE[op](_bits(*(c.a for c in cases)), _bits(*(c.b for c in cases)))
    wrong = [f"{c.name}: 0x{z:08X}, expected 0x{c.expected:08X}" for c, z in zip(cases, got) if z != c.expected]
    assert len(cases) >= 5 and not wrong, "\n".join(wrong)


def test_directed_pairs_cover_all_named_values():
    a, b = directed_pairs()
    n = len(NAMED_VALUES)
    assert a.dtype == b.dtype == np.uint32 and a.size == b.size == n * n + 2 * len(CONSTRUCTED_CASES)
    pairs = set(zip(a.tolist(), b.tolist()))
    assert all((x, y) in pairs for x in NAMED_VALUES.values() for y in NAMED_VALUES.values())


# --- the random distributions ----------------------------------------------------------------------

def exact_ties(op, a, b):
    """True where the exact ``a op b`` (float64, checked exact) lies halfway between two finite floats."""
    x, y = (v.view(np.float32).astype(np.float64) for v in (a, b))
    with np.errstate(all="ignore"):
        if op == "mul":
            z = x * y                                  # 24 x 24 bits: always exact in float64
            exact = np.isfinite(z)
        else:
            y = -y if op == "sub" else y
            z = x + y
            y_part = z - x                             # TwoSum: the rounding error of z is 0 iff exact
            exact = np.isfinite(z) & ((x - (z - y_part)) + (y - y_part) == 0)
        nearest = z.astype(np.float32)
        toward = np.where(z > nearest, np.float32(np.inf), np.float32(-np.inf)).astype(np.float32)
        other = np.nextafter(nearest, toward)
        return (exact & np.isfinite(nearest) & np.isfinite(other) & (z != nearest)
                & (2 * z == nearest.astype(np.float64) + other.astype(np.float64)))


def test_exact_ties_detector():
    one, half_ulp, tiny = _bits(0x3F800000, 0x3F800000), _bits(0x33800000, 0x33800001), _bits(1, 3)
    assert exact_ties("add", one, half_ulp).tolist() == [True, False]
    assert exact_ties("mul", tiny, _bits(0x3F000000, 0x3F000000)).tolist() == [True, True]
    assert exact_ties("mul", one, one).tolist() == [False, False]


@pytest.mark.parametrize("kind, op, share", [("add_ties", "add", 0.85), ("add_ties", "sub", 0.85),
                                             ("mul_ties", "mul", 0.95)])
def test_constructed_ties_are_ties(kind, op, share):
    a, b = random_pairs(kind, 50_000, np.random.default_rng(SEED))
    ties = exact_ties(op, a, b)
    assert ties.mean() >= share, f"only {ties.mean():.3f} of {kind} are exact ties for {op}"
    z = REFERENCE[op](a[ties], b[ties])
    assert np.all(z & 1 == 0), "a tie must round to the even neighbour"
    if kind == "mul_ties":
        assert np.mean((z >> 23) & 0xFF == 0) > 0.2, "too few ties between subnormals"


def test_distributions_reach_their_targets():
    rng = np.random.default_rng(SEED)
    exponent = lambda bits: (bits >> 23) & 0xFF
    a, b = random_pairs("subnormal", 20_000, rng)
    assert np.all((exponent(a) < 4) | (exponent(b) < 4)) and np.mean(exponent(a) == 0) > 0.3
    a, b = random_pairs("cancellation", 20_000, rng)
    assert np.mean(ref_add(a, b) == 0) > 0.05 and np.mean(REFERENCE["sub"](a, b) == 0) > 0.05
    a, b = random_pairs("near_limits", 20_000, rng)
    product = ref_mul(a, b)
    assert np.mean(product & 0x7FFFFFFF == 0x7F800000) > 0.2 and np.mean(exponent(product) == 0) > 0.2
    assert np.mean(ref_add(a, b) & 0x7FFFFFFF == 0x7F800000) > 0.05


@pytest.mark.parametrize("kind", RANDOM_KINDS)
def test_random_pairs_shape_and_seed(kind):
    a, b = random_pairs(kind, 1001, np.random.default_rng(7))
    again = random_pairs(kind, 1001, np.random.default_rng(7))
    assert a.dtype == b.dtype == np.uint32 and a.shape == b.shape == (1001,)
    assert np.array_equal(a, again[0]) and np.array_equal(b, again[1])
    assert random_pairs(kind, 0, np.random.default_rng(7))[0].shape == (0,)


def test_mixed_pairs_and_bad_arguments():
    a, b = mixed_pairs(12_345, np.random.default_rng(1))
    assert a.shape == b.shape == (12_345,) and a.dtype == np.uint32
    with pytest.raises(ValueError, match="'gauss'"):
        random_pairs("gauss", 10, np.random.default_rng(1))
    with pytest.raises(ValueError, match="-1"):
        random_pairs("uniform", -1, np.random.default_rng(1))


# --- the fast soak harness (sim.soak, the engine of make soak) -------------------------------------

SOAK_OP = "add"
SOAK_PAIRS = 200_000
SOAK_GROUP = pytest.mark.xdist_group("soak_driver")   # one worker builds the driver, both tests use it


@SOAK_GROUP
def test_soak_driver_bit_exact(record_property):
    """The C++ soak driver at the deepest pipeline: its results compared here, and through :func:`sim.soak.soak`
    in several chunks (the overlapped path); both must see every result bit-exact."""
    latency = MAX_LATENCY[SOAK_OP]
    a, b = mixed_pairs(SOAK_PAIRS, np.random.default_rng([SEED, 100]))
    with sim.soak.CoreDriver(SOAK_OP, latency) as driver:
        rtl = driver.run(a, b)
        assert np.array_equal(driver.run(a[:3], b[:3]), rtl[:3]), "a second chunk on one driver differs"
    assert_bit_exact(SOAK_OP, a, b, rtl, latency, "the soak driver")
    result = sim.soak.soak(SOAK_OP, latency, SOAK_PAIRS, np.random.default_rng([SEED, 101]), chunk=65_536)
    assert (result.op, result.latency, result.pairs, result.mismatches) == (SOAK_OP, latency, SOAK_PAIRS, 0)
    assert result.examples == () and result.seconds > 0
    record_property("vectors", (f"verilator {SOAK_OP} soak driver", 2 * SOAK_PAIRS))


@SOAK_GROUP
def test_soak_counts_mismatches():
    """Against a wrong reference (subtraction for addition) the soak counts the mismatches and keeps the
    first ones in hex."""
    latency = MAX_LATENCY[SOAK_OP]
    result = sim.soak.soak(SOAK_OP, latency, 10_000, np.random.default_rng(SEED), chunk=4_096, reference=ref_sub)
    expected = 0   # the soak draws its vectors chunk by chunk: recount the same way
    rng = np.random.default_rng(SEED)
    for n in (4_096, 4_096, 1_808):
        a, b = mixed_pairs(n, rng)
        expected += int(np.sum(ref_add(a, b) != ref_sub(a, b)))
    assert result.mismatches == expected > 5_000
    assert len(result.examples) == sim.soak.SHOWN_MISMATCHES
    first = result.examples[0]
    assert first.rtl == ref_add(np.array([first.a], np.uint32), np.array([first.b], np.uint32))[0] != first.ref
    assert re.fullmatch(r"a=0x[0-9A-F]{8} b=0x[0-9A-F]{8} rtl=0x[0-9A-F]{8} ref=0x[0-9A-F]{8}", str(first))


@pytest.mark.parametrize("args, error, named", [
    pytest.param(dict(pairs=0), ValueError, "not 0", id="pairs-0"),
    pytest.param(dict(chunk=-5), ValueError, "not -5", id="chunk--5"),
    pytest.param(dict(pairs=1.5), ValueError, "not 1.5", id="pairs-1.5"),
    pytest.param(dict(op="div"), ValueError, "'div'", id="op-div"),
    pytest.param(dict(op="lt", latency=99), ValueError, "not 99", id="latency-99"),
])
def test_soak_rejects(args, error, named, monkeypatch):
    monkeypatch.setattr(sim.soak, "build_driver", lambda *a, **k: pytest.fail("a driver was built for bad input"))
    args = dict(op="add", latency=None, pairs=10, rng=np.random.default_rng(1)) | args
    with pytest.raises(error, match=named):
        sim.soak.soak(args.pop("op"), args.pop("latency"), args.pop("pairs"), args.pop("rng"), **args)


def test_soak_plan_spreads_pairs_over_every_latency():
    rows = sim.soak.plan(OPS, 1_000_003)
    for op in OPS:
        mine = [(latency, n) for o, latency, n in rows if o == op]
        assert [latency for latency, _ in mine] == list(range(MAX_LATENCY[op] + 1))
        assert sum(n for _, n in mine) == 1_000_003 and max(n for _, n in mine) - min(n for _, n in mine) <= 1
    assert sim.soak.plan(["lt"], 2, [2, 0, 0, 1]) == [("lt", 0, 1), ("lt", 1, 1)]
    above = MAX_LATENCY["lt"] + 1
    for args, named in [((["div"], 10), "'div'"), ((["lt"], 10, [above]), f"not {above}"), ((["add"], 0), "not 0")]:
        with pytest.raises(ValueError, match=named):
            sim.soak.plan(*args)
