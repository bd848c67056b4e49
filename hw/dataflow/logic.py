"""The logic and integer operations of a dataflow graph as hardware: one table for both compilers.

:data:`OPERATIONS` maps each of :data:`~hw.dataflow.graph.LOGIC_OPS` and the wire-or-adder
:data:`~hw.dataflow.graph.INT_OPS` (all but ``rom``, which is a memory: :func:`~.compile.rom_read`)
to the Amaranth expression of its result, from its operands (32-bit or 1-bit values) and the node's
constant ``value`` (a shift or rotate amount). The spatial compiler (:class:`~.compile.Datapath`)
and the folding one (:class:`~.fold.FoldedDatapath`) both build a node's value with
:func:`logic_value`; those in :data:`~hw.dataflow.graph.INT_LATENCY` they register. The NaN policy
(:func:`~.compile.may_carry_noncanonical_nan`) reads :data:`NAN_RESULT`. A new operation is one entry
here, and one in the golden semantics of :mod:`hw.dataflow.trace`.
"""

from amaranth.hdl import Cat, Const, Mux

from .graph import INT_OPS, LOGIC_OPS

__all__ = ["OPERATIONS", "NAN_RESULT", "logic_value"]

#: op -> f(args, value): the result as an Amaranth value (32 bits, or 1 for the 1-bit logic).
OPERATIONS = {
    "neg": lambda a, n: Cat(a[0][:31], ~a[0][31]),           # the sign flipped, NaNs included
    "and": lambda a, n: a[0] & a[1],
    "or": lambda a, n: a[0] | a[1],
    "not": lambda a, n: ~a[0],
    "where": lambda a, n: Mux(a[0], a[1], a[2]),
    "iadd": lambda a, n: (a[0] + a[1])[:32],                  # mod 2^32
    "xor": lambda a, n: a[0] ^ a[1],
    "iand": lambda a, n: a[0] & a[1],
    "ior": lambda a, n: a[0] | a[1],
    "shl": lambda a, n: Cat(Const(0, n), a[0][:32 - n]),
    "shr": lambda a, n: Cat(a[0][n:], Const(0, n)),           # logical
    "rotl": lambda a, n: a[0].rotate_left(n),
    "ieq": lambda a, n: a[0] == a[1],                         # 1 bit
    "as_float": lambda a, n: a[0],                            # bit reinterpretations: wires
    "as_uint": lambda a, n: a[0],
}
assert set(OPERATIONS) == set(LOGIC_OPS) | set(INT_OPS) - {"rom"}

#: The float32 results of these operations may be NaN patterns other than the canonical one: "any"
#: (``neg`` flips a NaN's sign, ``as_float`` is any bits), "choice" (``where``: one of its operands
#: 1 and 2). The other operations' results are 1-bit or uint32.
NAN_RESULT = {"neg": "any", "as_float": "any", "where": "choice"}


def logic_value(node, args):
    """The value of logic or integer ``node`` (not ``rom``) from its operands' values ``args``."""
    return OPERATIONS[node.op](args, node.value)
