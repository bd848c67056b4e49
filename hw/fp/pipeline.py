"""Register placement for fully pipelined cores.

A core is written as a straight sequence of combinational *sections*, each followed by a numbered
*cut point*; the last cut is the core's output. Each section carries an estimate of its delay, and the
latency chosen at construction decides which cuts hold a register: the output cut first (so that a
core with any latency drives its result from a register), then the other cuts that split the sections
into the most even pieces (the smallest possible largest piece). Every value crossing a registered
cut is delayed by one cycle, the valid bit with it, so the core accepts one operand set per cycle
whatever its latency.

Because the plan for each latency is the best split for that many registers, the estimated longest
piece never grows as latency grows.
"""

from itertools import combinations

from amaranth.hdl import Signal, Value

__all__ = ["CutPlan", "check_latency", "best_cuts"]


def check_latency(latency, max_latency, what):
    """Return ``latency`` if it is an int in ``[0, max_latency]``, else raise ``ValueError`` naming it."""
    if isinstance(latency, bool) or not isinstance(latency, int) or not 0 <= latency <= max_latency:
        raise ValueError(f"Latency of {what} must be an integer from 0 to {max_latency}, not {latency!r}")
    return latency


def best_cuts(delays, latency):
    """The registered cut indices for ``latency`` registers over sections of estimated ``delays``.

    The last cut (the output) is always registered when ``latency >= 1``; the other ``latency - 1``
    are chosen among the inner cuts to minimise the largest sum of delays between two registers (the
    inputs count as registered, as they are in a datapath), ties broken towards the most even split
    (smallest sum of squares), then towards earlier cuts.
    """
    n = len(delays)
    if latency == 0:
        return frozenset()

    def cost(inner):
        bounds = (-1,) + inner + (n - 1,)
        pieces = [sum(delays[lo + 1:hi + 1]) for lo, hi in zip(bounds, bounds[1:])]
        return max(pieces), sum(p * p for p in pieces)

    best = min(combinations(range(n - 1), latency - 1), key=cost)
    return frozenset(best + (n - 1,))


class CutPlan:
    """Which cut points of a core carry a register.

    Parameters
    ----------
    latency : int
        Registers to place, from 0 (combinational) to ``len(delays)``.
    delays : sequence of float
        Estimated delay of each section (ns on ECP5, speed grade 6: carry chains, LUT levels, the
        routing between them), in dataflow order; section ``i`` is followed by cut ``i``.
    what : str
        Core name for error messages.
    """

    def __init__(self, latency, delays, what):
        self.latency = check_latency(latency, len(delays), what)
        self.registered = best_cuts(tuple(delays), latency)

    def cut(self, m, index, **values):
        """Pass ``values`` across cut ``index``; returns a dict of the same names.

        A value named ``valid`` gets a reset register (it must start at 0); data registers are
        reset-less, which costs no reset logic. At an unregistered cut each value becomes a named
        wire, so that a later section that reads it several times shares one copy of its logic.
        """
        registered = index in self.registered
        out = {}
        for name, value in values.items():
            value = Value.cast(value)
            wire = Signal(value.shape(), name=f"{name}_{'c' if registered else 'w'}{index}",
                          reset_less=(name != "valid"))
            (m.d.sync if registered else m.d.comb).__iadd__(wire.eq(value))
            out[name] = wire
        return out
