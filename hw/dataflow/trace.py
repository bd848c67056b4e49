"""Run a model function on tracer values to record its dataflow graph.

The same function, given numpy float32 arrays, *is* the golden model; given :class:`Traced` values it
records every operation in Python evaluation order, so ``(a + b) + c`` stays exactly that. Constants
(Python ``int``/``float``, numpy ``float32``) become float32 bits once, at trace time, as numpy would
convert them. Anything the hardware cannot do exactly fails here, naming the operation and the model's
source line.

Values are typed: float32, uint32 (input groups named in ``trace(..., uint32=...)``, ``as_uint``,
integer operations) or 1-bit (comparisons). On uint32 values ``+`` is addition mod 2^32, ``^ & |``
are bitwise, ``==`` compares (a 1-bit result, as the float comparisons give), ``<<``/``>>`` shift by a
constant, :func:`rotl` rotates by a constant; a Python ``int``
or ``np.uint32`` operand of a uint32 operation is a uint32 constant. Mixing float32 and uint32 in one
operation is a :class:`TraceError`: reinterpret the bits explicitly with :func:`as_float` /
:func:`as_uint`. The golden model runs the same code on numpy uint32 arrays (wrapping, no warnings).
:func:`lookup` reads a constant table (uint32 or float32 entries, a power-of-two count) at a uint32
index: numpy indexing in the golden model, a ROM in hardware.
"""

import os
import sys

import numpy as np

from .graph import Graph

__all__ = ["Traced", "TraceError", "trace", "where", "rotl", "as_float", "as_uint", "lookup"]

_HERE = os.path.dirname(os.path.abspath(__file__))


class TraceError(TypeError):
    """A model used an operation the dataflow compiler cannot build bit-exactly."""


def _model_source():
    """``file:line`` of the innermost frame outside this package: the model line being traced."""
    frame = sys._getframe(1)
    while frame is not None and os.path.dirname(os.path.abspath(frame.f_code.co_filename)) == _HERE:
        frame = frame.f_back
    if frame is None:
        return "<unknown>"
    return f"{frame.f_code.co_filename}:{frame.f_lineno}"


def _const_bits(value, what):
    if isinstance(value, (bool, np.bool_)):
        raise TraceError(f"boolean constant {value!r} in {what} at {_model_source()}: use a comparison")
    if isinstance(value, np.floating) and value.dtype != np.float32:
        raise TraceError(f"{value.dtype} constant {value!r} in {what} at {_model_source()}: "
                         "constants must be float32 (np.float32(...) or a Python number)")
    if isinstance(value, (int, float, np.float32, np.integer)):
        return int(np.array([value], dtype=np.float32).view(np.uint32)[0])
    raise TraceError(f"unsupported operand {value!r} of type {type(value).__name__} in {what} at {_model_source()}")


