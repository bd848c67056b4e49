"""Spatial compiler: a dataflow graph becomes a fully pipelined Amaranth datapath.

One float core per core operation, one input set accepted per cycle. Every operation starts when its
latest operand arrives (as soon as possible); earlier operands wait in delay lines inserted
automatically, one tapped line per producer, so each operation's operands arrive on the same cycle.
All outputs leave together, :attr:`Datapath.latency` cycles after their inputs, with ``o_valid``.
Static input groups (runtime parameters, constant while the datapath runs) and constants need no
delay lines; values computed only from them count as static too and are settled
:attr:`Datapath.static_settle_cycles` after the parameters change.

NaN policy: every output carries either a number or the canonical NaN ``0x7FC00000``, as the golden
model does (it canonicalises its outputs). Float cores return the canonical NaN already; an output
that may carry another NaN pattern (see :func:`may_carry_noncanonical_nan`: an input passed through,
``-x``, a ``where`` with such an operand) gets a NaN guard, combinational logic on the output port
(exponent all ones and fraction non-zero -> ``0x7FC00000``), which adds no cycle. A NaN constant on
an output is folded to the canonical NaN when compiled. uint32 outputs are bits, never guarded.

Integer operations (:data:`~hw.dataflow.graph.INT_OPS`) are plain logic: wires (constant shifts and
rotates, bit reinterpretations), one LUT level (``xor``/``iand``/``ior``) or a 32-bit adder ending in
a register (``iadd``, :data:`~hw.dataflow.graph.INT_LATENCY`), delay-balanced like the cores.
A table lookup (``rom``) is an ``amaranth.lib.memory.Memory`` used as a ROM with one synchronous
read port (one cycle, like ``iadd``), so Yosys may map it to block RAM (or LUTs when that is
smaller); two lookups of one table share one Memory (a read port each: block RAMs are
dual-port), and only the bit columns that vary between entries are stored (:func:`rom_read`).
"""

from amaranth.hdl import Cat, Const, Module, Mux, Signal, Value
from amaranth.lib import data, wiring
from amaranth.lib.memory import Memory
from amaranth.lib.wiring import In, Out

from hw.fp import is_nan_bits, make_core, resolve_latency
from hw.fp.float32 import CANONICAL_NAN, unpack

from .graph import CORE_OPS, FLOAT_OPS, INT_LATENCY
from .logic import NAN_RESULT, OPERATIONS, logic_value

__all__ = ["Datapath", "DatapathSignature", "schedule", "may_carry_noncanonical_nan", "rom_read"]


def may_carry_noncanonical_nan(graph):
    """Per node, whether its float32 value can be a NaN other than ``0x7FC00000``.

    Float-core results (``add``, ``sub``, ``mul``) cannot; inputs can (the host sends any bits);
    ``neg`` can (it flips the sign of a NaN too, canonical or not); ``where`` can when either choice
    can; a constant can when it is a non-canonical NaN; ``as_float`` can (any bits); a float32
    ``rom`` can when one of its entries is a non-canonical NaN. 1-bit and uint32 values are ``False``.
    """
    flags = []
    for node in graph.nodes:
        if node.is_bool or node.is_int or node.op in FLOAT_OPS:
            flags.append(False)
        elif node.op == "input" or NAN_RESULT.get(node.op) == "any":
            flags.append(True)
        elif node.op == "const":
            flags.append(bool(is_nan_bits(node.value)) and node.value != CANONICAL_NAN)
        elif NAN_RESULT.get(node.op) == "choice":
            flags.append(flags[node.args[1]] or flags[node.args[2]])
        elif node.op == "rom":
            flags.append(any(bool(is_nan_bits(v)) and v != CANONICAL_NAN for v in node.value))
        else:
            raise AssertionError(node.op)
    return flags


