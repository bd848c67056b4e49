"""One rollout stage: a compiled datapath that a group of rollouts recirculates through S times.

Cycle by cycle a stage takes a rollout slot either from upstream (``up``) or from its own output
(``dn``), as the schedule's ``take_up`` bit (shared by every stage of the array) says, registers it,
reads that rollout's input u from its bank of the on-chip input buffer, and runs one rollout
iteration x_{t+1} = F(x_t, u_t), c_{t+1} = c_t + L(x_t, u_t, R). The loop (input register +
datapath) takes :attr:`loop_cycles` = L cycles, so a stage holds L rollouts in flight; with S = 1
it is a plain pipeline stage and the recirculation multiplexer is not built.

Folded (``ii > 1``, a :class:`hw.dataflow.FoldedDatapath` of that initiation interval): the datapath
takes a slot only on its phase 0, so the loop is padded to ``L = ii * ceil((latency + 1) / ii)``
(:func:`~.timing.loop_cycles`) and holds ``L / ii`` rollouts, one every ``ii`` cycles. The padding
costs no wide delay line: the outputs are held in one register set, loaded when ``o_valid`` is high
(they are read ``L - 1 - latency < ii`` cycles later, before the next set's outputs), the valid bit
goes through ``L - 1 - latency`` flip-flops and the rollout index through ``L / ii`` registers
shifted once per ``ii`` cycles (:func:`~.phase.strided_delay`).

Input buffer bank: ``R * 2^b`` words of ``nu`` float32 (``R`` rollouts per pipeline, ``b`` =
:func:`~.interfaces.slice_bits` (S)), word ``j * 2^b + s`` holding u of local rollout ``j`` at
this stage's iteration ``s``. The loader writes one word per cycle through ``u``
(:class:`~.interfaces.BankWrite`, S cycles per beat); the stage reads word (``idx``, ``sched.step``)
of the slot it registers, so the bank's read port is the datapath's u, with no S-to-1 multiplexer
behind it (addresses s >= S of a non-power-of-two S are never used: 2^b / S of the bits, e.g.
32 / 25, for an address without a multiplier). The bank is built as memories one block RAM wide
(:func:`bank_lanes`), so no multiplexer sits behind its read ports either.

On-chip sampling (``pipelines`` given): the datapath is the sampled rollout graph
(:func:`hw.kernel.sampling.trace_sampled_stage`), which draws u = clip(nominal + sigma * eps, u_min,
u_max) itself. The bank is then S register words, this stage's S steps of the nominal (written by
the one nominal beat of the batch, word ``s`` at ``u.addr`` = s), and the datapath's counters are
the rollout's global index i = idx * P + ``q`` (``q``: the pipeline's index, a port so one stage
module serves every pipeline) and the step t = ``t0`` + s (``t0`` = k * S, tied by the pipeline),
both taken from the registered slot, so they travel with it.
"""

from amaranth.hdl import Cat, Module, Mux, Signal, unsigned
from amaranth.lib import data, wiring
from amaranth.lib.memory import Memory
from amaranth.lib.wiring import In, Out

from .interfaces import BankWrite, Sampling, Schedule, Slot, index_bits, slice_bits, step_bits
from .phase import check_phase, delay, phase_counter, strided_delay
from .timing import loop_cycles

__all__ = ["RolloutStage", "bank_lanes", "BLOCK_RAM_WIDTHS", "index_bits", "step_bits"]


#: Port widths of an 18-kbit block RAM by depth (ECP5 DP16KD; Xilinx RAMB18E2 alike): 16,384 x 1 ..
#: 512 x 36, the 9-bit multiples with their parity bits.
BLOCK_RAM_WIDTHS = {16384: 1, 8192: 2, 4096: 4, 2048: 9, 1024: 18, 512: 36}


