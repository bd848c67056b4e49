"""One pipeline: K rollout stages in a chain, the terminal stage, and a cost FIFO.

An input beat writes one rollout's input sequence, u[t] for t = 0 .. H-1, into the K stage banks
over S cycles (``u``, one iteration per cycle): in cycle s, stage k receives step k*S + s (words
k*nu .. of ``u.data``).

Every rollout of a pipeline enters stage 0 (``feed``) with the initial state x0 and cost 0; after K
stages of S iterations each (H = K * S) the terminal stage adds phi(x_H). Costs wait in a FIFO that
holds a whole batch of this pipeline (R entries), so output back-pressure never stalls the static
schedule and no cost is lost. (It has R + 1 entries: ``SyncFIFOBuffered`` keeps depth - 1 of them
in an inner FIFO that refuses a write while full, even when its output register is free, so with
depth R a second write right after the first is dropped when R = 2.)

On-chip sampling (``onchip``): the beat is the nominal sequence, split over the stages the same way;
the pipeline also takes the sampling parameters (``sampling``) and its own index ``q`` (a port, so
one pipeline module serves every pipeline), and ties stage k's first step ``t0`` to k * S.
"""

from amaranth.hdl import Module
from amaranth.lib import stream, wiring
from amaranth.lib.fifo import SyncFIFOBuffered
from amaranth.lib.wiring import In, Out

from .interfaces import BankWrite, Feed, Params, Sampling, Schedule, cost_layout

__all__ = ["Pipeline", "cost_layout"]


class Pipeline(wiring.Component):
    """K stages + terminal + FIFO.

    Parameters
    ----------
    stages : list of K stage components (or black boxes) with the :class:`~.stage.RolloutStage` ports.
    terminal : a :class:`~.terminal.TerminalStage` (or black box).
    nx, nu, n_params, idx_bits, stage_size : port shapes.   fifo_depth : R, the costs the FIFO must hold.
    onchip : bool, on-chip sampling (stages with ``sampling``, ``q``, ``t0`` ports).

    Attributes
    ----------
    params : In(:class:`~.interfaces.Params`).   feed : In(:class:`~.interfaces.Feed`).
    sched : In(:class:`~.interfaces.Schedule`).
    u : In(:class:`~.interfaces.BankWrite`), one iteration of every stage (K * nu float32) per cycle.
    o_cost : Out(stream.Signature(cost_layout(idx_bits))), local rollout index and J.
    lost : Out(1), a cost (or, in a slower terminal, a slot) was dropped at a full FIFO this cycle:
        never with the FIFO sizes built here, flagged all the same (the array's ``ERR_LOST``).
    sampling : In(:class:`~.interfaces.Sampling`); q : In(16), this pipeline's index (on-chip sampling only).
    """

    def __init__(self, stages, terminal, nx, nu, n_params, idx_bits, stage_size, fifo_depth, onchip=False):
        self._stages = stages
        self._terminal = terminal
        self._fifo_depth = fifo_depth
        self._stage_size = stage_size
        self.onchip = onchip
        members = {
            "params": In(Params(nx, n_params)), "feed": In(Feed(idx_bits)), "sched": In(Schedule(stage_size)),
            "u": In(BankWrite(idx_bits, stage_size, nu * len(stages))),
            "o_cost": Out(stream.Signature(cost_layout(idx_bits))), "lost": Out(1),
        }
        if onchip:
            members.update({"sampling": In(Sampling(nu)), "q": In(16)})
        super().__init__(members)

    def elaborate(self, platform):
        m = Module()
        stages, term = self._stages, self._terminal
        for k, stage in enumerate(stages):
            m.submodules[f"stage{k}"] = stage
        m.submodules.terminal = term
        first = stages[0].up
        m.d.comb += [first.x.eq(self.params.x0), first.c.eq(0), first.valid.eq(self.feed.valid),
                     first.idx.eq(self.feed.idx)]
        for a, b in zip(stages, stages[1:] + [term]):
            wiring.connect(m, a.dn, b.up)
        wiring.connect(m, wiring.flipped(self.sched), *(stage.sched for stage in stages))
        m.d.comb += term.take_up.eq(self.sched.take_up)
        word = len(self.u.data.as_value()) // len(stages)     # one iteration's nu inputs for one stage
        for stage in stages + [term]:
            m.d.comb += stage.p.eq(self.params.p)
        if self.onchip:
            wiring.connect(m, wiring.flipped(self.sampling), *(stage.sampling for stage in stages))
            for k, stage in enumerate(stages):
                m.d.comb += [stage.q.eq(self.q), stage.t0.eq(k * self._stage_size)]
        for k, stage in enumerate(stages):
            m.d.comb += [stage.u.we.eq(self.u.we), stage.u.addr.eq(self.u.addr),
                         stage.u.data.eq(self.u.data.as_value()[k * word:(k + 1) * word])]
        width = len(self.o_cost.payload.as_value())
        m.submodules.fifo = fifo = SyncFIFOBuffered(width=width, depth=self._fifo_depth + 1)
        m.d.comb += [fifo.w_data.eq(term.o_cost.payload), fifo.w_en.eq(term.o_cost.valid),
                     self.lost.eq((term.o_cost.valid & ~fifo.w_rdy) | term.lost)]
        wiring.connect(m, fifo.r_stream, wiring.flipped(self.o_cost))
        return m