#: Read ports per ROM Memory: the block RAMs of both targets (xcup RAMB36E2/RAMB18E2, ECP5 DP16KD)
#: are dual-port. With more ports on one Memory Yosys maps the table to LUTs instead (four lookups of
#: the sampler's 2048 x 31-bit table: 0 block RAMs and 4,850 more LUTs than two Memories of two ports).
ROM_READ_PORTS = 2


def rom_read(m, node, index, domain="sync", memories=None):
    """The value of ``rom`` node ``node`` read at ``index`` (a 32-bit value; its low ``k`` bits
    address the ``2^k`` entries): a read port in ``domain`` (``"sync"``: one cycle, ``"comb"``:
    none, for a static index in the folded datapath) of a Memory holding the table.

    ``memories`` (a dict, one per datapath) lets up to :data:`ROM_READ_PORTS` lookups of one table
    share a Memory, a read port each: one dual-port block RAM serves two lookups (the four channels
    of a sampler need two copies of its table instead of four). Only the bit columns that differ
    between entries are stored (a float table of magnitudes has a constant sign bit); the constant
    columns are wires to 0 or 1."""
    entries = node.value
    varying = 0
    for v in entries:
        varying |= v ^ entries[0]
    columns = [b for b in range(32) if varying >> b & 1]
    data_out = [Const(entries[0] >> b & 1, 1) for b in range(32)]
    if columns:
        memories = {} if memories is None else memories
        memory, ports = memories.get(entries, (None, ROM_READ_PORTS))
        if ports == ROM_READ_PORTS:
            packed = [sum((v >> b & 1) << j for j, b in enumerate(columns)) for v in entries]
            memory, ports = Memory(shape=len(columns), depth=len(entries), init=packed), 0
            m.submodules[f"rom_{node.index}"] = memory
        memories[entries] = memory, ports + 1
        port = memory.read_port(domain=domain)
        address_bits = (len(entries) - 1).bit_length()
        if address_bits:
            m.d.comb += port.addr.eq(index[:address_bits])
        for j, b in enumerate(columns):
            data_out[b] = port.data[j]
    value = Signal(32, name=f"n{node.index}_rom")
    m.d.comb += value.eq(Cat(*data_out))
    return value


def schedule(graph, latencies):
    """When each node's value is available.

    Returns ``(ready, start, settle)``: per node the cycle its value is available (``None``: static,
    i.e. parameters and constants only) and the cycle it starts (``None`` for static nodes and
    leaves), and the cycles static values need to settle after a parameter change.
    ``latencies``: op -> core latency, for every core op in the graph.
    """
    ready, start, static_depth = [], [], []
    for node in graph.nodes:
        if node.op in ("input", "const"):
            ready.append(None if node.op == "const" or node.static else 0)
            start.append(None)
            static_depth.append(0)
            continue
        delay = latencies[node.op] if node.op in CORE_OPS else INT_LATENCY.get(node.op, 0)
        arg_ready = [ready[a] for a in node.args if ready[a] is not None]
        static_depth.append(max(static_depth[a] for a in node.args) + delay)
        if arg_ready:
            start.append(max(arg_ready))
            ready.append(start[-1] + delay)
        else:                                  # computed from parameters and constants only
            start.append(None)
            ready.append(None)
    settle = max((d for d, r in zip(static_depth, ready) if r is None), default=0)
    return ready, start, settle



def nan_guarded_outputs(graph):
    """``(group, k)`` of every output that may carry a non-canonical NaN and so gets the NaN guard
    (NaN constants are emitted canonical instead)."""
    noncanonical = may_carry_noncanonical_nan(graph)
    return tuple((g, k) for g, idx in graph.outputs.items() for k, i in enumerate(idx)
                 if noncanonical[i] and graph.nodes[i].op != "const")


class DatapathSignature(wiring.Signature):
    """A compiled datapath's ports (:func:`datapath_members`) and the phase its inputs must keep:
    ``ii``, 1 for a spatial datapath (an input set any cycle), or a folded one's initiation interval
    (its one-hot phase ring starts at phase 0 at reset and takes an input set only on phase 0, a
    multiple of ``ii`` cycles after reset). A black box of the module has the same signature, so
    the stage that drives it checks its own phase count against it (:func:`hw.rollout.phase.check_phase`)."""

    def __init__(self, members, ii=1):
        super().__init__(members)
        self.ii = ii