def bank_lanes(width, depth):
    """``(lowest bit, width)`` of each memory of a ``width``-bit bank of ``depth`` words: the widest
    block RAM port at that depth (:data:`BLOCK_RAM_WIDTHS`), so each memory is one block RAM wide and
    its read data go straight to the datapath. One ``width``-bit memory is left to Yosys to tile: at
    the (4, 4, 1) quadrotor array's 8,192 x 128 bits it chose 2,048 x 9 (15 wide, 4 deep: 60 DP16KD)
    and a 4-to-1 multiplexer over the 60 read ports, 660 LUT4 among router2's congested nets in the
    middle of the datapath; as 64 memories of 8,192 x 2 it is 64 DP16KD and no multiplexer."""
    fits = [w for d, w in sorted(BLOCK_RAM_WIDTHS.items()) if depth <= d]
    lane = fits[0] if fits else 1                   # deeper than one block RAM: one bit wide, cascaded
    return [(lo, min(lane, width - lo)) for lo in range(0, width, lane)]


class RolloutStage(wiring.Component):
    """A stage of size S around one rollout datapath.

    Parameters
    ----------
    datapath : component with ports ``x``, ``c``, ``u``, ``p``, ``i_valid`` -> ``x_next``,
        ``c_next``, ``o_valid`` (a compiled rollout graph, or a black box of one).
    latency : int, the datapath's latency in cycles.
    nx, nu, n_params : state, input and parameter counts.
    stage_size : S.
    rollouts_per_pipeline : R, rollouts one pipeline holds (the bank holds R x 2^slice_bits(S) words).
    ii : int, the datapath's initiation interval (1: spatial; see the module docstring).
    pipelines : P for on-chip sampling (the datapath also has ports ``key``, ``ctr``, ``sp``), or
        ``None`` (host sampling).

    Attributes
    ----------
    up : In(:class:`~.interfaces.Slot`), the slot from the previous stage.
    dn : Out(:class:`~.interfaces.Slot`), the slot leaving the datapath, ``loop_cycles`` after it was taken.
    sched : In(:class:`~.interfaces.Schedule`).   u : In(:class:`~.interfaces.BankWrite`).
    p : In(ArrayLayout(32, n_params)), the cost parameters.
    loop_cycles : int, input register plus datapath latency (padded to a multiple of ``ii`` when
        folded): the recirculation period L.
    sampling : In(:class:`~.interfaces.Sampling`); q : In(16), the pipeline's index; t0 : In(24),
        the step of the stage's first iteration (on-chip sampling only).
    """

    def __init__(self, datapath, latency, nx, nu, n_params, stage_size, rollouts_per_pipeline, ii=1, pipelines=None):
        check_phase(datapath, ii, "rollout stage")
        self._datapath = datapath
        self.latency = latency
        self.ii = ii
        self.loop_cycles = loop_cycles(latency, ii)
        self.stage_size = stage_size
        self.depth = rollouts_per_pipeline
        self.idx_bits = index_bits(rollouts_per_pipeline)
        self._nu = nu
        self.pipelines = pipelines
        members = {
            "up": In(Slot(nx, self.idx_bits)), "dn": Out(Slot(nx, self.idx_bits)),
            "sched": In(Schedule(stage_size)), "u": In(BankWrite(self.idx_bits, stage_size, nu)),
            "p": In(data.ArrayLayout(32, n_params)),
        }
        if pipelines is not None:
            members.update({"sampling": In(Sampling(nu)), "q": In(16), "t0": In(24)})
        super().__init__(members)

    def elaborate(self, platform):
        m = Module()
        m.submodules.datapath = dp = self._datapath
        onchip = self.pipelines is not None
        S, u_width, b = self.stage_size, 32 * self._nu, slice_bits(self.stage_size)
        if onchip:                                  # the nominal of this stage's S steps, word s = step s
            nominal = [Signal(u_width, name=f"nominal{s}", reset_less=True) for s in range(S)]
            for s, word in enumerate(nominal):
                with m.If(self.u.we & (self.u.addr[:b] == s) if b else self.u.we):
                    m.d.sync += word.eq(self.u.data.as_value())
        else:                                       # the bank, one block RAM wide per memory (see bank_lanes)
            reads, data_in = [], self.u.data.as_value()
            for k, (lo, width) in enumerate(bank_lanes(u_width, self.depth << b)):
                m.submodules[f"bank{k}" if k else "bank"] = bank = Memory(shape=unsigned(width), depth=self.depth << b, init=[])
                write, read = bank.write_port(), bank.read_port(domain="sync")
                m.d.comb += [write.en.eq(self.u.we), write.addr.eq(self.u.addr), write.data.eq(data_in[lo:lo + width])]
                reads.append(read)

        fields = ("x", "c", "valid", "idx")
        if self.stage_size == 1:
            sel = {f: getattr(self.up, f) for f in fields}
        else:
            take = self.sched.take_up
            sel = {f: Mux(take, getattr(self.up, f), getattr(self.dn, f)) for f in ("c", "valid", "idx")}
            sel["x"] = Mux(take, self.up.x.as_value(), self.dn.x.as_value())
        x_r = Signal(len(self.up.x.as_value()), reset_less=True)
        c_r = Signal(32, reset_less=True)
        idx_r = Signal(self.idx_bits, reset_less=True)
        valid_r = Signal()
        m.d.sync += [x_r.eq(sel["x"]), c_r.eq(sel["c"]), idx_r.eq(sel["idx"]), valid_r.eq(sel["valid"])]
        step_r = Signal.like(self.sched.step, reset_less=True)       # iteration of the registered slot
        m.d.sync += step_r.eq(self.sched.step)
        if onchip:
            u = Cat(*nominal).word_select(step_r, u_width) if S > 1 else nominal[0]
            m.d.comb += [dp.key.eq(self.sampling.key), dp.sp.eq(self.sampling.sp),
                         dp.ctr[0].eq(idx_r * self.pipelines + self.q), dp.ctr[1].eq(self.t0 + step_r)]
        else:                                       # the registered slot's word: (idx, step) now
            m.d.comb += [read.addr.eq(Cat(self.sched.step[:b], sel["idx"])) for read in reads]
            u = Cat(*(read.data for read in reads))

        m.d.comb += [dp.x.eq(x_r), dp.c.eq(c_r), dp.u.eq(u), dp.p.eq(self.p), dp.i_valid.eq(valid_r)]
        if self.ii > 1:
            self._folded_outputs(m, dp, idx_r)
            return m
        idx = idx_r
        for k in range(self.latency):             # the rollout index travels beside the datapath
            reg = Signal(self.idx_bits, name=f"idx_d{k + 1}", reset_less=True)
            m.d.sync += reg.eq(idx)
            idx = reg
        m.d.comb += [self.dn.x.eq(dp.x_next), self.dn.c.eq(dp.c_next), self.dn.valid.eq(dp.o_valid),
                     self.dn.idx.eq(idx)]
        return m

    def _folded_outputs(self, m, dp, idx_r):
        """``dn`` of a folded stage: the outputs ``pad`` cycles after they leave the datapath."""
        pad = self.loop_cycles - 1 - self.latency
        x, c = dp.x_next.as_value(), dp.c_next
        if pad:
            x_h = Signal(len(x), name="x_hold", reset_less=True)
            c_h = Signal(32, name="c_hold", reset_less=True)
            with m.If(dp.o_valid):
                m.d.sync += [x_h.eq(x), c_h.eq(c)]
            x, c = x_h, c_h
        entering = phase_counter(m, self.ii) == 0
        m.d.comb += [self.dn.x.eq(x), self.dn.c.eq(c), self.dn.valid.eq(delay(m, dp.o_valid, pad, "valid_pad")),
                     self.dn.idx.eq(strided_delay(m, idx_r, entering, self.ii, self.loop_cycles - 1, "idx"))]
