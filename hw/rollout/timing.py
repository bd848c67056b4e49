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

With ``ii = 1`` all of this is the spatial schedule: ``L = latency + 1``, no wait, no terminal register.
"""

from dataclasses import dataclass

__all__ = ["ArrayTiming", "loop_cycles"]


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
    """

    pipelines: int
    horizon: int
    stage_size: int
    ii: int
    rollout_latency: int
    terminal_latency: int
    settle_cycles: int = 0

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

        ``wait``: the alignment wait of this start, ``0 .. ii - 1`` (default ``ii - 1``, the most);
        a start right after a write of p may wait ``settle_cycles`` more (spatial arrays only).

        Pipeline 0 takes local rollout j = g * slots + k in slot k of group g; group g starts
        ``g * S * L`` cycles after the first feed, slot k ``k * ii`` cycles into it. The first feed
        is 1 + wait cycles after start; a rollout takes ``H * L`` cycles through the stages, then
        the terminal register and datapath.
        """
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise ValueError(f"Batch size must be a positive integer, not {n!r}")
        wait = self.ii - 1 if wait is None else wait
        if not 0 <= wait < self.ii:
            raise ValueError(f"Alignment wait must be in 0 .. {self.ii - 1}, not {wait!r}")
        L, G = self.loop_cycles, self.slots
        per_pipe = -(-n // self.pipelines)
        group = (per_pipe - 1) // G
        last_feed = group * self.stage_size * L + (per_pipe - 1 - group * G) * self.ii
        return (self.settle_cycles + 1 + wait + last_feed + self.horizon * L + self.terminal_register
                + self.terminal_latency)

    def arrivals(self, n, wait=None):
        """Cycle (after the accepted ``start``) at which each of ``n`` rollouts' costs enters its
        pipeline's FIFO, ascending: local rollout j of every pipeline at the same cycle (the scheduler
        feeds the pipelines together), so :meth:`batch_cycles` is the last of them."""
        last = self.batch_cycles(n, wait)
        L, G = self.loop_cycles, self.slots
        per_pipe = -(-n // self.pipelines)

        def feed(j):
            group = j // G
            return group * self.stage_size * L + (j - group * G) * self.ii
        base = last - feed(per_pipe - 1)
        return sorted(base + feed(i // self.pipelines) for i in range(n))

    def drain_cycles(self, n, wait=None, arbiter=2):
        """Cycles from the accepted ``start`` to the transfer of the ``n``-th cost on ``o_cost`` when it is
        always ready: the arbiter takes one cost per cycle from the FIFOs (the lowest pipeline with one
        first), ``arbiter`` cycles after it enters a FIFO at the earliest (the FIFO's read, the registered
        output slot), so costs that arrive together queue: max over k of (k-th arrival + the n - 1 - k
        costs behind it)."""
        times = self.arrivals(n, wait)
        return max(t + n - 1 - k for k, t in enumerate(times)) + arbiter
