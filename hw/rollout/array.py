"""The rollout array: P pipelines sharing runtime parameters, input buffers and one cost stream.

Host protocol (all on the rising clock edge, ``sync`` domain):

1. Register writes (``cfg_we``, ``cfg_addr``, ``cfg_data``): addresses ``0 .. nx-1`` the initial
   state x0, ``nx .. nx+np-1`` the cost parameters p, ``n_addr`` the batch size N (the map:
   :class:`hw.layout.HostLayout`, :attr:`RolloutArray.layout`). Writing N announces a batch: it
   clears ``done`` and ``error`` and rewinds the input counters. An N outside 1 .. NMAX announces no batch: start is refused until a valid N.
2. Inputs: N rollouts i = 0 .. N-1 on ``i_u``, S beats each, one per iteration s = 0 .. S-1
   (:func:`~.loader.input_beats`): beat s holds K * nu float32, word k * nu + c input channel c at
   step k * S + s (with S = 1, the rollout's whole sequence, word t * nu + c at step t). A beat
   lands in all K stage banks of pipeline i mod P the cycle it arrives; ``i_u.ready`` is always
   high. Beats beyond N rollouts are dropped and set error bit 1 (``ERR_OVERFLOW``).
3. ``start``: accepted in a cycle when idle, a valid N is announced and all its N inputs are
   loaded, and N is not being written in that same cycle; then ``busy`` rises and (rollout index,
   J) pairs leave on ``o_cost``, each rollout exactly once, in no fixed order. When all N have been
   transferred ``busy`` falls and ``done`` rises; the batch's inputs are consumed (a second start
   needs N announced and loaded again). Every cycle ``start`` is high and not accepted (while busy,
   before the inputs, without N, held high after the accepted cycle) sets error bit 0
   (``ERR_START``). Register writes or inputs while busy are ignored and set error bit 2
   (``ERR_BUSY``). A beat in the cycle N is written is dropped (``ERR_OVERFLOW``). A cost or slot
   dropped at a full FIFO inside a pipeline sets error bit 3 (``ERR_LOST``): the FIFOs hold a
   whole batch, so it never happens in a design built here, and nothing is lost unseen if it does.
   A cost whose rollout index is not below the batch's N sets error bit 4 (``ERR_INDEX``; it is
   passed on, but not stored in the averaging unit, where it would overwrite another rollout's):
   the scheduler feeds only rollouts below N, so this too is a guard, not an expected event.
   Error bits are sticky until N is written; :data:`ERROR_NAMES` names them.

On-chip sampling (``cfg.sampling == "onchip"``): after N come the sampling registers (seed, batch,
sigma, u_min, u_max: ``sampling_addr`` onwards), and the batch's
inputs are **one** rollout's S beats on ``i_u``, the nominal sequence (same layout), which land in
every pipeline's stages; each stage draws its rollouts' inputs from it. A start needs those beats.

On-chip averaging (``cfg.averaging == "onchip"``, on-chip sampling too): after the sampling
registers come three averaging registers (``averaging_addr`` onwards):
AVG_ENABLE (bit 0), AVG_MODE (float32 ``hw.mppi.weights.MODE_NORMALIZED`` / ``MODE_LAMBDA``) and
AVG_TEMPERATURE (float32 h or lambda, as :func:`hw.mppi.weights.check_weighting` returns them). A
start takes AVG_ENABLE for its batch:

- 0: the batch runs as without the unit: N costs on ``o_cost`` (``costs_sampled`` works unchanged).
- 1: the costs go into the averaging unit (:class:`hw.mppi.averager.Averager`; ``o_cost`` is idle
  meanwhile), the N-th cost starts it with the batch's key and sigma / u_min / u_max (the sampling
  registers), the nominal of the batch's beats (kept in an H * nu * 32-bit register, each beat
  shifted in as it is taken), N, AVG_MODE and AVG_TEMPERATURE. When it is done, the ``H * nu + 4`` result words
  (:attr:`hw.layout.HostLayout.result_names`)
  leave on ``o_cost`` in the cost layout (word number k in the index field, the 32-bit word in the
  cost field), k in order: k = t * nu + c is u*[t, c], then J_min, J_max, the weight sum (float32
  bits) and the finite count (uint32). ``busy`` stays high until the last result word is
  transferred, then ``done`` rises. Back-pressure on ``o_cost`` holds the word (valid and payload
  stay) until taken. Cycles: :meth:`hw.rollout.assemble.AssembledArray.mppi_cycles`.

Parameter settling: values the datapaths compute from parameters alone need
``settle_cycles`` (:attr:`hw.dataflow.Datapath.static_settle_cycles`, the larger of the rollout and
the terminal datapath) cycles after a write of p. A start accepted sooner **waits**: ``busy``
rises at once (so the host cannot change anything meanwhile), and the schedule begins when the
parameters have settled, at most ``settle_cycles`` cycles later. With ``settle_cycles == 0`` (the
quadrotor and the double integrator) nothing waits.

Static schedule (:mod:`.scheduler`): one phase (r in 0..L-1, s in 0..S-1) for every stage (folded
arrays: every ii-th cycle a slot, and a start waits up to ii - 1 cycles for the datapaths' phase,
a slower terminal's II - 1 with one, see :mod:`.timing`). Costs land
in per-pipeline FIFOs that hold a whole batch, so back-pressure on ``o_cost`` never loses or
duplicates one (:mod:`.arbiter`).

Parts, composed here: :class:`~.regfile.RegisterFile` (x0, p, N), :class:`~.loader.InputLoader`
(beats -> banks), :class:`~.scheduler.Scheduler` (phase, feeds), :class:`~.arbiter.CostArbiter`
(FIFOs -> ``o_cost``), the averaging unit when there is one; this module adds the batch state
(busy, done, error) and, with on-chip averaging, the nominal register and the result words.
"""

