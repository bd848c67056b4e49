"""Assemble the component tree of a rollout array: datapaths, stages, pipelines, the array top.

One description serves both uses: :func:`hw.rollout.emit.build_array` passes an ``instance`` hook
that emits each distinct module once and returns black boxes of it (hierarchical Verilog), while
the default hook builds every component in place, so ``amaranth.sim`` can run the whole array
(:mod:`tests.test_array_protocol`).
"""

from dataclasses import dataclass

from hw.dataflow import CORE_OPS, Datapath, FoldedDatapath, ii_bound, modulo_schedule, schedule
from hw.dataflow.modulo import UNIT_KINDS
from hw.fp import core_name, make_core, resolve_latency
from hw.kernel import trace_stages
from hw.kernel.sampling import trace_sampled_stage
from hw.mppi.averager import Averager

from .array import RolloutArray, check_widths
from .interfaces import index_bits
from .pipeline import Pipeline
from .stage import RolloutStage
from .terminal import TerminalStage
from .timing import ArrayTiming, loop_cycles

__all__ = ["AssembledArray", "assemble_array", "array_timing", "stage_graphs", "inline"]


def inline(name, build, separate=False):
    """The default ``instance`` hook: a fresh component every time (no module sharing)."""
    return build()


@dataclass
class AssembledArray:
    """The array top and the numbers derived while building it."""

    array: RolloutArray
    rollout_latency: int          # datapath latency of one rollout iteration (cycles)
    terminal_latency: int
    loop_cycles: int              # L: stage recirculation period
    rollouts_per_pipeline: int    # R
    settle_cycles: int            # cycles parameters need after a write (static subexpressions)
    ii: int = 1                   # cycles between input sets of every datapath (1: spatial)
    averager: object = None       # the averaging unit (:class:`hw.mppi.averager.Averager`), on-chip averaging
    terminal_ii: int = 0          # the terminal datapath's II when slower than ``ii`` (0: ``ii``)

    @property
    def timing(self):
        """The :class:`~.timing.ArrayTiming` of this array."""
        cfg = self.array.cfg
        return ArrayTiming(cfg.pipelines, cfg.horizon, cfg.stage_size, self.ii, self.rollout_latency,
                           self.terminal_latency, self.settle_cycles, self.terminal_ii)


def _folded_ii(fold, *graphs):
    """The one initiation interval of a folded array's datapaths: the largest of their resource bounds."""
    return max(ii_bound(graph, fold.budget) for graph in graphs)


