"""Folding compiler: a dataflow graph on a budget of shared float units, with a static schedule.

The same traced graph as :class:`~hw.dataflow.Datapath`, the same operations on the same operands
(so the same bits), but core operations share a few fully pipelined :mod:`hw.fp` cores, scheduled at
compile time by :func:`~hw.dataflow.modulo.modulo_schedule`. One input set enters every :attr:`ii`
cycles; the sets are independent (separate rollouts), so up to :attr:`interleave` of them are in
flight at once, interleaved in the units' pipelines.

Hardware, per the schedule:

- The phase ``0 .. ii-1``, free running from reset. An input set may enter (``i_valid``) only
  on a cycle where the phase is 0, i.e. ``k * ii`` cycles after reset; its outputs leave together,
  with ``o_valid``, :attr:`latency` cycles later. The phase is one-hot, and each unit has its own
  copy (``<unit>_phase``, ``ii`` flip-flops rotating; ``phase`` for values no unit reads), so no
  phase decode fans out over the whole datapath (the (8, 8, 1) quadrotor array with one shared
  binary counter had decode nets of 800-2,300 loads, the most congested nets nextpnr reported).
  The phase bits load only enable registers, one per multiplexer input and per storage chain
  (``<port>_en<j>``, ``n<i>_we``: high on the phases it is used, loaded from the phase bits one
  cycle early), and each enable drives its own gates.
- Per unit: one core (an ``addsub`` unit is an ``add`` core whose ``b`` sign a per-phase flag flips
  for ``sub``: IEEE ``a - b`` is ``a + (-b)``, NaNs canonical either way; a ``cmp`` unit holds one
  core per comparison the graph uses, its result picked by phase). Each operand port has a
  multiplexer over the values the unit reads: an AND-OR, each value gated by its enable registers,
  one per 8-bit lane (:data:`MUX_LANES`), each lane's loaded from its own phase ring (at most one
  is on, so no select is encoded: on ECP5 a binary select built from the phase bits cost the
  (8, 8, 1) quadrotor terminal 10,266 LUT4, 3,113 PFUMX and 1,491 L6MUX21, the AND-OR 6,557, 764
  and 54, cores included).
  A unit of latency ``L >= 1`` registers its operands after the multiplexers and holds a core of
  latency ``L - 1``: the unit's latency (so the schedule) is unchanged, and the multiplexer is
  timed to its own register instead of in series with the core's first section (on ECP5, the
  quadrotor rollout at (1, 1, 1) and the cores' maximum latencies: 58 MHz with the multiplexer
  feeding the core directly).
- Storage for live values, per reader: every value (unit result, input word, logic result) that a
  unit reads after the cycle it appears is captured, for that unit, in a chain of registers enabled
  once per ``ii`` cycles on the value's ready phase by that unit's own phase copy (a ring for its
  chains alone, ``<unit>_phase_w``, so no enable is shared with a multiplexer's); entry ``j``
  holds the value of the set that produced it ``j + 1`` strides ago, so a read ``d >= 1`` cycles
  after the value appeared taps entry ``(d - 1) // ii``. A value its reader last reads ``d_last``
  cycles late costs that reader ``ceil(d_last / ii)`` words: the registers of modulo variable
  expansion, with taps fixed at compile time (no rotating addresses). Each logic op and the outputs
  keep chains of their own the same way. Per reader, not one chain per value shared by every reader:
  a unit's multiplexers then read only its own registers, and what crosses the datapath is each
  producer's 32-bit result travelling once to each unit that reads it (the quadrotor rollout at
  (5, 5, 1), cores at their maximum latencies: 150 producer -> unit connections against 307 with
  shared chains, for 8,805 storage bits against 6,917). Registers rather than
  ``amaranth.lib.memory``: every tapped value is read on fixed phases, and most chains are 1-3 words
  long, too short for a memory to save anything over its addressing (see :attr:`storage_bits`).
- Logic and integer operations are dedicated logic on tapped values, reading them on the cycle the
  latest appears (``iadd`` ends in a register, one cycle, as in the spatial compiler; a ``rom`` is
  the spatial compiler's ROM, :func:`~hw.dataflow.compile.rom_read`, its synchronous read port the
  cycle, or a combinational port when its index is static), and stored like any value.

NaN policy as the spatial compiler's (:func:`~hw.dataflow.compile.may_carry_noncanonical_nan`): an
output that can carry a NaN other than ``0x7FC00000`` (an input passed through, ``-x``, a ``where``
of one) gets a combinational NaN guard; a NaN constant on an output becomes the canonical NaN.
"""

