"""cocotb testbench: stream vectors through a fully pipelined component, one set per clock.

Used by :func:`sim.fp.run_op` (a float core) and :func:`sim.datapath.run_datapath` (a compiled stage).
The component has ``i_valid``/``o_valid`` and ports of one or more 32-bit words (word k at bits
[32k, 32k+32)). Environment:

- ``STREAM_SPEC``: npz with ``in_<port>`` (N, k) uint32 per streamed input, ``static_<port>``
  (S, k) uint32 per static input, ``segment`` (N,) int (which static set each vector uses,
  non-decreasing), ``out_ports`` / ``out_words`` (names and word counts of the outputs), and ``latency``,
  ``settle`` (cycles static inputs need before the first vector of a segment), optionally ``ii``
  (cycles between input sets, default 1: a folded datapath takes one set every ``ii`` cycles, on
  cycles ``k * ii`` after reset).
- ``STREAM_RESULTS``: npz written with ``<port>`` (N, k) uint32 per output.

Inputs are driven and outputs sampled at the falling clock edge; ``o_valid`` must rise exactly
``latency`` cycles after ``i_valid``. A combinational component (latency 0) has no clock: each vector
is applied and read after 1 ns.
"""

import os

import cocotb
import numpy as np
from cocotb.clock import Clock
from cocotb.triggers import FallingEdge, Timer


def _pack(words):
    """(N, k) uint32 -> list of N Python ints, word k at bits [32k, 32k + 32)."""
    words = np.asarray(words, dtype=np.uint32)
    if words.shape[1] == 1:
        return words[:, 0].tolist()
    return [int.from_bytes(row.astype("<u4").tobytes(), "little") for row in words]


def _unpack(values, k):
    if k == 1:
        return np.array(values, dtype=np.uint32).reshape(-1, 1)
    raw = b"".join(v.to_bytes(4 * k, "little") for v in values)
    return np.frombuffer(raw, dtype="<u4").astype(np.uint32).reshape(-1, k)


@cocotb.test()
async def stream(dut):
    spec = np.load(os.environ["STREAM_SPEC"])
    latency, settle = int(spec["latency"]), int(spec["settle"])
    ii = int(spec["ii"]) if "ii" in spec.files else 1
    segment = spec["segment"].tolist()
    streams = {name[3:]: _pack(spec[name]) for name in spec.files if name.startswith("in_")}
    statics = {name[7:]: _pack(spec[name]) for name in spec.files if name.startswith("static_")}
    outs = list(zip(spec["out_ports"].tolist(), spec["out_words"].tolist()))
    n = len(segment)
    in_handles = [(getattr(dut, port), values) for port, values in streams.items()]
    out_handles = [getattr(dut, port) for port, _ in outs]
    collected = [[] for _ in outs]
    i_valid, o_valid = dut.i_valid, dut.o_valid
    i_valid.value = 0

    def apply_static(s):
        for port, values in statics.items():
            getattr(dut, port).value = values[s]

    if latency == 0:
        for i in range(n):
            apply_static(segment[i])
            for handle, values in in_handles:
                handle.value = values[i]
            i_valid.value = 1
            await Timer(1, unit="ns")
            for j, handle in enumerate(out_handles):
                collected[j].append(int(handle.value))
    else:
        cocotb.start_soon(Clock(dut.clk, 10, unit="ns").start())
        dut.rst.value = 1
        edge = FallingEdge(dut.clk)
        await edge
        await edge
        dut.rst.value = 0
        now = 0                            # cycles since reset: input sets enter on multiples of ii
        i = 0
        while i < n:                       # one segment at a time: static inputs change only when drained
            s = segment[i]
            end = i
            while end < n and segment[end] == s:
                end += 1
            apply_static(s)
            wait = settle + (-(now + settle)) % ii
            for _ in range(wait):
                await edge
            now += wait
            count = end - i
            for cycle in range((count - 1) * ii + 1 + latency):
                out_k, out_r = divmod(cycle - latency, ii)
                if cycle >= latency and out_r == 0:
                    assert o_valid.value == 1, f"o_valid low {cycle} cycles into a segment, latency {latency}"
                    for j, handle in enumerate(out_handles):
                        collected[j].append(int(handle.value))
                else:
                    assert o_valid.value == 0, f"o_valid high {cycle} cycles into a segment, latency {latency}"
                if cycle % ii == 0 and cycle // ii < count:
                    for handle, values in in_handles:
                        handle.value = values[i + cycle // ii]
                    i_valid.value = 1
                else:
                    i_valid.value = 0
                await edge
            now += (count - 1) * ii + 1 + latency
            i = end
    np.savez(os.environ["STREAM_RESULTS"], **{port: _unpack(collected[j], k) for j, (port, k) in enumerate(outs)})
