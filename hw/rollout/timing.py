"""The array's static schedule in numbers: the stage loop, the slots, cycles per batch.

Spatial datapaths take an input set every cycle (``ii = 1``); folded ones
(:class:`hw.dataflow.FoldedDatapath`) one every ``ii`` cycles, and only on their phase 0, i.e. a
multiple of ``ii`` cycles after reset (their phase counter runs from reset, not from ``start``).
Every datapath of a folded array (rollout and terminal) is folded at the same ``ii``, so all their
phases agree, and the schedule keeps every rollout on phase 0:

- The stage loop (input register + datapath) is padded to ``L = ii * ceil((latency + 1) / ii)``
  cycles, so a rollout that entered on phase 0 is back on phase 0 after each iteration. A stage
  holds ``L / ii`` rollouts ("slots"), one every ``ii`` cycles; with its S iterations it accepts one
  rollout every ``S x ii`` cycles in steady state.
- The scheduler feeds stage 0 only in the cycle before a phase 0 (the stage registers its input),
  and after ``start`` its loop begins on the first such cycle: up to ``ii - 1`` cycles of alignment
  wait, depending on when ``start`` came.
- A folded terminal stage registers its input (as a rollout stage does), so the last stage's slot,
  which leaves in the cycle before a phase 0, enters the terminal datapath on phase 0.
- The terminal runs once per rollout, not once per step: with S > 1 its datapath is folded at a
  slower ``terminal_ii = q * ii`` (the smallest multiple of ``ii`` at which one unit per kind
  suffices, ``q <= S`` so it keeps up with a stage's one rollout per ``S x ii`` cycles), behind a
  FIFO that takes the slots as they leave the last stage (a group's ``L / ii`` slots arrive
  ``ii`` apart) and hands one to the datapath every ``terminal_ii`` cycles, on its phase 0. So that
  this phase, too, is fixed relative to the first feed, a start waits for a multiple of
  ``terminal_ii`` (:attr:`ArrayTiming.align`) instead of ``ii``: up to ``terminal_ii - 1`` cycles.

With ``ii = 1`` all of this is the spatial schedule: ``L = latency + 1``, no wait, no terminal register.
"""

from dataclasses import dataclass

__all__ = ["ArrayTiming", "MppiCycles", "ARBITER_CYCLES", "loop_cycles"]

#: Cycles from a cost entering its pipeline's FIFO to its transfer from the arbiter's output register,
#: when the arbiter is free and ``o_cost`` ready (the FIFO's read, the registered output slot).
ARBITER_CYCLES = 2