import operator
from functools import reduce

from amaranth.hdl import Cat, Const, Module, Mux, Signal, Value
from amaranth.lib import wiring

from hw.fp import make_core, resolve_latency
from hw.fp.float32 import CANONICAL_NAN, unpack

from .compile import DatapathSignature, datapath_members, drive_outputs, drive_valid, nan_guarded_outputs, rom_read
from .graph import CORE_OPS, INT_LATENCY
from .logic import logic_value
from .modulo import UNIT_KINDS, modulo_schedule

__all__ = ["FoldedDatapath", "MUX_LANES"]

#: Lanes of a 32-bit operand multiplexer, each with its own enable registers (see ``select`` in
#: :meth:`FoldedDatapath.elaborate`).
MUX_LANES = 4


def _histogram(counts):
    """count -> how many times it occurs, in increasing count."""
    counts = list(counts)
    return {c: counts.count(c) for c in sorted(set(counts))}


class FoldedDatapath(wiring.Component):
    """A traced graph folded onto a budget of shared units (see the module docstring).

    Parameters
    ----------
    graph : :class:`~hw.dataflow.graph.Graph`
    budget : mapping unit kind (``addsub``, ``mul``, ``cmp``) -> number of units; checked by
        :func:`~hw.dataflow.modulo.check_budget` (``ValueError`` naming a bad kind or count).
    latencies : dict, optional
        Core latency per op (``hw.fp`` defaults for the rest); ops sharing a unit need one latency.
    core_factory : callable ``(op, latency) -> component``, optional (default :func:`hw.fp.make_core`).
    ii : int, optional
        The initiation interval, at least the resource bound (default: the bound); see
        :func:`~hw.dataflow.modulo.modulo_schedule`.

    Attributes
    ----------
    Ports as :class:`~hw.dataflow.Datapath`: one ``In(ArrayLayout(32, n))`` per input group, one
    ``Out(...)`` per output group, ``i_valid`` / ``o_valid``.
    ii : int, cycles between input sets.   ii_bound : int, the resource bound it is compared with.
    latency : int, cycles from an input set to its outputs.
    interleave : int, input sets in flight at once, ``ceil(latency / ii)``.
    mux_bits : int, data inputs of the operand multiplexers (bits, summed over ports with > 1 source).
    select_bits : int, the multiplexers' enable terms (one per data input and lane of a port
        with > 1 source, :data:`MUX_LANES` lanes, and per comparison of a multi-op ``cmp`` unit)
        plus the ``sub`` flags' ``ii`` rows.
    units_used : dict kind -> units the schedule uses (a unit it never uses is not built).
    storage_bits : int, register bits holding live values (the valid line not included).
    chains : dict (producer node, reader) -> entries of the register chain that keeps that value
        for that reader (reader: a unit ``(kind, u)``, ``("logic", node)`` or ``"out"``).
    chain_owners : dict (producer node, reader) -> the unit whose phase enables that chain.
    operand_ports : dict (kind, unit, operand) -> (source keys, source index per phase or ``None``):
        what each operand multiplexer selects among (a live value ``(node, -1)``, or entry j of a
        chain ``((node, reader), j)``).
    schedule : :class:`~hw.dataflow.modulo.ModuloSchedule`.
    static_settle_cycles : 0; static inputs must stay constant while any set is in flight.
    """

    def __init__(self, graph, budget, latencies=None, core_factory=None, ii=None):
        self.graph = graph
        latencies = dict(latencies or {})
        self.latencies = {op: resolve_latency(op, latencies.pop(op, None)) for op in CORE_OPS}
        if latencies:
            raise ValueError(f"Unknown operations in latencies: {sorted(latencies)!r}")
        self._core_factory = core_factory or make_core
        self.schedule = s = modulo_schedule(graph, budget, self.latencies, ii)
        self.ii, self.ii_bound, self.latency, self.interleave = s.ii, s.ii_bound, s.latency, s.interleave
        self.static_settle_cycles = 0
        self._reads = self._plan_reads()
        self.chains = self._plan_storage()
        self.operand_ports = self._plan_ports()
        self.chain_owners = self._plan_owners()
        width = lambda i: 1 if graph.nodes[i].is_bool else 32
        self.storage_bits = sum(d * width(i) for (i, _), d in self.chains.items())
        self.mux_bits = sum(32 * len(srcs) for srcs, _ in self.operand_ports.values() if len(srcs) > 1)
        used = set(u for u in s.unit if u is not None)
        self.units_used = {kind: sum(1 for k, _ in used if k == kind) for kind in UNIT_KINDS}
        cmp_ops = len(self._cmp_ops())
        self.select_bits = (MUX_LANES * sum(len(srcs) for srcs, _ in self.operand_ports.values() if len(srcs) > 1)
                            + s.ii * self.units_used["addsub"]                     # the sub flag
                            + self.units_used["cmp"] * (cmp_ops if cmp_ops > 1 else 0))
        self.nan_guarded_outputs = nan_guarded_outputs(graph)
        super().__init__(DatapathSignature(datapath_members(graph), self.ii))

    # -- planning (pure Python) ------------------------------------------------------------------

    def _plan_reads(self):
        """(producer, cycle, reader) of every operand read: core ops at issue (reader: their unit
        ``(kind, u)``), logic and integer ops when evaluated (reader ``("logic", node)``), outputs at
        the latency (reader ``"out"``)."""
        s, reads = self.schedule, []
        for node in self.graph.nodes:
            if s.issue[node.index] is not None:
                reader = s.unit[node.index] or ("logic", node.index)
                reads += [(a, s.issue[node.index], reader) for a in node.args]
        reads += [(i, self.latency, "out") for idx in self.graph.outputs.values() for i in idx]
        return reads

    def _plan_storage(self):
        """(producer, reader) -> chain length: ``ceil(d_last / ii)`` for a value that reader last
        reads ``d_last`` cycles late (each reader keeps its own copy, see the module docstring)."""
        depth = {}
        for producer, cycle, reader in self._reads:
            r = self.schedule.ready[producer]
            if r is not None and cycle > r:
                key = (producer, reader)
                depth[key] = max(depth.get(key, 0), -(-(cycle - r) // self.ii))
        return depth

    def _source(self, producer, cycle, reader):
        """Key of where ``reader`` finds ``producer``'s value at ``cycle``: ``(producer, -1)`` live,
        ``((producer, reader), j)`` entry j of that reader's chain."""
        r = self.schedule.ready[producer]
        return (producer, -1) if r is None or cycle == r else ((producer, reader), (cycle - r - 1) // self.ii)

    def _plan_ports(self):
        """(kind, unit, operand) -> (source keys, source index per phase or ``None`` when idle).

        A unit's results read on the cycle they appear are one source, the unit's output, whichever
        node they belong to (keyed by the first such node): one multiplexer input, not one per node."""
        s, ports, on_output = self.schedule, {}, {}
        for kind, units in s.budget.items():
            for u in range(units):
                for k in range(2):
                    ports[kind, u, k] = ([], [None] * s.ii)
        for node in self.graph.nodes:
            if s.unit[node.index] is None:
                continue
            kind, u = s.unit[node.index]
            t = s.issue[node.index]
            for k, a in enumerate(node.args):
                srcs, table = ports[kind, u, k]
                key = self._source(a, t, (kind, u))
                if key[1] < 0 and s.unit[a] is not None:
                    key = on_output.setdefault(s.unit[a], key)
                if key not in srcs:
                    srcs.append(key)
                table[t % s.ii] = srcs.index(key)
        return ports

    def _plan_owners(self):
        """(producer, reader) -> the unit whose phase enables that chain: the reading unit, so a
        chain, its enable and the multiplexer it feeds sit together; for a logic op or the outputs
        the producing unit (``None``: an input, read by no unit)."""
        return {key: reader if reader != "out" and reader[0] != "logic" else self.schedule.unit[producer]
                for key in self.chains for producer, reader in [key]}

    def port_sources(self):
        """Per operand port (kind, unit, operand) with any source: ``(values, producers)``, the stored or
        live values its multiplexer selects among, and the distinct places they come from (a unit
        ``(kind, u)``, ``"input"``, ``"logic"`` or ``"const"``): the producers' results travel to
        the port, one 32-bit bus each, and the values are what the port's multiplexer is wide."""
        nodes, s = self.graph.nodes, self.schedule
        out = {}
        for port, (srcs, _) in self.operand_ports.items():
            if not srcs:
                continue
            producers = set()
            for key, _ in srcs:
                node = key if isinstance(key, int) else key[0]
                unit = s.unit[node]
                producers.add(unit if unit is not None else
                              {"input": "input", "const": "const"}.get(nodes[node].op, "logic"))
            out[port] = (len(srcs), len(producers))
        return out

    def _cmp_ops(self):
        return [op for op in UNIT_KINDS["cmp"] if op in self.graph.op_counts()]

    def report(self):
        """Fold figures: a dict, printable as is."""
        sources = self.port_sources().values()
        return {"ops": self.graph.op_counts(), "budget": dict(self.schedule.budget), "ii": self.ii,
                "ii_bound": self.ii_bound, "latency_cycles": self.latency, "interleave": self.interleave,
                "units_used": dict(self.units_used), "mux_bits": self.mux_bits, "select_bits": self.select_bits, "storage_bits": self.storage_bits,
                "core_latencies": dict(self.latencies), "nan_guarded_outputs": len(self.nan_guarded_outputs),
                "values_per_port": _histogram(v for v, _ in sources),
                "producers_per_port": _histogram(p for _, p in sources)}

    # -- hardware --------------------------------------------------------------------------------

    def elaborate(self, platform):
        m = Module()
        s, nodes, ii = self.schedule, self.graph.nodes, self.ii
        rings = {}

        def ring(owner, lane=0):
            """The one-hot phase of ``owner`` (a unit, or ``None`` for the rest) for one multiplexer
            lane (see :func:`select`), or for its storage chains (``lane`` ``"w"``): bit p high on
            phase p."""
            if (owner, lane) not in rings:
                if ii == 1:
                    rings[owner, lane] = Const(1, 1)
                else:
                    name = "phase" if owner is None else f"{owner[0]}{owner[1]}_phase"
                    suffix = "_w" if lane == "w" else f"_l{lane}" if lane else ""
                    rings[owner, lane] = r = Signal(ii, name=name + suffix, init=1)
                    m.d.sync += r.eq(r.rotate_left(1))
            return rings[owner, lane]

        live = [None] * len(nodes)            # per node, the signal carrying it on its ready cycle
        chains = {}
        memories = {}                         # ROMs by table, two read ports each

        def read(producer, cycle, reader):
            key, j = self._source(producer, cycle, reader)
            return live[key] if j < 0 else chains[key][j]

        def on_phases(name, phases, owner, lane=0):
            """A register high exactly on ``owner``'s phases ``phases``: loaded from the phase bits
            (of ``lane``'s ring) one cycle before (so a phase bit drives a few such registers, each
            driving its own gates, not every gate read on that phase: as direct enables, the phase
            bits of the (6, 6, 1) quadrotor were its most congested nets, 17 % of router2's overuse)."""
            if ii == 1:
                return Const(int(0 in phases), 1)
            phase = ring(owner, lane)
            reg = Signal(name=name, init=int(0 in phases))
            m.d.sync += reg.eq(Cat(*(phase[(p - 1) % ii] for p in phases)).any())
            return reg

        def select(target, rows, values, owner):
            """``target`` = ``values[rows[p]]`` on ``owner``'s phase ``p`` (0 where ``rows[p]`` is
            ``None``): an AND-OR of each value with its own enable registers (:func:`on_phases`).
            At most one enable is on; no select is encoded and decoded (a binary select built from
            the phase bits and a ``Switch`` on it cost the (8, 8, 1) terminal 2.3x the LUT4). A
            32-bit multiplexer is :data:`MUX_LANES` lanes of 8 bits, each with its own enable
            registers, loaded from its own copy of the phase ring (copies Yosys cannot merge):
            one enable driving all 32 bits' gates is a net spanning the whole port, and such enables
            were the most congested nets of the (5, 5, 1) quadrotor array (21 % of router2's
            first-iteration overuse)."""
            width = len(target)
            lanes = MUX_LANES if width % MUX_LANES == 0 else 1
            step = width // lanes
            for k in range(lanes):
                terms = []
                for j, value in enumerate(values):
                    on = on_phases(f"{target.name}_en{j}" + (f"_l{k}" if k else ""),
                                   [p for p, row in enumerate(rows) if row == j], owner, k)
                    terms.append(value[k * step:(k + 1) * step] & on.replicate(step))
                m.d.comb += target[k * step:(k + 1) * step].eq(reduce(operator.or_, terms))

        readers = {}
        for producer, reader in self.chains:
            readers.setdefault(producer, []).append(reader)

        def reader_name(reader):
            return reader if reader == "out" else f"l{reader[1]}" if reader[0] == "logic" else f"{reader[0]}{reader[1]}"

        def store(i):
            """Capture node ``i`` once per ``ii`` cycles, on its ready phase, into each reader's chain.
            The write enables come from a ring of their own (``<unit>_phase_w``): loaded from lane 0's,
            Yosys merged a chain's enable with a multiplexer input's on the same phases, and in the
            (4, 4, 1) quadrotor those lane-0 enables (69 loads on average, against 14 for the other
            lanes') were the most congested nets router2 left."""
            for reader in readers.get(i, ()):
                key, tag = (i, reader), f"n{i}_{reader_name(reader)}"
                regs = [Signal(len(live[i]), name=f"{tag}_s{j}", reset_less=True) for j in range(self.chains[key])]
                with m.If(on_phases(f"{tag}_we", [s.ready[i] % ii], self.chain_owners[key], "w")):
                    m.d.sync += [dst.eq(src) for dst, src in zip(regs, [live[i]] + regs[:-1])]
                chains[key] = regs

        def registered(name, value):
            reg = Signal(32, name=name, reset_less=True)
            m.d.sync += reg.eq(value)
            return reg

        def operands(core, lat, name, a, b):
            """Drive ``core``'s operands: through a register when the unit's latency ``lat`` >= 1."""
            if lat > 0:
                a, b = registered(f"{name}_a_r", a), registered(f"{name}_b_r", b)
            m.d.comb += [core.a.eq(a), core.b.eq(b), core.i_valid.eq(1)]

        used = set(unit for unit in s.unit if unit is not None)
        units = {}
        for (kind, u, k), (srcs, rows) in self.operand_ports.items():
            operand = Signal(32, name=f"{kind}{u}_{'ab'[k]}")
            units.setdefault((kind, u), []).append(operand)
        for group, indices in self.graph.inputs.items():
            port = getattr(self, group)
            for k, i in enumerate(indices):
                live[i] = Value.cast(port[k])
        cmp_ops = self._cmp_ops()
        results = {}
        for (kind, u), (a, b) in units.items():
            if (kind, u) not in used:
                continue                      # a unit the schedule never uses is not built
            lat = s.unit_latency[kind]
            if kind == "addsub":
                subs = self._phase_rows(kind, u, lambda op: op == "sub")
                flip = on_phases(f"addsub{u}_sub", [p for p, row in enumerate(subs) if row], (kind, u))
                core = self._core_factory("add", lat - (lat > 0))
                m.submodules[f"addsub{u}"] = core
                operands(core, lat, f"addsub{u}", a, Cat(b[:31], b[31] ^ flip))
                results[kind, u] = core.z
            elif kind == "mul":
                core = self._core_factory("mul", lat - (lat > 0))
                m.submodules[f"mul{u}"] = core
                operands(core, lat, f"mul{u}", a, b)
                results[kind, u] = core.z
            else:
                outs = []
                if lat > 0:                   # one operand register for all the unit's comparisons
                    a, b = registered(f"cmp{u}_a_r", a), registered(f"cmp{u}_b_r", b)
                for op in cmp_ops:
                    core = self._core_factory(op, lat - (lat > 0))
                    m.submodules[f"cmp{u}_{op}"] = core
                    m.d.comb += [core.a.eq(a), core.b.eq(b), core.i_valid.eq(1)]
                    outs.append(core.z)
                if len(outs) == 1:
                    results[kind, u] = outs[0]
                else:                         # the op issued latency cycles ago, by the phase now
                    lat = s.unit_latency[kind]
                    rows = [None] * ii
                    for i in range(len(nodes)):
                        if s.unit[i] == (kind, u):
                            rows[(s.issue[i] + lat) % ii] = cmp_ops.index(nodes[i].op)
                    z = Signal(name=f"cmp{u}_z")
                    select(z, rows, outs, (kind, u))
                    results[kind, u] = z
        for node in nodes:                    # values, in topological order, and their storage
            i = node.index
            if node.op == "const":
                live[i] = Const(node.value, 32)
            elif node.op in CORE_OPS:
                live[i] = results[s.unit[i]]
            elif node.op != "input":
                at = s.issue[i]
                args = [live[a] if at is None else read(a, at, ("logic", i)) for a in node.args]
                if node.op == "rom":
                    live[i] = rom_read(m, node, args[0], "comb" if at is None else "sync", memories)
                else:
                    live[i] = Signal(1 if node.is_bool else 32, name=f"n{i}_{node.op}", reset_less=True)
                    domain = m.d.sync if at is not None and INT_LATENCY.get(node.op) else m.d.comb
                    domain += live[i].eq(logic_value(node, args))
            store(i)
        for (kind, u, k), (srcs, rows) in self.operand_ports.items():   # operand multiplexers
            operand = units[kind, u][k]
            values = [live[n] if j < 0 else chains[n][j] for n, j in srcs]
            if len(values) == 1:
                m.d.comb += operand.eq(values[0])
            elif values:
                select(operand, rows, values, (kind, u))
        drive_outputs(m, self, lambda i, cycle: read(i, cycle, "out"), lambda out, group, k: Mux(unpack(out).is_nan, CANONICAL_NAN, out))
        drive_valid(m, self)
        return m

    def _phase_rows(self, kind, u, predicate):
        """Per phase, ``predicate(op)`` of the op unit ``(kind, u)`` issues then (``None`` when idle)."""
        rows = [None] * self.ii
        for node in self.graph.nodes:
            if self.schedule.unit[node.index] == (kind, u):
                rows[self.schedule.issue[node.index] % self.ii] = int(predicate(node.op))
        return rows
