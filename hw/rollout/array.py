"""The rollout array: P pipelines sharing runtime parameters, input buffers and one cost stream.

Host protocol (all on the rising clock edge, ``sync`` domain):

1. Register writes (``cfg_we``, ``cfg_addr``, ``cfg_data``): addresses ``0 .. nx-1`` the initial
   state x0, ``nx .. nx+np-1`` the cost parameters p, :attr:`RolloutArray.n_addr` the batch size N
   (see :mod:`.regfile`). Writing N announces a batch: it clears ``done`` and ``error`` and rewinds
   the input counters. An N outside 1 .. NMAX announces no batch: start is refused until a valid N.
2. Inputs: N beats on ``i_u``, one per rollout i = 0 .. N-1, each the rollout's whole input sequence
   (H * nu float32, u[i, 0] first; float32 word t * nu + c is input channel c at step t). The beat
   lands in all K stage banks of pipeline i mod P at once. ``i_u.ready`` is always high; beats
   beyond N are dropped and set error bit 1 (``ERR_OVERFLOW``).
3. ``start``: accepted in a cycle when idle, a valid N is announced and all its N inputs are
   loaded, and N is not being written in that same cycle; then ``busy`` rises and (rollout index,
   J) pairs leave on ``o_cost``, each rollout exactly once, in no fixed order. When all N have been
   transferred ``busy`` falls and ``done`` rises; the batch's inputs are consumed (a second start
   needs N announced and loaded again). Every cycle ``start`` is high and not accepted (while busy,
   before the inputs, without N, held high after the accepted cycle) sets error bit 0
   (``ERR_START``). Register writes or inputs while busy are ignored and set error bit 2
   (``ERR_BUSY``). Error bits are sticky until N is written.

Parameter settling: values the datapaths compute from parameters alone need
``settle_cycles`` (:attr:`hw.dataflow.Datapath.static_settle_cycles`, the larger of the rollout and
the terminal datapath) cycles after a write of p. A start accepted sooner **waits**: ``busy``
rises at once (so the host cannot change anything meanwhile), and the schedule begins when the
parameters have settled, at most ``settle_cycles`` cycles later. With ``settle_cycles == 0`` (the
quadrotor and the double integrator) nothing waits.

Static schedule (:mod:`.scheduler`): one phase (r in 0..L-1, s in 0..S-1) for every stage (folded
arrays: every ii-th cycle a slot, and a start waits up to ii - 1 cycles for the datapaths' phase,
see :mod:`.timing`). Costs land
in per-pipeline FIFOs that hold a whole batch, so back-pressure on ``o_cost`` never loses or
duplicates one (:mod:`.arbiter`).

Parts, composed here: :class:`~.regfile.RegisterFile` (x0, p, N), :class:`~.loader.InputLoader`
(beats -> banks), :class:`~.scheduler.Scheduler` (phase, feeds), :class:`~.arbiter.CostArbiter`
(FIFOs -> ``o_cost``); this module adds the batch state (busy, done, error).
"""

from amaranth.hdl import Cat, Module, Mux, Signal
from amaranth.lib import stream, wiring
from amaranth.lib.wiring import In, Out

from .arbiter import INDEX_BITS, CostArbiter, check_index_bits, output_layout
from .interfaces import index_bits
from .loader import InputLoader, beat_layout
from .regfile import ADDR_BITS, RegisterFile, check_address_bits
from .scheduler import Scheduler

__all__ = ["RolloutArray", "output_layout", "check_widths", "ERR_START", "ERR_OVERFLOW", "ERR_BUSY",
           "INDEX_BITS", "ADDR_BITS"]

ERR_START, ERR_OVERFLOW, ERR_BUSY = 1, 2, 4