from amaranth.hdl import Cat, Module, Mux, Signal
from amaranth.lib import stream, wiring
from amaranth.lib.wiring import In, Out

from .arbiter import INDEX_BITS, CostArbiter, check_index_bits, output_layout
from .interfaces import index_bits
from .loader import InputLoader, beat_layout
from hw.layout import CFG_ADDR_BITS, RESULT_SCALARS, HostLayout
from .regfile import RegisterFile
from .scheduler import Scheduler

__all__ = ["RolloutArray", "output_layout", "check_widths", "ERR_START", "ERR_OVERFLOW", "ERR_BUSY", "ERR_LOST", "ERR_INDEX",
           "ERROR_NAMES", "error_names",
           "INDEX_BITS", "CFG_ADDR_BITS"]

ERR_START, ERR_OVERFLOW, ERR_BUSY, ERR_LOST, ERR_INDEX = 1, 2, 4, 8, 16
#: The error bits of the ``error`` port, by mask (the same bits in every host's report).
ERROR_NAMES = {ERR_START: "ERR_START", ERR_OVERFLOW: "ERR_OVERFLOW", ERR_BUSY: "ERR_BUSY", ERR_LOST: "ERR_LOST",
               ERR_INDEX: "ERR_INDEX"}


def error_names(flags):
    """The names of the bits set in ``flags`` (the ``error`` port's value), e.g. ``"ERR_LOST"``."""
    return ", ".join(name for mask, name in ERROR_NAMES.items() if flags & mask) or "none"


def check_widths(cfg, nx, n_params, nu=0):
    """Raise ``ValueError`` naming the numbers if NMAX or the register count exceed their fields."""
    check_index_bits(cfg.max_rollouts, cfg.pipelines)
    HostLayout.of(cfg, nx, nu, n_params)


