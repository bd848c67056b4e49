"""Build a compiled :class:`~hw.dataflow.Datapath` (or, with a folding budget, a
:class:`~hw.dataflow.FoldedDatapath`) for a simulator and stream vectors through it."""

from hw.emit import ModuleLibrary
from hw.fp import core_name, make_core
from hw.dataflow import Datapath, FoldedDatapath

from .runner import BUILD_ROOT, build, check_simulator
from .stream import stream_vectors

__all__ = ["hierarchical_datapath", "build_datapath", "run_datapath"]


def hierarchical_datapath(graph, name, latencies=None, budget=None, ii=None):
    """Compile ``graph`` with every core a black box of a once-emitted module; returns (datapath, library).

    ``budget``: ``None`` for the spatial datapath, else a folding budget (unit kind -> units);
    ``ii``: the folded datapath's initiation interval (default its resource bound).
    """
    library = ModuleLibrary()
    factory = lambda op, latency: library.instance(core_name(op, latency), lambda: make_core(op, latency))
    if budget is None:
        datapath = Datapath(graph, latencies, core_factory=factory)
    else:
        datapath = FoldedDatapath(graph, budget, latencies, core_factory=factory, ii=ii)
    library.emit_top(datapath, name)
    return datapath, library


def build_datapath(graph, name, simulator="verilator", latencies=None, budget=None):
    """Emit ``graph`` as module ``name`` (cores emitted once) and compile it; returns (datapath, runner, build_dir)."""
    check_simulator(simulator)
    datapath, library = hierarchical_datapath(graph, name, latencies, budget)
    sources = library.write(BUILD_ROOT / "verilog" / "stages" / name)
    build_dir = BUILD_ROOT / "sim" / simulator / name
    return datapath, build(simulator, sources, name, build_dir), build_dir


def run_datapath(graph, name, streamed, static, segment, simulator="verilator", latencies=None, budget=None):
    """Outputs of the RTL datapath compiled from ``graph``: dict output group -> (N, k) uint32.

    ``streamed``: group -> (N, k) uint32; ``static``: group -> (S, k) uint32 held per segment;
    ``segment``: (N,) non-decreasing static row of each vector. ``budget``: see :func:`hierarchical_datapath`
    (a folded datapath takes one vector every ``ii`` cycles).
    """
    datapath, runner, build_dir = build_datapath(graph, name, simulator, latencies, budget)
    outputs = {g: len(idx) for g, idx in graph.outputs.items()}
    return stream_vectors(runner, name, build_dir, inputs=streamed, outputs=outputs, latency=datapath.latency,
                          static=static, segment=segment, settle=datapath.static_settle_cycles + 1,
                          ii=1 if budget is None else datapath.ii)
