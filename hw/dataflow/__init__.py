"""Write a model once, as plain Python over float32 values; get the golden model and the RTL from it.

Run on numpy float32 (and uint32) arrays, a model function is the golden model; run under
:func:`trace` it yields a :class:`Graph`; :class:`Datapath` compiles that graph to a pipelined Amaranth datapath of
:mod:`hw.fp` cores, one per operation; :class:`FoldedDatapath` folds it onto a budget of shared cores
with a static modulo schedule. See ``docs/dataflow.md`` for the operations and the evaluation-order
guarantee.
"""

from .graph import Graph, Node, CORE_OPS, LOGIC_OPS, INT_OPS
from .trace import Traced, TraceError, trace, where, rotl, as_float, as_uint, lookup
from .compile import Datapath, schedule
from .modulo import UNIT_KINDS, ModuloSchedule, check_budget, ii_bound, modulo_schedule, parse_budget
from .fold import FoldedDatapath

__all__ = ["Graph", "Node", "Traced", "TraceError", "trace", "where", "rotl", "as_float", "as_uint", "lookup",
           "Datapath", "schedule", "CORE_OPS", "LOGIC_OPS", "INT_OPS", "UNIT_KINDS", "ModuloSchedule",
           "check_budget", "parse_budget", "ii_bound", "modulo_schedule", "FoldedDatapath"]