def check_widths(cfg, nx, n_params):
    """Raise ``ValueError`` naming the numbers if NMAX or the register count exceed their fields."""
    check_index_bits(cfg.max_rollouts, cfg.pipelines)
    check_address_bits(nx, n_params)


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

    Raises
    ------
    ValueError
        If NMAX does not fit the 16-bit index of ``o_cost`` or the registers the 8-bit ``cfg_addr``.
    """

    def __init__(self, cfg, pipelines, nx, nu, n_params, loop_cycles, rollouts_per_pipeline, settle_cycles=0, ii=1):
        check_widths(cfg, nx, n_params)
        if len(pipelines) != cfg.pipelines:
            raise ValueError(f"{len(pipelines)} pipelines given for an array of P = {cfg.pipelines}")
        self.cfg = cfg
        self._pipes = pipelines
        self.nx, self.nu, self.n_params = nx, nu, n_params
        self.loop_cycles = loop_cycles
        self.rpp = rollouts_per_pipeline
        self.settle_cycles = settle_cycles
        self.ii = ii
        self.n_addr = nx + n_params
        self.idx_bits = index_bits(rollouts_per_pipeline)
        super().__init__({
            "cfg_we": In(1), "cfg_addr": In(ADDR_BITS), "cfg_data": In(32), "start": In(1),
            "i_u": In(stream.Signature(beat_layout(nu, cfg.horizon))),
            "o_cost": Out(stream.Signature(output_layout())),
            "busy": Out(1), "done": Out(1), "error": Out(3),
        })

    def elaborate(self, platform):
        m = Module()
        cfg, P, R = self.cfg, self.cfg.pipelines, self.rpp
        m.submodules.regs = regs = RegisterFile(self.nx, self.n_params, cfg.max_rollouts, self.settle_cycles)
        m.submodules.loader = loader = InputLoader(self.nu, cfg.horizon, P, R, cfg.max_rollouts)
        m.submodules.scheduler = sched = Scheduler(P, cfg.stage_size, self.loop_cycles, R, cfg.max_rollouts, self.ii)
        m.submodules.arbiter = arbiter = CostArbiter(P, self.idx_bits, cfg.max_rollouts)
        for q, pipe in enumerate(self._pipes):
            m.submodules[f"pipeline{q}"] = pipe

        # Batch state: busy from an accepted start to the last cost, done after it, sticky errors.
        busy, done, error = Signal(), Signal(), Signal(3)
        go, refused_start = Signal(), Signal()
        m.d.comb += [self.busy.eq(busy), self.done.eq(done), self.error.eq(error)]
        m.d.comb += go.eq(self.start & ~busy & (regs.n != 0) & loader.loaded_all & ~regs.announce)
        m.d.comb += refused_start.eq(self.start & ~go)
        with m.If(go):
            m.d.sync += [busy.eq(1), done.eq(0)]
        with m.If(arbiter.last):
            m.d.sync += [busy.eq(0), done.eq(1)]
        with m.If(regs.announce):
            m.d.sync += done.eq(0)
        events = Cat(refused_start, loader.overflow, regs.refused | loader.refused)   # ERR_START, _OVERFLOW, _BUSY
        m.d.sync += error.eq(Mux(regs.announce, 0, error) | events)

        # Host ports to the parts.
        m.d.comb += [regs.cfg_we.eq(self.cfg_we), regs.cfg_addr.eq(self.cfg_addr), regs.cfg_data.eq(self.cfg_data),
                     regs.lock.eq(busy), loader.lock.eq(busy), loader.n.eq(regs.n), loader.rewind.eq(regs.announce),
                     loader.consume.eq(arbiter.last), sched.go.eq(go), sched.run.eq(busy & regs.settled),
                     sched.n.eq(regs.n), arbiter.n.eq(regs.n), arbiter.clear.eq(go)]
        wiring.connect(m, wiring.flipped(self.i_u), loader.i_u)
        wiring.connect(m, arbiter.o_cost, wiring.flipped(self.o_cost))

        # Parts to the pipelines.
        wiring.connect(m, regs.params, *(pipe.params for pipe in self._pipes))
        wiring.connect(m, sched.sched, *(pipe.sched for pipe in self._pipes))
        for q, pipe in enumerate(self._pipes):
            wiring.connect(m, sched.feeds[q], pipe.feed)
            m.d.comb += [pipe.u.we.eq(loader.bank.we & (loader.target == q)), pipe.u.addr.eq(loader.bank.addr),
                         pipe.u.data.eq(loader.bank.data)]
            wiring.connect(m, pipe.o_cost, arbiter.i_costs[q])
        return m
