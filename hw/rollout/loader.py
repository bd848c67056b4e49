"""The input loader: one beat on ``i_u`` per rollout, written into the stage banks of its pipeline.

Beat ``i`` (i = 0 .. N-1 in arrival order) is rollout i = j * P + q: it goes to pipeline q's banks,
word j (the local rollout index), all K stages at once. ``loaded`` counts the beats taken since the
last ``rewind`` (N announced) or ``consume`` (the batch finished); a beat is taken while
``loaded < n``. ``i_u.ready`` is always high: a beat with no room is dropped and flagged on
``overflow``, or on ``refused`` while ``lock`` is high.

On-chip sampling (``beats_per_batch=1``): the batch is one beat, the nominal sequence, in the same
layout; it is taken while ``loaded < 1`` and goes to word 0 (``addr`` 0) of every pipeline's banks
(the array ignores ``target`` then and writes all pipelines).

Busy implies loaded == n (a start needs every beat, and N cannot be re-announced while busy), so a
beat while busy finds no room and changes nothing; ``lock`` only says which flag it raises.
"""

from amaranth.hdl import Module, Signal
from amaranth.lib import data, stream, wiring
from amaranth.lib.wiring import In, Out

from .interfaces import BankWrite, index_bits

__all__ = ["InputLoader", "beat_layout"]


def beat_layout(nu, horizon):
    """One rollout's inputs: H * nu float32, word t * nu + c is input channel c at step t."""
    return data.ArrayLayout(32, nu * horizon)


class InputLoader(wiring.Component):
    """Input beats -> pipeline banks.

    Parameters
    ----------
    nu, horizon : beat shape.   pipelines : P.   rollouts_per_pipeline : R.   max_rollouts : NMAX.
    beats_per_batch : ``None`` (one beat per rollout, ``n`` of them) or 1 (on-chip sampling: the nominal).

    Attributes
    ----------
    i_u : In(stream.Signature(beat_layout(nu, horizon))), the host's beats; ready always high.
    n : In(range(NMAX + 1)), beats to take.   rewind, consume : In(1), restart counting from 0.
    lock : In(1), beats are refused, not overflowing.
    bank : Out(:class:`~.interfaces.BankWrite`), the beat taken this cycle (``we``), for the banks
        of pipeline ``target`` (one shared port rather than P copies of the wide data).
    target : Out(range(P)), the pipeline of the beat.
    loaded_all : Out(1), loaded == n (on-chip sampling: loaded == 1).   overflow, refused : Out(1), a beat was dropped this cycle.
    """

    def __init__(self, nu, horizon, pipelines, rollouts_per_pipeline, max_rollouts, beats_per_batch=None):
        if beats_per_batch not in (None, 1):
            raise ValueError(f"beats_per_batch must be None (one per rollout) or 1 (the nominal), not {beats_per_batch!r}")
        self.beats_per_batch = beats_per_batch
        self.pipelines = pipelines
        self.rpp = rollouts_per_pipeline
        self.max_rollouts = max_rollouts
        super().__init__({
            "i_u": In(stream.Signature(beat_layout(nu, horizon))),
            "n": In(range(max_rollouts + 1)), "rewind": In(1), "consume": In(1), "lock": In(1),
            "bank": Out(BankWrite(index_bits(rollouts_per_pipeline), nu * horizon)), "target": Out(range(pipelines)),
            "loaded_all": Out(1), "overflow": Out(1), "refused": Out(1),
        })

    def elaborate(self, platform):
        m = Module()
        P = self.pipelines
        load_q = self.target                            # the next beat's pipeline ...
        load_j = Signal(range(self.rpp + 1))            # ... and local index
        loaded = Signal(range(self.max_rollouts + 1))
        expected = self.n if self.beats_per_batch is None else self.beats_per_batch
        room = loaded < expected
        accept = Signal()
        m.d.comb += [self.i_u.ready.eq(1), accept.eq(self.i_u.valid & room), self.loaded_all.eq(loaded == expected),
                     self.overflow.eq(self.i_u.valid & ~room & ~self.lock),
                     self.refused.eq(self.i_u.valid & self.lock)]
        m.d.comb += [self.bank.we.eq(accept), self.bank.addr.eq(load_j), self.bank.data.eq(self.i_u.payload)]
        with m.If(self.rewind | self.consume):
            m.d.sync += [loaded.eq(0), load_q.eq(0), load_j.eq(0)]
        with m.Elif(accept):
            m.d.sync += loaded.eq(loaded + 1)
            with m.If(load_q == P - 1):
                m.d.sync += [load_q.eq(0), load_j.eq(load_j + 1)]
            with m.Else():
                m.d.sync += load_q.eq(load_q + 1)
        return m
