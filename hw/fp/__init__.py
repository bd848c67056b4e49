"""IEEE-754 binary32 cores (Amaranth) and their numpy reference semantics, side by side.

Every core is fully pipelined (one operand pair per cycle), its latency a constructor parameter, a
valid bit travelling with the data: each core is a chain of short sections, and the latency decides
which of the cuts between them hold a register (:mod:`.pipeline`). Arithmetic cores share one classify
step (:mod:`.float32`) and one set of shifters and round/pack pieces (:mod:`.rounding`). Policy: round to nearest even, subnormals in and
out, overflow to +-inf, every NaN result is the canonical ``0x7FC00000``.
"""

from .add import FloatAdd
from .mul import FloatMul
from .compare import FloatCompare, COMPARISONS
from .bits import CANONICAL_NAN, as_bits, as_float, canonicalize_nan, is_nan_bits, assert_no_flush_to_zero
from .reference import REFERENCE
from .pipeline import check_latency

__all__ = ["OPS", "DEFAULT_LATENCY", "MAX_LATENCY", "make_core", "core_name", "FloatAdd", "FloatMul", "COMPARISONS",
           "FloatCompare", "REFERENCE", "CANONICAL_NAN", "as_bits", "as_float", "canonicalize_nan",
           "is_nan_bits", "assert_no_flush_to_zero"]

#: Every core operation, in a fixed order.
OPS = ("add", "sub", "mul", "lt", "le", "eq")
#: Default latency (cycles) of each operation's core.
DEFAULT_LATENCY = {"add": 2, "sub": 2, "mul": 2, "lt": 1, "le": 1, "eq": 1}
#: Largest latency each operation's core accepts.
MAX_LATENCY = {"add": FloatAdd.MAX_LATENCY, "sub": FloatAdd.MAX_LATENCY, "mul": FloatMul.MAX_LATENCY,
               "lt": FloatCompare.MAX_LATENCY, "le": FloatCompare.MAX_LATENCY, "eq": FloatCompare.MAX_LATENCY}


def check_op(op):
    """Return ``op`` if it names a core operation, else raise ``ValueError`` naming it."""
    if op not in OPS:
        raise ValueError(f"Unknown float operation {op!r}; expected one of {', '.join(OPS)}")
    return op


def resolve_latency(op, latency=None):
    """The latency ``op``'s core will have: ``latency`` checked, or the default when ``None``."""
    check_op(op)
    if latency is None:
        return DEFAULT_LATENCY[op]
    return check_latency(latency, MAX_LATENCY[op], op)


def make_core(op, latency=None):
    """A new core for ``op`` (see :data:`OPS`) at ``latency`` cycles (``None``: the default)."""
    latency = resolve_latency(op, latency)
    if op in ("add", "sub"):
        return FloatAdd(latency, subtract=(op == "sub"))
    if op == "mul":
        return FloatMul(latency)
    return FloatCompare(op, latency)


def core_name(op, latency=None):
    """Deterministic Verilog module name of a core configuration, e.g. ``fp32_add_l2``."""
    return f"fp32_{op}_l{resolve_latency(op, latency)}"
