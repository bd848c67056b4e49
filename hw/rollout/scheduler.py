"""The static schedule: one global phase (r, s) for every stage, and which rollouts enter when.

The phase counts r = 0 .. L-1 (the slot in a stage's loop of L cycles) and, each time r wraps,
s = 0 .. S-1 (the iteration). In phase s == 0 (``sched.take_up``) every stage takes its slot from
upstream, otherwise from its own output. The first stage of pipeline q is fed local rollout
j = g * L + r, global index j * P + q, in phase s == 0 of group g, while that index is below N.

``go`` (a start accepted) rewinds the phase and the rollout counter; the phase advances and
rollouts enter only while ``run`` is high (the array is busy and its parameters have settled).

Folded (``ii > 1``, see :mod:`.timing`): L is a multiple of ii, and a slot of the loop is every
ii-th cycle. The scheduler keeps a copy of the datapaths' phase (:func:`~.phase.phase_counter`,
counted from reset, which ``go`` does not rewind) and starts the loop (r = 0) on the first cycle of
``run`` whose phase is ii - 1, at most ii - 1 cycles after ``go`` (``started`` then keeps it
running); stage 0 is fed only when r is a multiple of ii, the cycles before a datapath phase 0,
local rollout j = g * (L / ii) + r / ii in group g. With a slower terminal (``align``, a multiple of
ii) the loop starts on a cycle whose phase modulo ``align`` is ``align - 1``, so the terminal's
phase is fixed relative to the first feed too (at most ``align - 1`` cycles after ``go``).
"""

from amaranth.hdl import Module, Signal
from amaranth.lib import wiring
from amaranth.lib.wiring import In, Out

from .interfaces import Feed, Schedule, index_bits
from .phase import phase_counter

__all__ = ["Scheduler"]


class Scheduler(wiring.Component):
    """Phase counter and rollout feed.

    Parameters
    ----------
    pipelines : P.   stage_size : S.   loop_cycles : L.   rollouts_per_pipeline : R.   max_rollouts : NMAX.
    ii : the datapaths' initiation interval (1: spatial); must divide L.
    align : the loop starts ``align - 1`` cycles into a period of this many (a multiple of ii; default ii).

    Attributes
    ----------
    go, run : In(1).   n : In(range(NMAX + 1)), rollouts in the batch.
    sched : Out(:class:`~.interfaces.Schedule`), to every stage.
    feeds : Out(:class:`~.interfaces.Feed`) x P, one per pipeline.
    """

    def __init__(self, pipelines, stage_size, loop_cycles, rollouts_per_pipeline, max_rollouts, ii=1, align=None):
        if loop_cycles % ii:
            raise ValueError(f"Stage loop of {loop_cycles} cycles is not a multiple of the initiation interval {ii}")
        self.align = ii if align is None else align
        if self.align % ii:
            raise ValueError(f"Start alignment {self.align} is not a multiple of the initiation interval {ii}")
        self.pipelines, self.stage_size, self.loop_cycles = pipelines, stage_size, loop_cycles
        self.ii = ii
        self.rpp, self.max_rollouts = rollouts_per_pipeline, max_rollouts
        super().__init__({
            "go": In(1), "run": In(1), "n": In(range(max_rollouts + 1)),
            "sched": Out(Schedule(stage_size)),
            "feeds": Out(Feed(index_bits(rollouts_per_pipeline))).array(pipelines),
        })

    def elaborate(self, platform):
        m = Module()
        P, S, L = self.pipelines, self.stage_size, self.loop_cycles
        r = Signal(range(L))
        s = Signal(range(S))
        slot = Signal(range(self.max_rollouts + P))     # global index of pipeline 0's next rollout
        slot_j = Signal(range(self.rpp + 1))            # its local index
        m.d.comb += [self.sched.take_up.eq(s == 0), self.sched.step.eq(s)]
        advance, feeding = self.run, s == 0            # the loop runs; a slot enters stage 0
        if self.ii > 1:
            slot_cycle = phase_counter(m, self.ii) == self.ii - 1
            first = slot_cycle if self.align == self.ii else phase_counter(m, self.align, "align") == self.align - 1
            started = Signal()
            advance = self.run & (started | first)
            feeding = feeding & slot_cycle
            with m.If(self.go):
                m.d.sync += started.eq(0)
            with m.Elif(advance):
                m.d.sync += started.eq(1)
        for q, feed in enumerate(self.feeds):
            m.d.comb += [feed.valid.eq(advance & feeding & (slot + q < self.n)), feed.idx.eq(slot_j)]
        with m.If(self.go):
            m.d.sync += [r.eq(0), s.eq(0), slot.eq(0), slot_j.eq(0)]
        with m.Elif(advance):
            with m.If(r == L - 1):
                m.d.sync += r.eq(0)
                with m.If(s == S - 1):
                    m.d.sync += s.eq(0)
                with m.Else():
                    m.d.sync += s.eq(s + 1)
            with m.Else():
                m.d.sync += r.eq(r + 1)
            with m.If(feeding & (slot < self.n)):
                m.d.sync += [slot.eq(slot + P), slot_j.eq(slot_j + 1)]
        return m
