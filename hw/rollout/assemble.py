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

from hw.bus.regmap import RegisterMap

from .array import RolloutArray, check_widths
from .interfaces import index_bits
from hw.layout import HostLayout
from .pipeline import Pipeline
from .stage import RolloutStage
from .terminal import TerminalStage
from .timing import ArrayTiming, MppiCycles

__all__ = ["AssembledArray", "MODULE_ROLES", "assemble_array", "array_timing", "stage_graphs", "inline"]


def inline(name, build, separate=False):
    """The default ``instance`` hook: a fresh component every time (no module sharing)."""
    return build()


#: What :attr:`AssembledArray.modules` names: the module of each part, by role.
MODULE_ROLES = ("rollout", "terminal", "stage", "terminal_stage", "pipeline", "averager", "array", "axi")


@dataclass(kw_only=True)
class AssembledArray:
    """The array top and every fact derived while building it: the one place a host, a test or a
    tool reads them from.

    array : the :class:`~.array.RolloutArray`.
    timing : :class:`~.timing.ArrayTiming` of exactly the datapaths built (on-chip sampling's sampled
        rollout graph included).
    layout : :class:`hw.layout.HostLayout`, the native register map, input beats and result words.
    regmap : :class:`hw.bus.RegisterMap`, the AXI register map of the same shape.
    modules : role (:data:`MODULE_ROLES`) -> module name; the averager's only with on-chip averaging.
    rollouts_per_pipeline : R = ceil(NMAX / P).
    averager : the averaging unit (:class:`hw.mppi.averager.Averager`; on-chip averaging), else ``None``.
    """

    array: RolloutArray
    timing: ArrayTiming
    layout: HostLayout
    regmap: RegisterMap
    modules: dict
    rollouts_per_pipeline: int
    averager: object = None

    @property
    def cfg(self):
        return self.array.cfg

    @property
    def ii(self):
        """Cycles between input sets of every datapath (1: spatial)."""
        return self.timing.ii

    @property
    def loop_cycles(self):
        """L, the stage recirculation period."""
        return self.timing.loop_cycles

    @property
    def rollout_latency(self):
        return self.timing.rollout_latency

    @property
    def settle_cycles(self):
        """The most a start waits for the parameters to settle after a write of p."""
        return self.timing.settle_cycles

    @property
    def terminal_ii(self):
        """The terminal datapath's II when slower than :attr:`ii`, else 0."""
        return self.timing.terminal_ii

    def batch_cycles(self, n):
        """Cycles from ``start`` to the last cost entering a FIFO, for a batch of ``n`` rollouts, at
        most (:meth:`~.timing.ArrayTiming.batch_cycles`: a folded array's start waits up to
        ``timing.align - 1`` cycles for the phase, included; a start right after a write of p up to ``settle_cycles``)."""
        return self.timing.batch_cycles(n)

    def mppi_cycles(self, n):
        """On-chip averaging: :class:`~.timing.MppiCycles` of a batch of ``n`` rollouts averaged on chip, from the
        cycle ``start`` is accepted to the first cycle ``done`` is high (the cycle after the last result
        word's transfer), with ``o_cost`` always ready; at most that for a folded array (its start
        waits 0 .. align - 1 cycles for the phase, counted as align - 1;
        :attr:`~.timing.ArrayTiming.align`).

        ``rollouts``: start to the N-th cost leaving the arbiter, which starts the unit
        (:meth:`~.timing.ArrayTiming.drain_cycles`: the static schedule's arrivals, queued one per cycle
        through the arbiter, :data:`~.timing.ARBITER_CYCLES` behind the FIFO at the earliest);
        ``averaging``: :meth:`hw.mppi.averager.Averager.cycles` (start to done; a batch without a
        finite cost takes n + 4); ``results``: the H * nu + 4 words, one per cycle.
        """
        if self.averager is None:
            raise ValueError(f"{self.modules['array']} has no averaging unit (averaging {self.cfg.averaging!r}); "
                             "mppi_cycles needs ArrayConfig(averaging='onchip')")
        rollouts = self.timing.drain_cycles(n)
        return MppiCycles(rollouts, self.averager.cycles(n), self.layout.result_words)

    def load_cycles(self, n):
        """Host cycles to load a batch of ``n`` on the native bus: every register word and input beat, one
        cycle each (:attr:`hw.layout.HostLayout.registers`, :meth:`hw.layout.HostLayout.input_beats`)."""
        return self.layout.registers + self.layout.input_beats(n)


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
    stage and pipeline modules are the on-chip ones (:func:`module_names`). With
    ``cfg.averaging == "onchip"`` the array holds an averaging unit, spatial at ``latencies`` (the
    :mod:`hw.fp` defaults when ``None``) also in a folded array. Returns the :class:`AssembledArray`.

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
    timing = ArrayTiming(cfg.pipelines, cfg.horizon, S, ii, rollout_dp.latency, terminal_dp.latency, settle, slower)
    loop = timing.loop_cycles
    P = cfg.pipelines
    modules = module_names(cfg, model, R, name)

    def make_stage():
        dp = instance(modules["rollout"], make_rollout_dp, separate=True)
        return RolloutStage(dp, rollout_dp.latency, nx, nu, n_p, S, R, ii, P if onchip else None)

    def make_terminal():
        dp = instance(modules["terminal"], make_terminal_dp, separate=True)
        return TerminalStage(dp, terminal_dp.latency, nx, n_p, idx, slower or ii, ii, loop // ii)

    def make_pipeline():
        stages = [instance(modules["stage"], make_stage) for _ in range(K)]
        terminal = instance(modules["terminal_stage"], make_terminal)
        return Pipeline(stages, terminal, nx, nu, n_p, idx, S, R, onchip)

    pipes = [instance(modules["pipeline"], make_pipeline) for _ in range(cfg.pipelines)]
    averager = averager_module = None
    if cfg.averaging == "onchip":            # spatial, at the given (else default) latencies, even when folded
        averager = Averager(cfg.horizon, nu, cfg.max_rollouts, latencies, core_factory=core)
        averager_module = instance(modules["averager"], lambda: averager)
    array = RolloutArray(cfg, pipes, nx, nu, n_p, loop, R, settle, ii, averager_module, align=timing.align)
    return AssembledArray(array=array, timing=timing, layout=array.layout, regmap=RegisterMap(cfg, nx, nu, n_p),
                          modules=modules, rollouts_per_pipeline=R, averager=averager)


def module_names(cfg, model, rollouts_per_pipeline, name=None):
    """Role (:data:`MODULE_ROLES`) -> module name of the array for ``cfg``: ``<name>_rollout_dp``
    (``_sampled_rollout_dp`` on chip), ``<name>_terminal_dp``, ``<name>_stage_s<S>_r<R>``,
    ``<name>_terminal_r<R>``, ``<name>_pipeline_k<K>_s<S>_r<R>`` (on-chip sampling: with
    ``_onchip_p<P>``, they hold P), ``mppi_averager_h<H>_u<nu>_n<NMAX>`` (on-chip averaging),
    ``mppi_array_<tag>`` and ``mppi_axi_<tag>``. ``name`` defaults to ``model.name``."""
    name = name or model.name
    S, K, R, onchip = cfg.stage_size, cfg.stages, rollouts_per_pipeline, cfg.sampling == "onchip"
    suffix = f"_onchip_p{cfg.pipelines}" if onchip else ""
    modules = {"rollout": f"{name}_sampled_rollout_dp" if onchip else f"{name}_rollout_dp",
               "terminal": f"{name}_terminal_dp", "stage": f"{name}_stage_s{S}_r{R}{suffix}",
               "terminal_stage": f"{name}_terminal_r{R}", "pipeline": f"{name}_pipeline_k{K}_s{S}_r{R}{suffix}",
               "array": f"mppi_array_{cfg.tag}", "axi": f"mppi_axi_{cfg.tag}"}
    if cfg.averaging == "onchip":
        modules["averager"] = f"mppi_averager_h{cfg.horizon}_u{model.nu}_n{cfg.max_rollouts}"
    return modules
