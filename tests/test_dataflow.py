"""The dataflow DSL: what a model may do, what it may not (errors name the operation and the line),
evaluation order, and that the golden path stays float32."""

import inspect

import numpy as np
import pytest

from hw.dataflow import Datapath, TraceError, trace, where
from hw.dataflow.compile import may_carry_noncanonical_nan
from hw.kernel import DoubleIntegrator, Quadrotor, trace_stages
from hw.kernel.golden import rollout_costs


def _line_of(fn, text):
    lines, start = inspect.getsourcelines(fn)
    return start + next(i for i, line in enumerate(lines) if text in line)


def bad_div(x):
    return {"y": [x[0] / x[1]]}


def bad_pow(x):
    return {"y": [x[0] ** 2]}


def bad_f64(x):
    return {"y": [x[0] * np.float64(0.1)]}


def bad_if(x):
    if x[0] < x[1]:
        return {"y": [x[0]]}
    return {"y": [x[1]]}


def bad_abs(x):
    return {"y": [abs(x[0])]}


@pytest.mark.parametrize("fn, op, marker", [
    (bad_div, "'/'", "/ x[1]"), (bad_pow, "'**'", "** 2"), (bad_f64, "float64 constant", "np.float64"),
    (bad_if, "bool()", "if x[0]"), (bad_abs, "'abs()'", "abs(x[0])")])
def test_unsupported_operations_name_op_and_line(fn, op, marker):
    with pytest.raises(TraceError) as info:
        trace(fn, {"x": 2})
    message = str(info.value)
    assert op in message
    assert f"{__file__}:{_line_of(fn, marker)}" in message, message


def test_evaluation_order_is_kept():
    graph = trace(lambda x: {"y": [(x[0] + x[1]) + x[2], x[0] + (x[1] + x[2])]}, {"x": 3})
    adds = [n for n in graph.nodes if n.op == "add"]
    first, second = graph.outputs["y"]
    assert graph.nodes[first].args == (adds[0].index, 2)                 # (a + b) + c
    assert graph.nodes[second].args == (0, adds[2].index)                 # a + (b + c)
    # and the two orders really differ in float32, on both paths
    a, b, c = np.float32(1e8), np.float32(-1e8), np.float32(1.0)
    assert (a + b) + c != a + (b + c)


def test_constants_become_float32_once():
    graph = trace(lambda x: {"y": [x[0] * 0.1 + 3]}, {"x": 1})
    consts = sorted(n.value for n in graph.nodes if n.op == "const")
    assert consts == sorted([int(np.array([0.1], np.float32).view(np.uint32)[0]),
                             int(np.array([3.0], np.float32).view(np.uint32)[0])])


def test_where_and_comparisons_trace_and_run_on_numpy():
    def fn(x):
        inside = (x[0] >= -1.0) & (x[0] <= 1.0) & ~(x[1] == 0.0)
        return {"y": [where(inside, x[0] - x[1], -x[0])]}
    graph = trace(fn, {"x": 2})
    assert graph.op_counts() == {"and": 2, "eq": 1, "le": 2, "neg": 1, "not": 1, "sub": 1, "where": 1}
    x = [np.array([0.5, 2.0, 0.5], np.float32), np.array([0.25, 1.0, 0.0], np.float32)]
    y = fn(x)["y"][0]
    assert y.dtype == np.float32 and y.tolist() == [0.25, -2.0, -0.5]


def test_golden_path_stays_float32():
    """Every intermediate of the golden model is float32: run the kernel on arrays that record dtypes."""
    seen = set()

    class Watch(np.ndarray):
        def __array_ufunc__(self, ufunc, method, *inputs, **kwargs):
            args = [np.asarray(i) if isinstance(i, Watch) else i for i in inputs]
            out = getattr(ufunc, method)(*args, **kwargs)
            if isinstance(out, np.ndarray):
                seen.add(out.dtype)
                return out.view(Watch)
            return out

    for model in (Quadrotor(), DoubleIntegrator()):
        x = [np.full(4, 0.5, np.float32).view(Watch) for _ in range(model.nx)]
        u = [np.full(4, 0.1, np.float32).view(Watch) for _ in range(model.nu)]
        p = [np.float32(0.3)] * model.params.size
        x_next, cost = model.step(x, u, p)
        seen.update(v.dtype for v in x_next + [cost, model.terminal(x, p)])
    assert seen <= {np.dtype(np.float32), np.dtype(bool)}, seen
    j = rollout_costs(Quadrotor(), np.zeros(13, np.float32), np.zeros((3, 4, 4), np.float32),
                      np.ones(Quadrotor.params.size, np.float32))
    assert j.dtype == np.float32