def _uint32_bits(value, what):
    """A Python ``int`` or ``np.uint32`` operand of a uint32 operation, as its bits."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.uint32)):
        kind = "float32" if isinstance(value, (float, np.floating)) else type(value).__name__
        raise TraceError(f"'{what}' mixes uint32 and {kind} (constant {value!r}) at {_model_source()}: "
                         "reinterpret with as_uint()/as_float()")
    if not 0 <= int(value) < 2 ** 32:
        raise TraceError(f"uint32 constant {value!r} out of range [0, 2**32) in '{what}' at {_model_source()}")
    return int(value)


def _unsupported(what):
    def method(self, *args):
        raise TraceError(f"unsupported operation '{what}' at {_model_source()}: the datapath has "
                         "+, -, *, comparisons, &, |, ~, unary - and where() only "
                         "(uint32: + ^ & | == << >> rotl as_float lookup)")
    return method


class Traced:
    """A value of the graph being traced: float32, uint32 or, from comparisons, 1-bit."""

    __slots__ = ("graph", "index")
    __array_ufunc__ = None          # numpy must not absorb a Traced into an array operation

    def __init__(self, graph, index):
        self.graph = graph
        self.index = index

    @property
    def is_bool(self):
        return self.graph.nodes[self.index].is_bool

    @property
    def is_int(self):
        return self.graph.nodes[self.index].is_int

    @property
    def dtype(self):
        """``"float32"``, ``"uint32"`` or ``"bool"``."""
        return self.graph.nodes[self.index].dtype

    def _operand(self, other, what):
        if isinstance(other, Traced):
            if other.graph is not self.graph:
                raise TraceError(f"{what} mixes values of two different traces at {_model_source()}")
            return other.index
        if self.is_int:
            return self.graph.add("const", value=_uint32_bits(other, what), is_int=True)
        if isinstance(other, np.unsignedinteger):
            raise TraceError(f"'{what}' mixes float32 and uint32 (constant {other!r}) at {_model_source()}: "
                             "reinterpret with as_float()/as_uint()")
        return self.graph.add("const", value=_const_bits(other, what))

    def _float_op(self, op, a, b):
        for index in (a, b):
            if self.graph.nodes[index].is_bool:
                raise TraceError(f"{op} of a comparison result at {_model_source()}: use where(cond, a, b)")
        kinds = [self.graph.nodes[index].dtype for index in (a, b)]
        if kinds == ["uint32", "uint32"]:
            raise TraceError(f"'{op}' of uint32 values at {_model_source()}: uint32 has + ^ & | == << >> rotl")
        if "uint32" in kinds:
            raise TraceError(f"'{op}' mixes {kinds[0]} and {kinds[1]} at {_model_source()}: "
                             "reinterpret with as_float()/as_uint()")
        return Traced(self.graph, self.graph.add(op, (a, b), is_bool=op in ("lt", "le", "eq"),
                                                 source=_model_source()))

    def _int_op(self, op, a, b):
        for index in (a, b):
            if not self.graph.nodes[index].is_int:
                raise TraceError(f"'{op}' mixes uint32 and {self.graph.nodes[index].dtype} at {_model_source()}: "
                                 "reinterpret with as_uint()/as_float()")
        is_bool = op == "ieq"
        return Traced(self.graph, self.graph.add(op, (a, b), is_int=not is_bool, is_bool=is_bool,
                                                 source=_model_source()))

    def _shift_op(self, op, amount, what):
        if not self.is_int:
            raise TraceError(f"'{what}' of a {self.dtype} value at {_model_source()}: shifts need uint32")
        if isinstance(amount, Traced) or isinstance(amount, (bool, np.bool_)) or \
                not isinstance(amount, (int, np.integer)) or not 1 <= int(amount) <= 31:
            raise TraceError(f"'{what}' by {amount!r} at {_model_source()}: the amount must be a constant "
                             "integer in 1..31")
        return Traced(self.graph, self.graph.add(op, (self.index,), is_int=True, value=int(amount),
                                                 source=_model_source()))

    def _logic_op(self, op, *args):
        for index in args:
            if not self.graph.nodes[index].is_bool:
                raise TraceError(f"'{op}' needs comparison results, not float values, at {_model_source()}")
        return Traced(self.graph, self.graph.add(op, args, is_bool=True, source=_model_source()))

    # float32 arithmetic, evaluated exactly in the order Python calls these methods; uint32 + is mod 2^32
    def __add__(self, o):
        if self.is_int:
            return self._int_op("iadd", self.index, self._operand(o, "+"))
        return self._float_op("add", self.index, self._operand(o, "+"))

    def __radd__(self, o):
        if self.is_int:
            return self._int_op("iadd", self._operand(o, "+"), self.index)
        return self._float_op("add", self._operand(o, "+"), self.index)

    def __sub__(self, o): return self._float_op("sub", self.index, self._operand(o, "-"))
    def __rsub__(self, o): return self._float_op("sub", self._operand(o, "-"), self.index)
    def __mul__(self, o): return self._float_op("mul", self.index, self._operand(o, "*"))
    def __rmul__(self, o): return self._float_op("mul", self._operand(o, "*"), self.index)

    def __neg__(self):
        if self.is_int:
            raise TraceError(f"negation of a uint32 value at {_model_source()}: uint32 has + ^ & | == << >> rotl")
        if self.is_bool:
            raise TraceError(f"negation of a comparison result at {_model_source()}: use ~")
        return Traced(self.graph, self.graph.add("neg", (self.index,), source=_model_source()))

    # comparisons: a > b is b < a, a >= b is b <= a (same bits, same IEEE result)
    def __lt__(self, o): return self._float_op("lt", self.index, self._operand(o, "<"))
    def __le__(self, o): return self._float_op("le", self.index, self._operand(o, "<="))
    def __gt__(self, o): return self._float_op("lt", self._operand(o, ">"), self.index)
    def __ge__(self, o): return self._float_op("le", self._operand(o, ">="), self.index)
    def __eq__(self, o):
        if self.is_int:
            return self._int_op("ieq", self.index, self._operand(o, "=="))
        return self._float_op("eq", self.index, self._operand(o, "=="))
    __hash__ = object.__hash__

    # 1-bit logic on comparison results; bitwise logic and constant shifts on uint32 values
    def __and__(self, o):
        if self.is_int:
            return self._int_op("iand", self.index, self._operand(o, "&"))
        return self._logic_op("and", self.index, self._operand_bool(o, "&"))

    def __or__(self, o):
        if self.is_int:
            return self._int_op("ior", self.index, self._operand(o, "|"))
        return self._logic_op("or", self.index, self._operand_bool(o, "|"))

    def __xor__(self, o):
        if not self.is_int:
            raise TraceError(f"'^' of a {self.dtype} value at {_model_source()}: xor needs uint32 values")
        return self._int_op("xor", self.index, self._operand(o, "^"))

    __rand__ = __and__
    __ror__ = __or__
    __rxor__ = __xor__
    def __lshift__(self, o): return self._shift_op("shl", o, "<<")
    def __rshift__(self, o): return self._shift_op("shr", o, ">>")
    __rlshift__ = _unsupported("<< by a traced amount")
    __rrshift__ = _unsupported(">> by a traced amount")

    def __invert__(self):
        if self.is_int:
            raise TraceError(f"'~' of a uint32 value at {_model_source()}: write x ^ 0xFFFFFFFF")
        return self._logic_op("not", self.index)

    def _operand_bool(self, other, what):
        if isinstance(other, Traced) and other.is_int:
            raise TraceError(f"'{what}' mixes a comparison result and a uint32 value at {_model_source()}")
        if not isinstance(other, Traced):
            raise TraceError(f"'{what}' with a constant {other!r} at {_model_source()}: combine comparisons only")
        return self._operand(other, what)

    __truediv__ = __rtruediv__ = _unsupported("/")
    __floordiv__ = __rfloordiv__ = _unsupported("//")
    __mod__ = __rmod__ = _unsupported("%")
    __pow__ = __rpow__ = _unsupported("**")
    __abs__ = _unsupported("abs()")
    __ne__ = _unsupported("!= (write ~(a == b))")
    __float__ = _unsupported("float()")
    __int__ = __index__ = _unsupported("int()")

    def __bool__(self):
        raise TraceError(f"bool() of a traced value (a Python 'if', 'and', 'or', 'not' or chained comparison) at "
                         f"{_model_source()}: data-dependent control flow cannot be built; use where(cond, a, b)")


def where(cond, a, b):
    """``a`` where ``cond`` holds, else ``b``: ``np.where`` on arrays, a 2-way select in hardware."""
    traced = [v for v in (cond, a, b) if isinstance(v, Traced)]
    if not traced:
        f32 = lambda v: v if isinstance(v, (np.ndarray, np.unsignedinteger)) else np.float32(v)
        return np.where(cond, f32(a), f32(b))
    if not isinstance(cond, Traced) or not cond.is_bool:
        raise TraceError(f"where() condition must be a comparison result at {_model_source()}")
    branches = [v for v in (a, b) if isinstance(v, Traced)]
    t = branches[0] if branches else cond       # a constant branch takes the other branch's type
    args = (cond.index, t._operand(a, "where"), t._operand(b, "where"))
    kinds = {t.graph.nodes[index].dtype for index in args[1:]}
    if "bool" in kinds:
        raise TraceError(f"where() of comparison results at {_model_source()}: select float values")
    if len(kinds) > 1:
        raise TraceError(f"where() mixes uint32 and float32 branches at {_model_source()}")
    return Traced(t.graph, t.graph.add("where", args, is_int=kinds == {"uint32"}, source=_model_source()))


def rotl(x, amount):
    """``x`` rotated left by the constant ``amount`` (1..31): uint32 arrays or a traced uint32 (wires)."""
    if isinstance(x, Traced):
        return x._shift_op("rotl", amount, "rotl")
    x = np.asarray(x, dtype=np.uint32)
    return (x << np.uint32(amount)) | (x >> np.uint32(32 - amount))


def as_float(x):
    """The uint32 bits of ``x`` read as float32 (``ndarray.view``; wires in hardware)."""
    if isinstance(x, Traced):
        if not x.is_int:
            raise TraceError(f"as_float() of a {x.dtype} value at {_model_source()}: needs uint32")
        return Traced(x.graph, x.graph.add("as_float", (x.index,), source=_model_source()))
    return np.asarray(x, dtype=np.uint32).view(np.float32)


def as_uint(x):
    """The float32 bits of ``x`` read as uint32 (``ndarray.view``; wires in hardware)."""
    if isinstance(x, Traced):
        if x.dtype != "float32":
            raise TraceError(f"as_uint() of a {x.dtype} value at {_model_source()}: needs float32")
        return Traced(x.graph, x.graph.add("as_uint", (x.index,), is_int=True, source=_model_source()))
    return np.asarray(x, dtype=np.float32).view(np.uint32)


def _checked_table(table):
    """A :func:`lookup` table as a numpy array; ``TraceError`` for a dtype other than uint32 or
    float32, a count that is not a power of two (1 .. 2^16) or a table that is not one-dimensional."""
    array = np.asarray(table)
    if array.dtype not in (np.uint32, np.float32) or array.ndim != 1:
        raise TraceError(f"lookup table must be a 1-D numpy uint32 or float32 array, not {array.dtype} "
                         f"of shape {array.shape} at {_model_source()}")
    n = len(array)
    if n < 1 or n > 1 << 16 or n & (n - 1):
        raise TraceError(f"lookup table needs a power-of-two number of entries in 1..65536, not {n} "
                         f"at {_model_source()}")
    return array


def lookup(table, index):
    """``table[index mod len(table)]``: a constant table read at a uint32 index.

    ``table``: 1-D numpy uint32 or float32 array, a power-of-two length ``2^k`` (1 .. 65536); the
    result has its dtype. Only the low ``k`` bits of ``index`` address it (mod ``2^k``, so golden
    and hardware agree on every index). Golden: numpy indexing. Hardware: a ROM with a synchronous
    read port, one cycle (the ``rom`` node, :data:`~hw.dataflow.graph.INT_LATENCY`).
    """
    if isinstance(table, Traced) or (isinstance(table, (list, tuple)) and any(isinstance(v, Traced) for v in table)):
        raise TraceError(f"lookup() of a traced table at {_model_source()}: the table must be a constant array")
    table = _checked_table(table)
    if isinstance(index, Traced):
        if not index.is_int:
            raise TraceError(f"lookup() at a {index.dtype} index at {_model_source()}: the index must be uint32")
        bits = tuple(int(v) for v in table.view(np.uint32))
        node = index.graph.add("rom", (index.index,), is_int=table.dtype == np.uint32, value=bits,
                               source=_model_source())
        return Traced(index.graph, node)
    index = np.asarray(index)
    if index.dtype != np.uint32:
        raise TraceError(f"lookup() at a {index.dtype} index at {_model_source()}: the index must be uint32")
    return table[index & np.uint32(len(table) - 1)]


def trace(fn, inputs, static=(), uint32=()):
    """Trace ``fn`` into a :class:`~hw.dataflow.graph.Graph`.

    Parameters
    ----------
    fn : callable taking one list of values per input group, returning a dict of output groups
        (each a list of values, or one value).
    inputs : dict, input group name -> number of float32 values; passed to ``fn`` positionally.
    static : names of input groups that stay constant while the datapath runs (runtime parameters).
    uint32 : names of input groups of uint32 values (the others are float32).
    """
    unknown = sorted(set(uint32) - set(inputs))
    if unknown:
        raise ValueError(f"uint32 names unknown input groups {unknown!r}; the groups are {sorted(inputs)!r}")
    graph = Graph()
    args = []
    for group, count in inputs.items():
        indices = [graph.add("input", value=f"{group}[{k}]", static=group in static, is_int=group in uint32)
                   for k in range(count)]
        graph.inputs[group] = indices
        args.append([Traced(graph, i) for i in indices])
    outputs = fn(*args)
    if not isinstance(outputs, dict):
        raise TraceError(f"{getattr(fn, '__name__', fn)} must return a dict of output groups, not {type(outputs).__name__}")
    for group, values in outputs.items():
        values = list(values) if isinstance(values, (list, tuple)) else [values]
        indices = []
        for value in values:
            if not isinstance(value, Traced):
                value = Traced(graph, graph.add("const", value=_const_bits(value, f"output {group}")))
            if value.is_bool:
                raise TraceError(f"output {group} is a comparison result; outputs must be float32 "
                                 f"(use where(cond, 1.0, 0.0))")
            indices.append(value.index)
        graph.outputs[group] = indices
    return graph