def budget_at(budget, graph, ii):
    """The units of ``budget`` that ``graph`` needs at initiation interval ``ii``: per kind,
    ``min(budget, ceil(ops / ii))`` (``ops`` of that kind in the graph; 0 when it has none).

    At the array's one II the datapath that does not set it needs fewer units than the budget (the
    quadrotor's terminal at (8, 8, 1), II 11: 3 mul and 3 addsub of 8), and so may the other kinds
    of the one that does (its 73 mul at II 11: 7 of 8): a unit built beyond these would idle, and
    costs a core, its operand multiplexers and their wiring. The resource bound stays <= ``ii``."""
    counts = graph.op_counts()
    return {kind: min(units, -(-sum(counts.get(op, 0) for op in UNIT_KINDS[kind]) // ii))
            for kind, units in budget.items()}


def terminal_ii(ii, stage_size, terminal_graph):
    """The terminal datapath's initiation interval behind folded stages at ``ii``: the smallest
    multiple ``q * ii`` at which one unit per kind suffices, with ``q <= S`` so that it keeps up
    with a stage's one rollout per ``S x ii`` cycles (the quadrotor at (5, 5, 1), II 17, S = 25:
    51, on 1 addsub, 1 mul and 1 cmp unit instead of 3, 2 and 1). ``ii`` itself when ``ii = 1``
    (spatial) or ``S = 1``."""
    if ii == 1:
        return 1
    one_each = ii_bound(terminal_graph, dict.fromkeys(UNIT_KINDS, 1))
    return ii * max(1, min(stage_size, -(-one_each // ii)))


def _compiler(cfg, rollout_graph, terminal_graph, latencies, core):
    """``(compile(graph, ii) -> datapath, ii)`` for ``cfg``: spatial, or folded on ``cfg.fold`` at
    ``ii``, the larger of the two graphs' resource bounds by default (see :func:`assemble_array`)."""
    fold = cfg.fold
    if fold is None:
        return lambda graph, ii=1: Datapath(graph, latencies, core_factory=core), 1
    ii = _folded_ii(fold, rollout_graph, terminal_graph)
    folded_latencies = {**fold.latencies, **(latencies or {})}
    return lambda graph, at=ii: FoldedDatapath(graph, budget_at(fold.budget, graph, at), folded_latencies,
                                               core_factory=core, ii=at), ii


def stage_graphs(cfg, model):
    """``(rollout_graph, terminal_graph)``: the graphs the array's datapaths are compiled from, the
    rollout step with its sampler (:func:`hw.kernel.sampling.trace_sampled_stage`) under on-chip sampling."""
    rollout_graph, terminal_graph = trace_stages(model)
    if cfg.sampling == "onchip":
        rollout_graph = trace_sampled_stage(model)
    return rollout_graph, terminal_graph


def array_timing(cfg, latencies=None):
    """The :class:`~.timing.ArrayTiming` of the array :func:`assemble_array` builds for ``cfg``, from the
    schedules of the same datapaths (:func:`stage_graphs`) alone: no component is built, well under a
    second for the quadrotor."""
    rollout_graph, terminal_graph = stage_graphs(cfg, cfg.build_model())
    if cfg.fold is None:
        resolved = {op: resolve_latency(op, (latencies or {}).get(op)) for op in CORE_OPS}
        figures = []
        for graph in (rollout_graph, terminal_graph):
            ready, _, settle = schedule(graph, resolved)
            figures.append((max((ready[i] for idx in graph.outputs.values() for i in idx if ready[i] is not None),
                                default=0), settle))
        ii, slower = 1, 0
    else:
        ii = _folded_ii(cfg.fold, rollout_graph, terminal_graph)
        folded = {**cfg.fold.latencies, **(latencies or {})}
        slower = _slower(ii, cfg.stage_size, terminal_graph)
        figures = [(modulo_schedule(graph, budget_at(cfg.fold.budget, graph, at), folded, at).latency, 0)
                   for graph, at in ((rollout_graph, ii), (terminal_graph, slower or ii))]
    (rollout, rollout_settle), (terminal, terminal_settle) = figures
    return ArrayTiming(cfg.pipelines, cfg.horizon, cfg.stage_size, ii, rollout, terminal,
                       max(rollout_settle, terminal_settle), slower)


def _slower(ii, stage_size, terminal_graph):
    """:attr:`~.timing.ArrayTiming.terminal_ii`: the terminal's II when slower than ``ii``, else 0."""
    at = terminal_ii(ii, stage_size, terminal_graph)
    return at if at > ii else 0


def assemble_array(cfg, model, latencies=None, instance=inline, name=None):
    """Build the array for ``cfg`` (shape) and ``model`` (a :class:`hw.kernel.Model`).

    ``instance(name, build, separate=False)`` returns the component of module ``name``; ``build()``
    makes a new one. ``name`` prefixes the module names (default ``model.name``; the emitter passes
    :attr:`hw.config.ArrayConfig.model_tag`, which carries the vehicle's hash). Widths are checked
    (:func:`~.array.check_widths`) before anything is built. With ``cfg.sampling == "onchip"`` the
    rollout datapath is the sampled graph (:func:`hw.kernel.sampling.trace_sampled_stage`) and the
    stage and pipeline modules are the on-chip ones (``..._onchip_..._p<P>``: they hold P). With
    ``cfg.averaging == "onchip"`` the array holds an averaging unit (module
    ``mppi_averager_h<H>_u<nu>_n<NMAX>``), spatial at ``latencies`` (the :mod:`hw.fp` defaults when
    ``None``) also in a folded array.

    Folded (``cfg.fold`` a :class:`hw.config.Fold`): both datapaths are
    :class:`~hw.dataflow.FoldedDatapath` on that budget, at one initiation interval (the larger of
    their resource bounds, so their phases agree; see :mod:`.timing`), except that with S > 1 the
    terminal is folded slower, at :func:`terminal_ii`, behind a FIFO. Their cores are at the fold's
    :attr:`~hw.config.Fold.latencies` (by default :data:`hw.fp.MAX_LATENCY`; ``latencies`` overrides
    per op): a folded design is built for the clock, and interleaving several rollouts in the shared
    units hides the latency, which costs only a longer loop, not throughput.
    """
    name = name or model.name
    check_widths(cfg, model.nx, model.params.size, model.nu)
    rollout_graph, terminal_graph = stage_graphs(cfg, model)
    onchip = cfg.sampling == "onchip"
    core = lambda op, latency: instance(core_name(op, latency), lambda: make_core(op, latency))
    compile_graph, ii = _compiler(cfg, rollout_graph, terminal_graph, latencies, core)

    def datapaths(graph, at):
        """The first datapath at II ``at`` (for its numbers) and a builder handing it out first, then fresh ones."""
        first = [compile_graph(graph, at)]
        return first[0], lambda: first.pop() if first else compile_graph(graph, at)

    slower = _slower(ii, cfg.stage_size, terminal_graph)
    rollout_dp, make_rollout_dp = datapaths(rollout_graph, ii)
    terminal_dp, make_terminal_dp = datapaths(terminal_graph, slower or ii)
    R = -(-cfg.max_rollouts // cfg.pipelines)
    S, K = cfg.stage_size, cfg.stages
    nx, nu, n_p = model.nx, model.nu, model.params.size
    idx = index_bits(R)
    settle = max(rollout_dp.static_settle_cycles, terminal_dp.static_settle_cycles)

    P = cfg.pipelines
    rollout_name = f"{name}_sampled_rollout_dp" if onchip else f"{name}_rollout_dp"
    suffix = f"_onchip_p{P}" if onchip else ""

    def make_stage():
        dp = instance(rollout_name, make_rollout_dp, separate=True)
        return RolloutStage(dp, rollout_dp.latency, nx, nu, n_p, S, R, ii, P if onchip else None)

    def make_terminal():
        dp = instance(f"{name}_terminal_dp", make_terminal_dp, separate=True)
        return TerminalStage(dp, terminal_dp.latency, nx, n_p, idx, slower or ii, ii, loop // ii)

    def make_pipeline():
        stages = [instance(f"{name}_stage_s{S}_r{R}{suffix}", make_stage) for _ in range(K)]
        terminal = instance(f"{name}_terminal_r{R}", make_terminal)
        return Pipeline(stages, terminal, nx, nu, n_p, idx, S, R, onchip)

    loop = loop_cycles(rollout_dp.latency, ii)
    pipes = [instance(f"{name}_pipeline_k{K}_s{S}_r{R}{suffix}", make_pipeline) for _ in range(cfg.pipelines)]
    averager = averager_module = None
    if cfg.averaging == "onchip":            # spatial, at the given (else default) latencies, even when folded
        averager = Averager(cfg.horizon, nu, cfg.max_rollouts, latencies, core_factory=core)
        averager_module = instance(f"mppi_averager_h{cfg.horizon}_u{nu}_n{cfg.max_rollouts}", lambda: averager)
    array = RolloutArray(cfg, pipes, nx, nu, n_p, loop, R, settle, ii, averager_module, align=max(ii, slower))
    return AssembledArray(array, rollout_dp.latency, terminal_dp.latency, loop, R, settle, ii, averager, slower)