def loop_cycles(latency, ii=1):
    """L: the stage loop of an input register and a datapath of ``latency`` cycles, padded to a
    multiple of ``ii`` (``latency + 1`` when ``ii = 1``)."""
    return ii * -(-(latency + 1) // ii)


@dataclass(frozen=True)
class ArrayTiming:
    """Cycle counts of an array's static schedule (see the module docstring).

    Parameters
    ----------
    pipelines, horizon, stage_size : P, H, S.
    ii : cycles between input sets of every datapath (1: spatial).
    rollout_latency, terminal_latency : datapath latencies (cycles).
    settle_cycles : the most a start waits for its parameters (spatial static subexpressions).
    terminal_ii : the terminal datapath's initiation interval, a multiple of ``ii`` (0: ``ii``, the
        terminal takes a slot whenever one leaves the last stage).
    """

    pipelines: int
    horizon: int
    stage_size: int
    ii: int
    rollout_latency: int
    terminal_latency: int
    settle_cycles: int = 0
    terminal_ii: int = 0

    @property
    def align(self):
        """A start's first feed waits for a cycle before a multiple of this many cycles after reset:
        ``ii``, or ``terminal_ii`` when the terminal is slower (see the module docstring)."""
        return max(self.ii, self.terminal_ii)

    @property
    def loop_cycles(self):
        """L, the stage recirculation period (cycles)."""
        return loop_cycles(self.rollout_latency, self.ii)

    @property
    def slots(self):
        """Rollouts a stage holds at once: ``L / ii``."""
        return self.loop_cycles // self.ii

    @property
    def rollouts_per_cycle(self):
        """Steady-state throughput: ``P / (S x ii)`` rollouts per cycle."""
        return self.pipelines / (self.stage_size * self.ii)

    @property
    def terminal_register(self):
        """Cycles of input register in front of the terminal datapath: 1 when folded (``ii > 1``), else 0."""
        return int(self.ii > 1)

    def batch_cycles(self, n, wait=None):
        """Cycles from the accepted ``start`` to the last cost of ``n`` rollouts entering its
        pipeline's FIFO; ``o_cost`` delivers the costs behind it, one per cycle.

        ``wait``: the alignment wait of this start, ``0 .. align - 1`` (default ``align - 1``, the
        most); a start right after a write of p may wait ``settle_cycles`` more (spatial arrays only).

        Pipeline 0 takes local rollout j = g * slots + k in slot k of group g; group g starts
        ``g * S * L`` cycles after the first feed, slot k ``k * ii`` cycles into it. The first feed
        is 1 + wait cycles after start; a rollout takes ``H * L`` cycles through the stages, then
        the terminal register and datapath (a slower terminal: its FIFO first, see :meth:`costs`).
        """
        return self.costs(n, wait)[-1]

    def costs(self, n, wait=None):
        """Cycle (after the accepted ``start``) at which each of pipeline 0's rollouts of a batch of
        ``n`` (every pipeline's local rollout j at the same cycle) has its cost enter the FIFO.

        A rollout leaves the last stage ``E = first feed + feed(j) + H * L`` cycles after start.
        With the terminal at ``ii``, its register loads it then and the cost follows
        ``1 + terminal_latency`` later. A slower terminal's FIFO holds it from ``E + 1``; the
        register loads the FIFO's oldest slot in the cycles ``first feed + k * terminal_ii`` (the
        cycle before its datapath's phase 0), one per such cycle, in order."""
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise ValueError(f"Batch size must be a positive integer, not {n!r}")
        wait = self.align - 1 if wait is None else wait
        if not 0 <= wait < self.align:
            raise ValueError(f"Alignment wait must be in 0 .. {self.align - 1}, not {wait!r}")
        L, G = self.loop_cycles, self.slots
        first = self.settle_cycles + 1 + wait
        out, load = [], None
        for j in range(-(-n // self.pipelines)):
            group = j // G
            leaves = first + group * self.stage_size * L + (j - group * G) * self.ii + self.horizon * L
            if self.terminal_ii > self.ii:
                period = self.terminal_ii
                load = max(leaves + 1, first if load is None else load + period)
                load += (first - load) % period
            else:
                load = leaves
            out.append(load + self.terminal_register + self.terminal_latency)
        return out

    def arrivals(self, n, wait=None):
        """Cycle (after the accepted ``start``) at which each of ``n`` rollouts' costs enters its
        pipeline's FIFO, ascending: local rollout j of every pipeline at the same cycle (the scheduler
        feeds the pipelines together), so :meth:`batch_cycles` is the last of them."""
        per_pipe = self.costs(n, wait)
        return sorted(per_pipe[i // self.pipelines] for i in range(n))

    def drain_cycles(self, n, wait=None, arbiter=ARBITER_CYCLES):
        """Cycles from the accepted ``start`` to the transfer of the ``n``-th cost on ``o_cost`` when it is
        always ready: the arbiter takes one cost per cycle from the FIFOs (the lowest pipeline with one
        first), ``arbiter`` cycles after it enters a FIFO at the earliest (the FIFO's read, the registered
        output slot), so costs that arrive together queue: max over k of (k-th arrival + the n - 1 - k
        costs behind it)."""
        times = self.arrivals(n, wait)
        return max(t + n - 1 - k for k, t in enumerate(times)) + arbiter


@dataclass(frozen=True)
class MppiCycles:
    """Cycles of one MPPI iteration on an averaging array (:meth:`hw.rollout.assemble.AssembledArray.mppi_cycles`)."""

    rollouts: int                 # start to the N-th cost at the averaging unit
    averaging: int                # the unit's start to its done
    results: int                  # the result words on o_cost, one per cycle

    @property
    def total(self):
        """Start to the last result word."""
        return self.rollouts + self.averaging + self.results

    @property
    def averaging_share(self):
        """Averaging and result words over the rollouts: the share averaging adds to a batch."""
        return (self.averaging + self.results) / self.rollouts