def datapath_members(graph):
    """Ports of a compiled datapath (spatial or folded): one ``ArrayLayout(32, n)`` per input and
    output group, named after it, plus ``i_valid`` / ``o_valid``.

    Raises ``ValueError`` naming a group that is both an input and an output, or named like a
    valid port (it would silently become one port driven twice)."""
    reserved = set(graph.inputs) & set(graph.outputs) | ({"i_valid", "o_valid"} & (set(graph.inputs) | set(graph.outputs)))
    if reserved:
        raise ValueError(f"datapath port group(s) {sorted(reserved)} name both an input and an output, or a "
                         f"valid port; rename them in the traced function")
    members = {g: In(data.ArrayLayout(32, len(idx))) for g, idx in graph.inputs.items()}
    members["i_valid"] = In(1)
    members.update({g: Out(data.ArrayLayout(32, len(idx))) for g, idx in graph.outputs.items()})
    members["o_valid"] = Out(1)
    return members


def drive_valid(m, datapath):
    """``o_valid``: ``i_valid`` through ``datapath.latency`` flip-flops (``valid_d1`` ..), so it marks
    the cycle the outputs of an input set appear (spatial and folded datapaths alike)."""
    valid = datapath.i_valid
    for stage in range(datapath.latency):
        reg = Signal(name=f"valid_d{stage + 1}")
        m.d.sync += reg.eq(valid)
        valid = reg
    m.d.comb += datapath.o_valid.eq(valid)


def drive_outputs(m, datapath, read, guard):
    """Drive every output port of a compiled datapath (spatial or folded) with ``read(node, cycle)``
    at its latency: a NaN constant as the canonical NaN, a guarded output through
    ``guard(value, group, k)`` (see :func:`nan_guarded_outputs`), the rest as they are."""
    nodes, guarded = datapath.graph.nodes, set(datapath.nan_guarded_outputs)
    for group, indices in datapath.graph.outputs.items():
        port = getattr(datapath, group)
        for k, i in enumerate(indices):
            out = read(i, datapath.latency)
            if nodes[i].op == "const" and not nodes[i].is_int and bool(is_nan_bits(nodes[i].value)):
                out = Const(CANONICAL_NAN, 32)
            elif (group, k) in guarded:
                out = guard(out, group, k)
            m.d.comb += port[k].eq(out)


