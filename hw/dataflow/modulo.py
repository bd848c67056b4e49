"""Modulo schedule of a dataflow graph onto a budget of shared, fully pipelined float units.

Pure Python, no hardware: :class:`~hw.dataflow.fold.FoldedDatapath` builds what this decides.

A budget gives a number of units per kind (:data:`UNIT_KINDS`): ``addsub`` units do ``add`` and
``sub``, ``mul`` units ``mul``, ``cmp`` units ``lt``/``le``/``eq``; ``neg``, ``and``, ``or``, ``not``
and ``where`` (and the integer ops) stay as dedicated logic. One input set (one rollout step) enters every ``ii`` cycles;
successive sets are independent, so the graph has no recurrence and a modulo reservation table
(``ii`` rows per kind, one column per unit) always admits every operation: placing the operations in
topological order, each at the first cycle at or after its operands' arrival whose row
``cycle mod ii`` still has a free unit of its kind, reaches the resource bound
``ii = max_k ceil(ops_k / units_k)`` exactly (a kind has ``ii * units_k >= ops_k`` slots, and a free
row is found within ``ii`` cycles).

Binding: of the free units in that row, the op goes to the one already reading most of its
operands' producers (a unit's result, an input word, a logic value; the lowest-numbered on a tie).
Which unit takes an op does not change which rows are full, so the issue cycles are those of any
binding; what it changes is the wiring, since every (producer, reading unit) pair is a 32-bit
connection across the datapath (:mod:`.fold` keeps storage per reader): the quadrotor rollout at
(5, 5, 1) has 126 such pairs, 150 with each op on the lowest free unit.
"""

from dataclasses import dataclass
from math import ceil

from .graph import CORE_OPS, INT_LATENCY

__all__ = ["UNIT_KINDS", "KIND_OF", "kind_counts", "check_budget", "parse_budget", "ii_bound", "ModuloSchedule", "modulo_schedule"]

#: Unit kinds of a folding budget and the core operations each executes.
UNIT_KINDS = {"addsub": ("add", "sub"), "mul": ("mul",), "cmp": ("lt", "le", "eq")}
#: Core operation -> the unit kind that executes it.
KIND_OF = {op: kind for kind, ops in UNIT_KINDS.items() for op in ops}
assert sorted(KIND_OF) == sorted(CORE_OPS)


def kind_counts(graph):
    """Core operations of ``graph`` per unit kind (every kind present, possibly 0)."""
    counts = dict.fromkeys(UNIT_KINDS, 0)
    for node in graph.nodes:
        if node.op in KIND_OF:
            counts[KIND_OF[node.op]] += 1
    return counts


def check_budget(budget, graph=None):
    """``budget`` as a dict kind -> units (every kind present), or ``ValueError`` naming the bad entry.

    ``budget`` is a mapping unit kind -> non-negative ``int`` (a missing kind has 0 units). With
    ``graph``, every kind the graph uses needs at least one unit.
    """
    if not hasattr(budget, "items"):
        raise ValueError(f"Folding budget must map unit kinds ({', '.join(UNIT_KINDS)}) to counts, "
                         f"not {budget!r}")
    checked = dict.fromkeys(UNIT_KINDS, 0)
    for kind, units in budget.items():
        if kind not in UNIT_KINDS:
            raise ValueError(f"Unknown unit kind {kind!r} in folding budget; expected one of "
                             f"{', '.join(UNIT_KINDS)}")
        if isinstance(units, bool) or not isinstance(units, int) or units < 0:
            raise ValueError(f"Units of kind {kind!r} must be a non-negative integer, not {units!r}")
        checked[kind] = units
    if graph is not None:
        for kind, ops in kind_counts(graph).items():
            if ops and not checked[kind]:
                raise ValueError(f"Folding budget has 0 {kind!r} units but the graph has {ops} "
                                 f"{'/'.join(UNIT_KINDS[kind])} operations")
    return checked


def parse_budget(text):
    """``"addsub=4,mul=4,cmp=1"`` -> ``{"addsub": 4, "mul": 4, "cmp": 1}`` (checked by :func:`check_budget`)."""
    budget = {}
    for item in str(text).split(","):
        kind, sep, count = item.partition("=")
        kind, count = kind.strip(), count.strip()
        if not sep or not kind:
            raise ValueError(f"Folding budget entry {item!r} in {text!r} is not KIND=UNITS "
                             f"(e.g. addsub=4,mul=4,cmp=1)")
        if kind in budget:
            raise ValueError(f"Unit kind {kind!r} given twice in folding budget {text!r}")
        try:
            budget[kind] = int(count)
        except ValueError:
            raise ValueError(f"Units of kind {kind!r} must be a non-negative integer, not {count!r}") from None
    return check_budget(budget)


