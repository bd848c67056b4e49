"""Typed interfaces between the parts of the rollout array, each written from its source side.

Float32 values travel as raw bits; a state is ``ArrayLayout(32, nx)`` (word k is state k), a
parameter vector ``ArrayLayout(32, n_params)``. A consumer declares ``In(signature)``, so
``wiring.connect(m, producer.port, consumer.port)`` joins them (one producer may feed many).

===================  ===========================  ==============================================
signature            source -> sinks              members
===================  ===========================  ==============================================
:class:`Params`      register file -> pipelines   x0 (initial state), p (cost parameters)
:class:`Schedule`    scheduler -> every stage     take_up (phase s == 0), step (s)
:class:`Feed`        scheduler -> one pipeline    valid, idx: local rollout entering stage 0
:class:`BankWrite`   loader -> pipeline -> stage  we, addr (local rollout, iteration), data (its inputs)
:class:`Slot`        stage -> next stage          x, c (running cost), valid, idx
:class:`Cost`        terminal stage -> FIFO       valid, payload (:func:`cost_layout`); no ready
:class:`Sampling`    register file -> stages      key (seed, batch), sp (sigma, u_min, u_max); on-chip sampling
===================  ===========================  ==============================================
"""

from amaranth.lib import data, wiring
from amaranth.lib.wiring import Out

__all__ = ["index_bits", "step_bits", "slice_bits", "cost_layout", "Params", "Schedule", "Feed", "BankWrite", "Slot", "Cost", "Sampling"]


def index_bits(rollouts_per_pipeline):
    """Width of a local rollout index 0 .. R-1."""
    return max(1, (rollouts_per_pipeline - 1).bit_length())


def step_bits(stage_size):
    """Width of an iteration number 0 .. S-1."""
    return max(1, (stage_size - 1).bit_length())


def slice_bits(stage_size):
    """Width of the iteration field of a bank address: ``ceil(log2 S)``, 0 when S = 1."""
    return (stage_size - 1).bit_length()


def cost_layout(idx_bits):
    """A rollout's cost: ``index`` (bits 0 .. idx_bits-1), then ``cost`` J (float32 bits)."""
    return data.StructLayout({"index": idx_bits, "cost": 32})


class Params(wiring.Signature):
    """Runtime values shared by every rollout of a batch: ``x0`` (nx float32), ``p`` (n_params float32)."""

    def __init__(self, nx, n_params):
        super().__init__({"x0": Out(data.ArrayLayout(32, nx)), "p": Out(data.ArrayLayout(32, n_params))})


class Schedule(wiring.Signature):
    """The global phase, shared by every stage: ``take_up`` (s == 0: stages take their input from
    upstream, otherwise from their own output) and ``step`` = s, the iteration in flight."""

    def __init__(self, stage_size):
        super().__init__({"take_up": Out(1), "step": Out(step_bits(stage_size))})


class Feed(wiring.Signature):
    """A new rollout for one pipeline's first stage this cycle: ``valid`` and its local index ``idx``."""

    def __init__(self, idx_bits):
        super().__init__({"valid": Out(1), "idx": Out(idx_bits)})


class BankWrite(wiring.Signature):
    """One write into input banks: ``we``, ``addr`` and ``data`` (``words`` float32).

    ``addr`` is (local rollout ``j``) << :func:`slice_bits` (S) | iteration ``s``: a bank word holds
    one rollout's nu inputs of one iteration, so a stage reads the word it needs instead of picking
    it out of all S (no S-to-1 multiplexer behind the bank). ``data`` is nu words per stage it feeds
    (stage k's at words k * nu ..).
    """

    def __init__(self, idx_bits, stage_size, words):
        super().__init__({"we": Out(1), "addr": Out(idx_bits + slice_bits(stage_size)),
                          "data": Out(data.ArrayLayout(32, words))})


class Slot(wiring.Signature):
    """A rollout slot moving downstream: state ``x``, running cost ``c``, ``valid``, local index ``idx``."""

    def __init__(self, nx, idx_bits):
        super().__init__({"x": Out(data.ArrayLayout(32, nx)), "c": Out(32), "valid": Out(1), "idx": Out(idx_bits)})


class Cost(wiring.Signature):
    """A finished rollout: ``valid`` and ``payload`` (:func:`cost_layout`). There is no ``ready``:
    the consumer takes every beat (the pipeline's FIFO holds a whole batch)."""

    def __init__(self, idx_bits):
        super().__init__({"valid": Out(1), "payload": Out(cost_layout(idx_bits))})


class Sampling(wiring.Signature):
    """On-chip sampling parameters shared by every stage: ``key`` (seed, batch: 2 uint32) and ``sp``
    (sigma, u_min, u_max: 3 * nu float32), the static input groups of :func:`hw.kernel.sampling.trace_sampled_stage`."""

    def __init__(self, nu):
        super().__init__({"key": Out(data.ArrayLayout(32, 2)), "sp": Out(data.ArrayLayout(32, 3 * nu))})