class Datapath(wiring.Component):
    """A traced graph as a pipelined datapath.

    Parameters
    ----------
    graph : :class:`~hw.dataflow.graph.Graph`
    latencies : dict, optional
        Core latency per op (``hw.fp`` defaults for the rest).
    core_factory : callable ``(op, latency) -> component``, optional
        Builds each core (default :func:`hw.fp.make_core`); hierarchical emission passes one that
        instantiates an already emitted module by name.

    Attributes
    ----------
    One ``In(ArrayLayout(32, n))`` port per input group and one ``Out(...)`` per output group, named
    after the groups; ``i_valid`` / ``o_valid``.
    latency : int, cycles from inputs to outputs.
    balance_bits : int, register bits spent in delay lines.
    static_settle_cycles : int, cycles parameters need before results that depend on them are right.
    nan_guarded_outputs : tuple of ``(group, k)``, the outputs that get a NaN guard (module docstring).
    """

    def __init__(self, graph, latencies=None, core_factory=None):
        self.graph = graph
        latencies = dict(latencies or {})
        self.latencies = {op: resolve_latency(op, latencies.pop(op, None)) for op in CORE_OPS}
        if latencies:
            raise ValueError(f"Unknown operations in latencies: {sorted(latencies)!r}")
        self._core_factory = core_factory or make_core
        self._ready, self._start, settle = schedule(graph, self.latencies)
        out_ready = [self._ready[i] for idx in graph.outputs.values() for i in idx if self._ready[i] is not None]
        self.latency = max(out_ready, default=0)
        self.static_settle_cycles = settle
        self._taps = self._plan_delays()
        self.nan_guarded_outputs = nan_guarded_outputs(graph)
        self.balance_bits = sum((depth) * (1 if graph.nodes[p].is_bool else 32) for p, depth in self._taps.items())
        super().__init__(DatapathSignature(datapath_members(graph)))

    def _needed(self):
        """(producer, cycle) pairs: every operand read and every output, at the cycle it is read."""
        for node in self.graph.nodes:
            if self._start[node.index] is not None:
                for a in node.args:
                    yield a, self._start[node.index]
        for indices in self.graph.outputs.values():
            for i in indices:
                yield i, self.latency

    def _plan_delays(self):
        depth = {}
        for producer, cycle in self._needed():
            if self._ready[producer] is not None:
                d = cycle - self._ready[producer]
                if d > 0:
                    depth[producer] = max(depth.get(producer, 0), d)
        return depth

    @staticmethod
    def _nan_guard(m, value, name):
        """``value`` with any NaN replaced by ``0x7FC00000`` (combinational, no latency)."""
        guarded = Signal(32, name=f"{name}_nan_guarded")
        m.d.comb += guarded.eq(Mux(unpack(value).is_nan, CANONICAL_NAN, value))
        return guarded

    def report(self):
        """Op counts by kind, latency, balancing register bits: a dict, printable as is."""
        return {"ops": self.graph.op_counts(), "latency_cycles": self.latency,
                "balance_register_bits": self.balance_bits, "core_latencies": dict(self.latencies),
                "static_settle_cycles": self.static_settle_cycles,
                "nan_guarded_outputs": len(self.nan_guarded_outputs)}

    def elaborate(self, platform):
        m = Module()
        nodes = self.graph.nodes
        value = [None] * len(nodes)
        lines = {}
        memories = {}                              # ROMs by table, two read ports each

        def tap(producer, cycle):
            base = value[producer]
            if self._ready[producer] is None:
                return base
            d = cycle - self._ready[producer]
            chain = lines.setdefault(producer, [base])
            while len(chain) <= d:
                reg = Signal(len(base), name=f"n{producer}_d{len(chain)}", reset_less=True)
                m.d.sync += reg.eq(chain[-1])
                chain.append(reg)
            return chain[d]

        for group, indices in self.graph.inputs.items():
            port = getattr(self, group)
            for k, i in enumerate(indices):
                value[i] = Value.cast(port[k])
        for node in nodes:
            if node.op == "input":
                continue
            if node.op == "const":
                value[node.index] = Const(node.value, 32)
                continue
            begin = self._start[node.index]
            args = [tap(a, begin) for a in node.args]
            if node.op in CORE_OPS:
                core = self._core_factory(node.op, self.latencies[node.op])
                m.submodules[f"{node.op}_{node.index}"] = core
                m.d.comb += [core.a.eq(args[0]), core.b.eq(args[1]), core.i_valid.eq(1)]
                value[node.index] = core.z
            elif node.op in OPERATIONS:            # hw.dataflow.logic; iadd ends in a register (INT_LATENCY)
                result = logic_value(node, args)
                if INT_LATENCY.get(node.op):
                    result_r = Signal(32, name=f"n{node.index}_{node.op}", reset_less=True)
                    m.d.sync += result_r.eq(result)
                    result = result_r
                value[node.index] = result
            elif node.op == "rom":                 # synchronous read port (INT_LATENCY)
                value[node.index] = rom_read(m, node, args[0], memories=memories)
            else:
                raise AssertionError(node.op)
        drive_outputs(m, self, tap, lambda out, group, k: self._nan_guard(m, out, f"{group}_{k}"))
        drive_valid(m, self)
        return m