class RolloutArray(wiring.Component):
    """Top of the accelerator. See the module docstring for the host protocol.

    Parameters
    ----------
    cfg : :class:`hw.config.ArrayConfig`.
    pipelines : list of P pipeline components (or black boxes) with the :class:`~.pipeline.Pipeline` ports.
    nx, nu, n_params : model sizes.   loop_cycles : L, the stage recirculation period.
    rollouts_per_pipeline : R.
    settle_cycles : cycles the parameters need after a write before a batch may begin.
    ii : the datapaths' initiation interval (1: spatial; folded, see :mod:`.timing`).
    align : a start's first feed waits for a multiple of this many cycles (default ``ii``; a slower
        terminal's II, see :attr:`~.timing.ArrayTiming.align`).
    averager : the averaging unit (:class:`hw.mppi.averager.Averager` or a black box with its
        ports) when ``cfg.averaging == "onchip"``, else ``None``.

    Raises
    ------
    ValueError
        If NMAX does not fit the 16-bit index of ``o_cost`` or the registers the 8-bit ``cfg_addr``.
    """

    def __init__(self, cfg, pipelines, nx, nu, n_params, loop_cycles, rollouts_per_pipeline, settle_cycles=0, ii=1,
                 averager=None, align=None):
        check_widths(cfg, nx, n_params, nu)
        if len(pipelines) != cfg.pipelines:
            raise ValueError(f"{len(pipelines)} pipelines given for an array of P = {cfg.pipelines}")
        if (averager is not None) != (cfg.averaging == "onchip"):
            raise ValueError(f"an array with averaging {cfg.averaging!r} takes "
                             f"{'an' if cfg.averaging == 'onchip' else 'no'} averaging unit")
        self._averager = averager
        self.cfg = cfg
        self._pipes = pipelines
        self.nx, self.nu, self.n_params = nx, nu, n_params
        self.loop_cycles = loop_cycles
        self.rpp = rollouts_per_pipeline
        self.settle_cycles = settle_cycles
        self.ii = ii
        self.align = ii if align is None else align
        self.layout = HostLayout.of(cfg, nx, nu, n_params)
        self.idx_bits = index_bits(rollouts_per_pipeline)
        super().__init__({
            "cfg_we": In(1), "cfg_addr": In(CFG_ADDR_BITS), "cfg_data": In(32), "start": In(1),
            "i_u": In(stream.Signature(beat_layout(nu, cfg.stages))),
            "o_cost": Out(stream.Signature(output_layout())),
            "busy": Out(1), "done": Out(1), "error": Out(len(ERROR_NAMES)),
        })

    def elaborate(self, platform):
        m = Module()
        cfg, P, R = self.cfg, self.cfg.pipelines, self.rpp
        onchip = self.layout.onchip_sampling
        m.submodules.regs = regs = RegisterFile(self.layout, self.settle_cycles)
        m.submodules.loader = loader = InputLoader(self.nu, cfg.horizon, cfg.stage_size, P, R, cfg.max_rollouts,
                                                   1 if onchip else None)
        m.submodules.scheduler = sched = Scheduler(P, cfg.stage_size, self.loop_cycles, R, cfg.max_rollouts, self.ii,
                                                         self.align)
        m.submodules.arbiter = arbiter = CostArbiter(P, self.idx_bits, cfg.max_rollouts)
        for q, pipe in enumerate(self._pipes):
            m.submodules[f"pipeline{q}"] = pipe

        # Batch state: busy from an accepted start to the last cost, done after it, sticky errors.
        busy, done, error = Signal(), Signal(), Signal(len(ERROR_NAMES))
        go, refused_start = Signal(), Signal()
        m.d.comb += [self.busy.eq(busy), self.done.eq(done), self.error.eq(error)]
        m.d.comb += go.eq(self.start & ~busy & (regs.n != 0) & loader.loaded_all & ~regs.announce)
        m.d.comb += refused_start.eq(self.start & ~go)
        avg_on, batch_end = Signal(), Signal()      # this batch is averaged on chip; its last word leaves
        with m.If(go):
            m.d.sync += [busy.eq(1), done.eq(0)]
        with m.If(batch_end):
            m.d.sync += [busy.eq(0), done.eq(1)]
        with m.If(regs.announce):
            m.d.sync += done.eq(0)
        lost = Cat(pipe.lost for pipe in self._pipes).any()
        stray = Signal()                              # a cost of a rollout index >= N leaves the arbiter
        m.d.comb += stray.eq(arbiter.o_cost.valid & arbiter.o_cost.ready & (arbiter.o_cost.payload.index >= regs.n))
        events = Cat(refused_start, loader.overflow, regs.refused | loader.refused, lost, stray)   # ERR_START ..
        m.d.sync += error.eq(Mux(regs.announce, 0, error) | events)

        # Host ports to the parts.
        m.d.comb += [regs.cfg_we.eq(self.cfg_we), regs.cfg_addr.eq(self.cfg_addr), regs.cfg_data.eq(self.cfg_data),
                     regs.lock.eq(busy), loader.lock.eq(busy), loader.n.eq(regs.n), loader.rewind.eq(regs.announce),
                     loader.consume.eq(arbiter.last), sched.go.eq(go), sched.run.eq(busy & regs.settled),
                     sched.n.eq(regs.n), arbiter.n.eq(regs.n), arbiter.clear.eq(go)]
        wiring.connect(m, wiring.flipped(self.i_u), loader.i_u)
        if self._averager is None:
            m.d.comb += batch_end.eq(arbiter.last)
            wiring.connect(m, arbiter.o_cost, wiring.flipped(self.o_cost))
        else:
            self._elaborate_averaging(m, regs, loader, arbiter, go, avg_on, batch_end)

        # Parts to the pipelines.
        wiring.connect(m, regs.params, *(pipe.params for pipe in self._pipes))
        wiring.connect(m, sched.sched, *(pipe.sched for pipe in self._pipes))
        for q, pipe in enumerate(self._pipes):
            wiring.connect(m, sched.feeds[q], pipe.feed)
            mine = loader.bank.we if onchip else loader.bank.we & (loader.target == q)    # the nominal: all
            m.d.comb += [pipe.u.we.eq(mine), pipe.u.addr.eq(loader.bank.addr), pipe.u.data.eq(loader.bank.data)]
            if onchip:
                words = regs.sampling.as_value()
                m.d.comb += [pipe.sampling.key.eq(words[:64]), pipe.sampling.sp.eq(words[64:]), pipe.q.eq(q)]
            wiring.connect(m, pipe.o_cost, arbiter.i_costs[q])
        return m

    def _elaborate_averaging(self, m, regs, loader, arbiter, go, avg_on, batch_end):
        """The averaging unit between the arbiter and ``o_cost`` (module docstring, on-chip averaging)."""
        avg, nu, H = self._averager, self.nu, self.cfg.horizon
        m.submodules.averager = avg
        costs, out = arbiter.o_cost, self.o_cost
        S, K = self.cfg.stage_size, self.cfg.stages
        beats = Signal(32 * H * nu)                           # the nominal's S beats, beat s at words s * K * nu ..
        with m.If(loader.bank.we):
            m.d.sync += beats.eq(Cat(beats[32 * K * nu:], self.i_u.payload))
        step_word = lambda t, c: beats.word_select(((t % S) * K + t // S) * nu + c, 32)   # u[t, c]
        nominal = Cat(step_word(t, c) for t in range(H) for c in range(nu))
        with m.If(go):
            m.d.sync += avg_on.eq(regs.averaging[0][0])
        words = regs.sampling.as_value()
        m.d.comb += [avg.cost_we.eq(avg_on & costs.valid & (costs.payload.index < regs.n)),
                     avg.cost_idx.eq(costs.payload.index),
                     avg.cost_j.eq(costs.payload.cost), avg.start.eq(avg_on & arbiter.last),
                     avg.n.eq(regs.n), avg.mode.eq(regs.averaging[1]), avg.temperature.eq(regs.averaging[2]),
                     avg.key.eq(words[:64]), avg.sp.eq(words[64:]), avg.nominal.eq(nominal)]

        # Result words: from the unit's done (sticky, cleared at its start) to the last transfer.
        scalars = {"j_min": avg.j_min, "j_max": avg.j_max, "weight_sum": avg.weight_sum, "finite": avg.finite}
        results = [avg.u_star[k] for k in range(H * nu)] + [scalars[name] for name in RESULT_SCALARS]
        assert len(results) == self.layout.result_words
        waiting = Signal()                                    # the unit runs or its words are leaving
        k = Signal(range(len(results)))
        word = Signal(32)
        with m.Switch(k):                                     # the last word as the default: a full case
            for number, value in enumerate(results):
                with (m.Case(number) if number < len(results) - 1 else m.Default()):
                    m.d.comb += word.eq(value)
        sending = waiting & avg.done
        sent = sending & out.ready
        m.d.comb += [costs.ready.eq(Mux(avg_on, 1, out.ready)),
                     out.valid.eq(Mux(avg_on, sending, costs.valid)),
                     out.payload.index.eq(Mux(avg_on, k, costs.payload.index)),
                     out.payload.cost.eq(Mux(avg_on, word, costs.payload.cost)),
                     batch_end.eq(Mux(avg_on, sent & (k == len(results) - 1), arbiter.last))]
        with m.If(avg.start):
            m.d.sync += [waiting.eq(1), k.eq(0)]
        with m.If(sent):
            m.d.sync += k.eq(k + 1)
            with m.If(k == len(results) - 1):
                m.d.sync += [waiting.eq(0), k.eq(0)]
