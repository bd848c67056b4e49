"""The dataflow graph a traced model becomes: a DAG of float32, uint32 and 1-bit operations."""

from dataclasses import dataclass, field

__all__ = ["Node", "Graph", "FLOAT_OPS", "COMPARE_OPS", "LOGIC_OPS", "CORE_OPS", "INT_OPS", "INT_LATENCY"]

#: Operations executed by a float core (see :mod:`hw.fp`), float32 operands.
FLOAT_OPS = ("add", "sub", "mul")
COMPARE_OPS = ("lt", "le", "eq")
CORE_OPS = FLOAT_OPS + COMPARE_OPS
#: Operations that are plain logic, no core and no latency: sign flip, 1-bit logic, 2-way select.
LOGIC_OPS = ("neg", "and", "or", "not", "where")
#: uint32 operations, plain logic without a float core (``value``: the constant shift or rotate
#: amount, 1..31): ``iadd`` (mod 2^32), ``xor``, ``iand``, ``ior``, ``shl``, ``shr`` (logical),
#: ``rotl``, ``ieq`` (uint32 equality, a 1-bit result), and the bit reinterpretations ``as_float``
#: (uint32 -> float32) and ``as_uint`` (float32 -> uint32), which are wires. Constant shifts and
#: rotates are wires too; ``xor``/``iand``/``ior`` are one LUT level, ``ieq`` an AND reduction.
#: ``where`` also selects between two uint32 values. ``rom`` reads a constant table (``value``: its
#: entries as a tuple of uint32 bit patterns, a power-of-two count ``2^k``; ``is_int``: uint32
#: entries, else float32) at the low ``k`` bits of its uint32 operand: a ROM with a synchronous read
#: port (:func:`~hw.dataflow.trace.lookup`).
INT_OPS = ("iadd", "xor", "iand", "ior", "shl", "shr", "rotl", "ieq", "as_float", "as_uint", "rom")
#: Cycles of the integer operations that are registered (the rest take none): a 32-bit adder
#: ends in a register, so a chain of ARX rounds is one adder plus one XOR per cycle; a ROM's read
#: port is synchronous (its data register is the block RAM's output register).
INT_LATENCY = {"iadd": 1, "rom": 1}


@dataclass(frozen=True)
class Node:
    """One value of the graph.

    Attributes
    ----------
    index : position in :attr:`Graph.nodes` (operands always have smaller indices).
    op : "input", "const", one of :data:`CORE_OPS`, :data:`LOGIC_OPS` or :data:`INT_OPS`.
    args : operand node indices, in order (``where``: condition, then, else).
    is_bool : 1-bit result (comparisons, logic on them) rather than float32.
    value : the input's name, the constant's uint32 bit pattern, a shift/rotate amount, or a ROM's
        entries (tuple of uint32 bit patterns).
    static : for inputs, whether the value stays constant while the datapath runs (runtime
        parameters): static inputs need no delay-balancing registers.
    source : ``file:line`` of the model code that created the node.
    is_int : uint32 result (:data:`INT_OPS` but ``as_float``, uint32 inputs and constants, a
        ``where`` between uint32 values) rather than float32.
    """

    index: int
    op: str
    args: tuple = ()
    is_bool: bool = False
    value: object = None
    static: bool = False
    source: str = ""
    is_int: bool = False

    @property
    def dtype(self):
        """``"bool"``, ``"uint32"`` or ``"float32"``."""
        return "bool" if self.is_bool else "uint32" if self.is_int else "float32"


@dataclass
class Graph:
    """A DAG in topological order, with named input groups and output groups."""

    nodes: list = field(default_factory=list)
    inputs: dict = field(default_factory=dict)     # group name -> list of node indices
    outputs: dict = field(default_factory=dict)    # group name -> list of node indices
    _consts: dict = field(default_factory=dict)

    def add(self, op, args=(), *, is_bool=False, value=None, static=False, source="", is_int=False):
        key = (value, is_int)                 # float32 1.0 and uint32 0x3F800000 are two constants
        if op == "const" and key in self._consts:
            return self._consts[key]
        node = Node(len(self.nodes), op, tuple(args), is_bool, value, static, source, is_int)
        self.nodes.append(node)
        if op == "const":
            self._consts[key] = node.index
        return node.index

    def op_counts(self):
        """Number of nodes per operation kind, inputs and constants excluded."""
        counts = {}
        for node in self.nodes:
            if node.op not in ("input", "const"):
                counts[node.op] = counts.get(node.op, 0) + 1
        return dict(sorted(counts.items()))
