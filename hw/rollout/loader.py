"""The input loader: one beat on ``i_u`` per iteration of a rollout, written into its pipeline's banks.

A rollout's inputs arrive as S beats, one per iteration s = 0 .. S-1 (:func:`input_beats`): beat s
holds the nu inputs of steps s, S + s, .. (K - 1) S + s, one for each of the K stages, the bank
word each stage reads at address (j, s) (:class:`~.interfaces.BankWrite`). Rollout i = j * P + q
(i = 0 .. N-1 in arrival order) goes to pipeline q's banks, local index j. Every beat is taken the
cycle it arrives (``i_u.ready`` is always high) and written as it is: no beat is wider than the
banks' write port, so the loader keeps nothing of it (a rollout as one H * nu beat shifted out
over S cycles needs a 3,072-bit shift register next to the bank at S = 25, nu = 4; without it
router2's level-off on the folded (4, 4, 1) quadrotor array on the ECP5 fell from 4,843 overused
wires to 1,474). With S = 1 a beat is a whole rollout.

``loaded`` counts the rollouts whose last beat was taken since the last ``rewind`` (N announced)
or ``consume`` (the batch finished); a beat is written while ``loaded < n``. A beat with no room is
dropped and flagged on ``overflow``, or on ``refused`` while ``lock`` is high. A rewind also
restarts the iteration count, so a rollout cut short by it is forgotten.

On-chip sampling (``rollouts_per_batch=1``): the batch is one rollout's beats, the nominal sequence, in
the same layout; it is taken while ``loaded < 1`` and goes to rollout 0 (addresses (0, s)) of
every pipeline's banks (the array ignores ``target`` then and writes all pipelines).

Busy implies loaded == n (a start needs every rollout, and N cannot be re-announced while busy), so a
beat while busy finds no room and changes nothing; ``lock`` only says which flag it raises.
"""

import numpy as np

from amaranth.hdl import Cat, Const, Module, Mux, Signal
from amaranth.lib import data, stream, wiring
from amaranth.lib.wiring import In, Out

from .interfaces import BankWrite, index_bits

__all__ = ["InputLoader", "beat_layout", "input_beats"]


def beat_layout(nu, stages):
    """One iteration s of a rollout's inputs: K * nu float32, word k * nu + c is input channel c at
    step k * S + s (stage k's input at iteration s)."""
    return data.ArrayLayout(32, nu * stages)


def input_beats(u, stage_size):
    """The ``i_u`` beats of rollouts ``u`` (N, H, nu) float32, as uint32 words (N * S, K * nu):
    rows i * S .. i * S + S - 1 are rollout i's, row i * S + s word k * nu + c is ``u[i, k * S + s, c]``
    (:func:`beat_layout`). With S = 1 or K = 1 the rows, concatenated, are ``u``'s words in order."""
    u = np.ascontiguousarray(u, dtype=np.float32)
    if u.ndim != 3 or stage_size < 1 or u.shape[1] % stage_size:
        raise ValueError(f"inputs of shape {u.shape} are not (N, H, nu) with H a multiple of S = {stage_size}")
    n, horizon, nu = u.shape
    stages = horizon // stage_size
    return u.view(np.uint32).reshape(n, stages, stage_size, nu).transpose(0, 2, 1, 3).reshape(n * stage_size, stages * nu)


class InputLoader(wiring.Component):
    """Input beats -> pipeline banks.

    Parameters
    ----------
    nu, horizon : a rollout's shape.   stage_size : S (K = horizon / S stages per pipeline).   pipelines : P.
    rollouts_per_pipeline : R.   max_rollouts : NMAX.
    rollouts_per_batch : ``None`` (``n`` rollouts of S beats) or 1 (on-chip sampling: one, the nominal).

    Attributes
    ----------
    i_u : In(stream.Signature(beat_layout(nu, K))), the host's beats, S per rollout; always ready.
    n : In(range(NMAX + 1)), rollouts to take.   rewind, consume : In(1), restart counting from 0.
    lock : In(1), beats are refused, not overflowing.
    bank : Out(:class:`~.interfaces.BankWrite`), the beat taken this cycle (``we``), for the banks of
        pipeline ``target`` (one shared port rather than P copies): K x nu words.
    target : Out(range(P)), the pipeline of the beat.
    loaded_all : Out(1), loaded == n (on-chip sampling: loaded == 1).   overflow, refused : Out(1), a beat was dropped this cycle
        (overflow: no room, or it came with ``rewind`` / ``consume``; refused: while ``lock``).
    """

    def __init__(self, nu, horizon, stage_size, pipelines, rollouts_per_pipeline, max_rollouts, rollouts_per_batch=None):
        if rollouts_per_batch not in (None, 1):
            raise ValueError(f"rollouts_per_batch must be None (N of them) or 1 (the nominal), not {rollouts_per_batch!r}")
        if stage_size < 1 or horizon % stage_size:
            raise ValueError(f"stage_size {stage_size!r} must be >= 1 and divide the horizon {horizon}")
        self.rollouts_per_batch = rollouts_per_batch
        self.nu, self.stage_size, self.stages = nu, stage_size, horizon // stage_size
        self.pipelines = pipelines
        self.rpp = rollouts_per_pipeline
        self.max_rollouts = max_rollouts
        super().__init__({
            "i_u": In(stream.Signature(beat_layout(nu, self.stages))),
            "n": In(range(max_rollouts + 1)), "rewind": In(1), "consume": In(1), "lock": In(1),
            "bank": Out(BankWrite(index_bits(rollouts_per_pipeline), stage_size, nu * self.stages)),
            "target": Out(range(pipelines)), "loaded_all": Out(1), "overflow": Out(1), "refused": Out(1),
        })

    def elaborate(self, platform):
        m = Module()
        P = self.pipelines
        load_q = self.target                            # the next beat's pipeline ...
        load_j = Signal(range(self.rpp + 1))            # ... and local index
        loaded = Signal(range(self.max_rollouts + 1))
        expected = self.n if self.rollouts_per_batch is None else self.rollouts_per_batch
        room = loaded < expected
        S = self.stage_size
        if S == 1:
            s, last = Const(0, 0), Const(1)
        else:
            s = Signal(range(S))                                # the iteration written this cycle
            last = s == S - 1
        accept = Signal()
        restart = self.rewind | self.consume           # the counters restart: no beat is written
        m.d.comb += [self.i_u.ready.eq(1), accept.eq(self.i_u.valid & room & ~restart),
                     self.loaded_all.eq(loaded == expected),
                     self.overflow.eq(self.i_u.valid & (~room | restart) & ~self.lock),
                     self.refused.eq(self.i_u.valid & self.lock)]
        local = Signal(len(self.bank.addr) - len(s), name="local_index")    # load_j as the address wants it
        m.d.comb += local.eq(load_j)
        m.d.comb += [self.bank.we.eq(accept), self.bank.addr.eq(Cat(s, local)), self.bank.data.eq(self.i_u.payload)]
        with m.If(self.rewind | self.consume):
            m.d.sync += [loaded.eq(0), load_q.eq(0), load_j.eq(0)]
            if S > 1:
                m.d.sync += s.eq(0)
        with m.Elif(accept):
            if S > 1:
                m.d.sync += s.eq(Mux(last, 0, s + 1))
            with m.If(last):
                m.d.sync += loaded.eq(loaded + 1)
                with m.If(load_q == P - 1):
                    m.d.sync += [load_q.eq(0), load_j.eq(load_j + 1)]
                with m.Else():
                    m.d.sync += load_q.eq(load_q + 1)
        return m
