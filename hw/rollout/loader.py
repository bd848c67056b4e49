"""The input loader: one beat on ``i_u`` per rollout, written into the stage banks of its pipeline.

Beat ``i`` (i = 0 .. N-1 in arrival order) is rollout i = j * P + q: it goes to pipeline q's banks,
all K stages at once, one iteration per cycle: in cycle s = 0 .. S-1 of the beat, stage k's bank
gets the nu inputs of step k * S + s at address (j, s) (:class:`~.interfaces.BankWrite`). The beat
is taken on its S-th cycle (``i_u.ready`` high then; the source holds the payload meanwhile, as a
stream source must), so a beat takes S cycles and the banks need no wide word: each stage reads
one iteration's nu words, not S x nu behind an S-to-1 multiplexer (on the ECP5, S = 25 made that
a 3,200-bit funnel from 89 block RAMs that nextpnr could not route). Nor does the loader select
the iteration from the payload: iteration 0 is the payload's, the others come from a shift
register per stage ((S - 1) x nu words, loaded on the beat's first cycle, one iteration shifted
out per cycle), every bit reading one payload bit or its neighbour's (the S-to-1 multiplexer it
replaces was 4,113 LUT4 at S = 25, nu = 4). With S = 1, ready is always high. ``loaded`` counts
the beats taken since the last ``rewind`` (N announced) or ``consume`` (the batch finished); a beat is written while ``loaded < n``. A beat with no room is dropped in one
cycle (ready high) and flagged on ``overflow``, or on ``refused`` while ``lock`` is high.

On-chip sampling (``beats_per_batch=1``): the batch is one beat, the nominal sequence, in the same
layout; it is taken while ``loaded < 1`` and goes to word 0 (``addr`` 0) of every pipeline's banks
(the array ignores ``target`` then and writes all pipelines).

Busy implies loaded == n (a start needs every beat, and N cannot be re-announced while busy), so a
beat while busy finds no room and changes nothing; ``lock`` only says which flag it raises.
"""

from amaranth.hdl import Cat, Const, Module, Mux, Signal
from amaranth.lib import data, stream, wiring
from amaranth.lib.wiring import In, Out

from .interfaces import BankWrite, index_bits, slice_bits

__all__ = ["InputLoader", "beat_layout"]


def beat_layout(nu, horizon):
    """One rollout's inputs: H * nu float32, word t * nu + c is input channel c at step t."""
    return data.ArrayLayout(32, nu * horizon)


class InputLoader(wiring.Component):
    """Input beats -> pipeline banks.

    Parameters
    ----------
    nu, horizon : beat shape.   stage_size : S (K = horizon / S stages per pipeline).   pipelines : P.
    rollouts_per_pipeline : R.   max_rollouts : NMAX.
    beats_per_batch : ``None`` (one beat per rollout, ``n`` of them) or 1 (on-chip sampling: the nominal).

    Attributes
    ----------
    i_u : In(stream.Signature(beat_layout(nu, horizon))), the host's beats; ready on a beat's last
        cycle (always with S = 1, or when the beat is dropped).
    n : In(range(NMAX + 1)), beats to take.   rewind, consume : In(1), restart counting from 0.
    lock : In(1), beats are refused, not overflowing.
    bank : Out(:class:`~.interfaces.BankWrite`), one iteration of the beat this cycle (``we``), for
        the banks of pipeline ``target`` (one shared port rather than P copies): K x nu words.
    taken : Out(1), the beat's last cycle: it is taken (``i_u.payload`` is the whole beat).
    target : Out(range(P)), the pipeline of the beat.
    loaded_all : Out(1), loaded == n (on-chip sampling: loaded == 1).   overflow, refused : Out(1), a beat was dropped this cycle.
    """

    def __init__(self, nu, horizon, stage_size, pipelines, rollouts_per_pipeline, max_rollouts, beats_per_batch=None):
        if beats_per_batch not in (None, 1):
            raise ValueError(f"beats_per_batch must be None (one per rollout) or 1 (the nominal), not {beats_per_batch!r}")
        if stage_size < 1 or horizon % stage_size:
            raise ValueError(f"stage_size {stage_size!r} must be >= 1 and divide the horizon {horizon}")
        self.beats_per_batch = beats_per_batch
        self.nu, self.stage_size, self.stages = nu, stage_size, horizon // stage_size
        self.pipelines = pipelines
        self.rpp = rollouts_per_pipeline
        self.max_rollouts = max_rollouts
        super().__init__({
            "i_u": In(stream.Signature(beat_layout(nu, horizon))),
            "n": In(range(max_rollouts + 1)), "rewind": In(1), "consume": In(1), "lock": In(1),
            "bank": Out(BankWrite(index_bits(rollouts_per_pipeline), stage_size, nu * self.stages)),
            "target": Out(range(pipelines)), "taken": Out(1), "loaded_all": Out(1), "overflow": Out(1), "refused": Out(1),
        })

    def elaborate(self, platform):
        m = Module()
        P = self.pipelines
        load_q = self.target                            # the next beat's pipeline ...
        load_j = Signal(range(self.rpp + 1))            # ... and local index
        loaded = Signal(range(self.max_rollouts + 1))
        expected = self.n if self.beats_per_batch is None else self.beats_per_batch
        room = loaded < expected
        S, width = self.stage_size, 32 * self.nu               # width: one iteration's inputs
        if S == 1:
            s, last = Const(0, 0), Const(1)
        else:
            s = Signal(range(S))                                # the iteration written this cycle
            last = s == S - 1
        accept = Signal()
        payload = self.i_u.payload.as_value()
        slices = [payload[k * S * width:(k + 1) * S * width] for k in range(self.stages)]
        m.d.comb += [self.i_u.ready.eq(~room | last), accept.eq(self.i_u.valid & room), self.taken.eq(accept & last),
                     self.loaded_all.eq(loaded == expected),
                     self.overflow.eq(self.i_u.valid & ~room & ~self.lock),
                     self.refused.eq(self.i_u.valid & self.lock)]
        local = Signal(len(self.bank.addr) - len(s), name="local_index")    # load_j as the address wants it
        m.d.comb += local.eq(load_j)
        m.d.comb += [self.bank.we.eq(accept), self.bank.addr.eq(Cat(s, local))]
        if S == 1:
            m.d.comb += self.bank.data.eq(Cat(*slices))
        else:                                           # iteration s: the payload's at s = 0, then the shift register's
            words = []
            for k, word in enumerate(slices):
                rest = Signal((S - 1) * width, name=f"rest{k}", reset_less=True)
                with m.If(accept):
                    m.d.sync += rest.eq(Mux(s == 0, word[width:], rest[width:]))
                words.append(Mux(s == 0, word[:width], rest[:width]))
            m.d.comb += self.bank.data.eq(Cat(*words))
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