def test_stage_report():
    rollout, terminal = trace_stages(Quadrotor())
    report = Datapath(rollout).report()
    assert report["ops"]["mul"] == 73 and report["latency_cycles"] == 20
    assert report["balance_register_bits"] > 0
    assert Datapath(terminal).report()["latency_cycles"] < report["latency_cycles"]


# ---- NaN policy: every output carries a number or 0x7FC00000, as the golden model does ----------------

#: NaN patterns of both signs: quiet and signalling, payload in the low, middle and high bits.
NAN_PAYLOADS = (0x7FC00000, 0xFFC00000, 0x7F800001, 0xFF800001, 0x7FA00005, 0xFFA00005, 0x7FC00001,
                0xFFC12345, 0x7FFFFFFF, 0xFFFFFFFF, 0x7F812345, 0xFFBFFFFF)
OTHER_BITS = (0x00000000, 0x80000000, 0x7F800000, 0xFF800000, 0x3F800000, 0xBF800000, 0x00000001, 0x807FFFFF)


def nan_outputs(x, p):
    """Outputs that are not float-core results (each may pass a NaN through unchanged), and two that are."""
    return {"y": [-x[0],                               # sign flip of an input
                  where(x[1] < x[2], x[0], x[3]),      # select between inputs
                  x[3],                                # an input passed through
                  -p[0], p[1],                         # parameters, flipped and passed through
                  where(x[1] <= x[2], -x[1], p[0]),    # select between a flip and a parameter
                  -np.float32(np.nan),                 # a NaN constant 0xFFC00000
                  x[0] + x[1],                         # float cores: canonical already, no guard
                  where(x[0] == x[1], x[0] * x[1], x[2] - x[3])]}


def nan_vectors(n, rng):
    """(x (n, 4), p (segments, 2), segment): about half the words are NaNs of assorted payloads."""
    pool = np.array(NAN_PAYLOADS + OTHER_BITS, dtype=np.uint32)
    x = rng.choice(pool, size=(n, 4))
    numbers = rng.random((n, 4)) < 0.25
    x[numbers] = rng.normal(0, 2, numbers.sum()).astype(np.float32).view(np.uint32)
    p = rng.choice(pool, size=(8, 2)).astype(np.uint32)
    return x, p, np.repeat(np.arange(8), -(-n // 8))[:n]


def test_nan_guards_only_where_a_nan_can_pass():
    graph = trace(nan_outputs, {"x": 4, "p": 2}, static=("p",))
    assert Datapath(graph).nan_guarded_outputs == tuple(("y", k) for k in range(6))
    for stage in trace_stages(Quadrotor()) + trace_stages(DoubleIntegrator()):   # kernels: float-core outputs only,
        flags = may_carry_noncanonical_nan(stage)                                # so no guard and no extra logic
        assert not any(flags[i] for indices in stage.outputs.values() for i in indices)


def test_nan_outputs_canonical_on_verilator(record_property):
    """Bit-exact against the golden model on NaN inputs of both signs and many payloads."""
    from hw.fp import CANONICAL_NAN, is_nan_bits
    from hw.kernel.golden import eval_stage
    from sim.datapath import run_datapath
    graph = trace(nan_outputs, {"x": 4, "p": 2}, static=("p",))
    x, p, segment = nan_vectors(400, np.random.default_rng(11))
    rtl = run_datapath(graph, "nan_policy_dp", {"x": x}, {"p": p}, segment, "verilator")["y"]
    golden = np.concatenate([eval_stage(nan_outputs, x=x[segment == s], p=p[s])["y"] for s in range(8)])
    bad = np.nonzero(np.any(rtl != golden, axis=1))[0]
    assert len(bad) == 0, (f"{len(bad)} rows differ; row {bad[0]}: x {[hex(v) for v in x[bad[0]]]} "
                           f"rtl {[hex(v) for v in rtl[bad[0]]]} golden {[hex(v) for v in golden[bad[0]]]}")
    nans = is_nan_bits(golden)
    assert np.all(golden[nans] == CANONICAL_NAN) and nans[:, :7].sum(axis=0).min() > 20   # NaNs reached every output
    record_property("vectors", ("NaN-policy datapath on verilator", len(x)))


@pytest.mark.parametrize("outputs, clash", [({"u": 0}, "'u'"), ({"o_valid": 0}, "'o_valid'")])
def test_port_group_clash_refused(outputs, clash):
    """An output group named like an input group or a valid port would become one port driven twice:
    refused naming it, for the spatial and the folded compiler alike."""
    from hw.dataflow import FoldedDatapath
    graph = trace(lambda x, u: {name: x[0] + u[0] for name in outputs}, {"x": 1, "u": 1})
    with pytest.raises(ValueError, match=clash):
        Datapath(graph)
    with pytest.raises(ValueError, match=clash):
        FoldedDatapath(graph, {"addsub": 1})
