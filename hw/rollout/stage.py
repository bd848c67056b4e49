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

Input buffer bank: ``R`` words (``R`` rollouts per pipeline) of ``S * nu`` float32, word ``j``
holding u of local rollout ``j`` for this stage's S iterations (iteration ``s`` in float32 words
``s * nu .. s * nu + nu - 1``). The loader writes a whole word per beat through ``u``
(:class:`~.interfaces.BankWrite`); the stage reads word ``idx`` and picks iteration ``sched.step``.
"""

from amaranth.hdl import Module, Mux, Signal, unsigned
from amaranth.lib import data, wiring
from amaranth.lib.memory import Memory
from amaranth.lib.wiring import In, Out

from .interfaces import BankWrite, Schedule, Slot, index_bits, step_bits
from .phase import delay, phase_counter, strided_delay
from .timing import loop_cycles

__all__ = ["RolloutStage", "index_bits", "step_bits"]


class RolloutStage(wiring.Component):
    """A stage of size S around one rollout datapath.

    Parameters
    ----------
    datapath : component with ports ``x``, ``c``, ``u``, ``p``, ``i_valid`` -> ``x_next``,
        ``c_next``, ``o_valid`` (a compiled rollout graph, or a black box of one).
    latency : int, the datapath's latency in cycles.
    nx, nu, n_params : state, input and parameter counts.
    stage_size : S.
    rollouts_per_pipeline : R, rollouts one pipeline holds (the bank depth).
    ii : int, the datapath's initiation interval (1: spatial; see the module docstring).

    Attributes
    ----------
    up : In(:class:`~.interfaces.Slot`), the slot from the previous stage.
    dn : Out(:class:`~.interfaces.Slot`), the slot leaving the datapath, ``loop_cycles`` after it was taken.
    sched : In(:class:`~.interfaces.Schedule`).   u : In(:class:`~.interfaces.BankWrite`).
    p : In(ArrayLayout(32, n_params)), the cost parameters.
    loop_cycles : int, input register plus datapath latency: the recirculation period L.
    """

    def __init__(self, datapath, latency, nx, nu, n_params, stage_size, rollouts_per_pipeline, ii=1):
        self._datapath = datapath
        self.latency = latency
        self.ii = ii
        self.loop_cycles = loop_cycles(latency, ii)
        self.stage_size = stage_size
        self.depth = rollouts_per_pipeline
        self.idx_bits = index_bits(rollouts_per_pipeline)
        self._nu = nu
        super().__init__({
            "up": In(Slot(nx, self.idx_bits)), "dn": Out(Slot(nx, self.idx_bits)),
            "sched": In(Schedule(stage_size)), "u": In(BankWrite(self.idx_bits, nu * stage_size)),
            "p": In(data.ArrayLayout(32, n_params)),
        })

    def elaborate(self, platform):
        m = Module()
        m.submodules.datapath = dp = self._datapath
        m.submodules.bank = bank = Memory(shape=unsigned(32 * self._nu * self.stage_size), depth=self.depth, init=[])
        write = bank.write_port()
        read = bank.read_port(domain="sync")
        m.d.comb += [write.en.eq(self.u.we), write.addr.eq(self.u.addr), write.data.eq(self.u.data.as_value())]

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
        m.d.comb += read.addr.eq(sel["idx"])
        step_r = Signal.like(self.sched.step, reset_less=True)       # iteration of the registered slot
        m.d.sync += step_r.eq(self.sched.step)
        u_width = 32 * self._nu
        u = read.data.word_select(step_r, u_width) if self.stage_size > 1 else read.data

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
