"""The cost arbiter: P pipeline cost streams onto one ``o_cost`` stream with global indices.

One registered output slot, refilled from the first pipeline FIFO (lowest q) that holds a cost;
the local index j of pipeline q becomes the global rollout index j * P + q. ``o_cost`` follows the
stream rules: once ``valid`` is up it stays up, payload unchanged, until the transfer. The FIFOs
hold a whole batch, so back-pressure here never stalls the schedule. ``last`` marks the transfer
of the N-th cost since ``clear``.
"""

from amaranth.hdl import Module, Signal
from amaranth.lib import data, stream, wiring
from amaranth.lib.wiring import In, Out

from .interfaces import cost_layout

__all__ = ["CostArbiter", "INDEX_BITS", "output_layout", "check_index_bits"]

INDEX_BITS = 16


def output_layout():
    """Payload of ``o_cost``: global rollout index (bits 0 .. 15), then J (float32 bits, 16 .. 47)."""
    return data.StructLayout({"index": INDEX_BITS, "cost": 32})


def check_index_bits(max_rollouts, pipelines):
    """Raise ``ValueError`` if global indices 0 .. NMAX-1 do not fit the index field of ``o_cost``."""
    if max_rollouts > 2 ** INDEX_BITS:
        raise ValueError(f"max_rollouts {max_rollouts} (on {pipelines} pipelines) needs rollout indices up to "
                         f"{max_rollouts - 1}; the {INDEX_BITS}-bit index field of o_cost holds 0 .. "
                         f"{2 ** INDEX_BITS - 1}")


class CostArbiter(wiring.Component):
    """P cost streams -> one.

    Parameters
    ----------
    pipelines : P.   idx_bits : width of a local index.   max_rollouts : NMAX.

    Attributes
    ----------
    i_costs : In(stream.Signature(cost_layout(idx_bits))) x P, the pipelines' FIFOs.
    o_cost : Out(stream.Signature(output_layout())).
    n : In(range(NMAX + 1)), costs in the batch.   clear : In(1), a batch starts.
    last : Out(1), the N-th cost is transferred this cycle.
    """

    def __init__(self, pipelines, idx_bits, max_rollouts):
        check_index_bits(max_rollouts, pipelines)
        self.pipelines = pipelines
        self.max_rollouts = max_rollouts
        super().__init__({
            "i_costs": In(stream.Signature(cost_layout(idx_bits))).array(pipelines),
            "o_cost": Out(stream.Signature(output_layout())),
            "n": In(range(max_rollouts + 1)), "clear": In(1), "last": Out(1),
        })

    def elaborate(self, platform):
        m = Module()
        out = self.o_cost
        emitted = Signal(range(self.max_rollouts + 1))
        transfer = out.valid & out.ready
        m.d.comb += self.last.eq(transfer & (emitted + 1 == self.n))
        with m.If(self.clear):
            m.d.sync += emitted.eq(0)
        with m.Elif(transfer):
            m.d.sync += emitted.eq(emitted + 1)
        with m.If(transfer):
            m.d.sync += out.valid.eq(0)
        with m.If(~out.valid | out.ready):
            for q, i_cost in enumerate(self.i_costs):
                with (m.If if q == 0 else m.Elif)(i_cost.valid):
                    m.d.comb += i_cost.ready.eq(1)
                    m.d.sync += [out.valid.eq(1), out.payload.cost.eq(i_cost.payload.cost),
                                 out.payload.index.eq(i_cost.payload.index * self.pipelines + q)]
        return m