def ii_bound(graph, budget):
    """The resource bound ``max_k ceil(ops_k / units_k)`` (at least 1)."""
    budget = check_budget(budget, graph)
    return max([1] + [ceil(ops / budget[kind]) for kind, ops in kind_counts(graph).items() if ops])


@dataclass(frozen=True)
class ModuloSchedule:
    """Where and when every node runs, for input sets entering every ``ii`` cycles.

    Attributes
    ----------
    ii : cycles between input sets (the achieved initiation interval).
    ii_bound : the resource bound ``max_k ceil(ops_k / units_k)``.
    budget : kind -> units.
    unit_latency : kind -> core latency (cycles) of that kind's units.
    issue : per node, the cycle (after its set entered) a core op issues on its unit or a logic or
        integer op reads its operands (``None``: inputs, constants, static nodes).
    unit : per node, ``(kind, unit number)`` for core ops, else ``None``.
    ready : per node, the cycle its value is available (``None``: static, i.e. parameters and
        constants only, readable at any time). Inputs are ready at 0; a logic or integer node when
        its latest operand is, plus :data:`~hw.dataflow.graph.INT_LATENCY` (``iadd`` is registered).
    latency : cycles from an input set to its outputs (the latest output's ready cycle).
    """

    ii: int
    ii_bound: int
    budget: dict
    unit_latency: dict
    issue: tuple
    unit: tuple
    ready: tuple
    latency: int

    @property
    def interleave(self):
        """Input sets in flight at once: ``ceil(latency / ii)``."""
        return -(-self.latency // self.ii)


def _unit_latencies(latencies, budget):
    """kind -> latency: the ops of one kind share a core, so they must have one latency."""
    result = {}
    for kind, ops in UNIT_KINDS.items():
        values = {op: latencies[op] for op in ops}
        if budget[kind] and len(set(values.values())) > 1:
            raise ValueError(f"Operations sharing a {kind!r} unit need one latency, not {values!r}")
        result[kind] = values[ops[0]]
    return result


def modulo_schedule(graph, budget, latencies, ii=None):
    """Schedule ``graph`` on ``budget`` (see :func:`check_budget`); ``latencies``: op -> core latency.

    Every core op is placed, in topological order, at the earliest cycle at or after its operands
    are ready whose reservation-table row still has a free unit of its kind. ``ii``: the initiation
    interval to schedule for, at least the resource bound (the default); a larger one has more rows,
    so every op still finds one (the array folds its terminal stage at the rollout stage's II).
    """
    budget = check_budget(budget, graph)
    unit_latency = _unit_latencies(latencies, budget)
    bound = ii_bound(graph, budget)
    if ii is None:
        ii = bound
    elif isinstance(ii, bool) or not isinstance(ii, int) or ii < bound:
        raise ValueError(f"Initiation interval must be an integer >= the resource bound {bound}, not {ii!r}")
    table = {kind: [[None] * units for _ in range(ii)] for kind, units in budget.items()}
    issue, unit, ready = [], [], []
    reads = {}                                        # (kind, unit) -> the producers it reads so far
    for node in graph.nodes:
        issue.append(None)
        unit.append(None)
        if node.op == "input":
            ready.append(None if node.static else 0)
            continue
        if node.op == "const":
            ready.append(None)
            continue
        arrivals = [ready[a] for a in node.args if ready[a] is not None]
        earliest = max(arrivals, default=0)
        if node.op not in KIND_OF:                    # logic and integer ops: dedicated, static if their operands are
            issue[-1] = earliest if arrivals else None
            ready.append(earliest + INT_LATENCY.get(node.op, 0) if arrivals else None)
            continue
        kind = KIND_OF[node.op]
        cycle = earliest
        while None not in table[kind][cycle % ii]:
            cycle += 1
        row = table[kind][cycle % ii]
        producers = {unit[a] or a for a in node.args if ready[a] is not None}
        column = max((c for c, n in enumerate(row) if n is None),
                     key=lambda c: (len(producers & reads.get((kind, c), set())), -c))
        row[column] = node.index
        reads.setdefault((kind, column), set()).update(producers)
        issue[-1], unit[-1] = cycle, (kind, column)
        ready.append(cycle + unit_latency[kind])
    outs = [ready[i] for idx in graph.outputs.values() for i in idx if ready[i] is not None]
    return ModuloSchedule(ii=ii, ii_bound=bound, budget=budget, unit_latency=unit_latency, issue=tuple(issue),
                          unit=tuple(unit), ready=tuple(ready), latency=max(outs, default=0))
