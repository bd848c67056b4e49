"""cocotb bridge testbench over AXI: serves :class:`sim.engines.RTLEngine` batches (``bus="axi"``) to
the AXI top through cocotbext-axi, as an embedded host driver would (see :mod:`sim.bridge_tb` for
the socket protocol, which is the same).

Per batch: write N, x0 and params (and any ``writes``, by byte offset: the on-chip sampling words)
over AXI4-Lite, stream the N input beats on ``s_axis_u`` (one
frame, TLAST on the last), write CTRL.START, take the cost frame from ``m_axis_cost`` (``words_out`` beats:
N costs, or the result words of a batch averaged on chip; with random ``tready`` gaps when
``ready_probability < 1``), then read STATUS, clear DONE and reply. ``AXI_SPEC``
names a JSON file with the register map and the beat size.
"""

import json
import os
import random
from multiprocessing.connection import Client

import cocotb
from cocotb.utils import get_sim_time

from hw.bus.regmap import STATUS_ERROR_SHIFT

from .axi_host import AxiHost

CLOCK_NS = 10


def pauses(seed, p_ready):
    rng = random.Random(seed)
    while True:
        yield rng.random() >= p_ready


async def run_batch(host, msg):
    u = b"".join(beat.to_bytes(host.beat_bytes, "little") for beat in msg["u"])
    p_ready = msg.get("ready_probability", 1.0)
    host.sink.set_pause_generator(pauses(msg.get("seed", 0), p_ready) if p_ready < 1 else None)
    await host.load(msg["x0"], msg["p"], u, msg["n"], [tuple(w) for w in msg.get("writes", [])])
    start = get_sim_time("ns")
    await host.write("CTRL", 0b001)
    got = await host.costs(msg.get("words_out", msg["n"]))          # N costs, or the result words
    cycles = int(get_sim_time("ns") - start) // CLOCK_NS
    status = await host.read("STATUS")
    await host.write("STATUS", 0b10)
    return {"index": list(got), "cost": list(got.values()), "cycles": cycles, "error": status >> STATUS_ERROR_SHIFT,
            "busy": status & 1}


@cocotb.test()
async def serve(dut):
    spec = json.loads(open(os.environ["AXI_SPEC"]).read())
    conn = Client(os.environ["BRIDGE_ADDRESS"], family="AF_UNIX", authkey=os.environ["BRIDGE_AUTHKEY"].encode())
    host = AxiHost(dut, spec["regmap"], spec["beat_bytes"], spec["beats_per_rollout"])
    dut.s_axis_u_tvalid.value = 0
    await host.reset()
    conn.send({"ready": True})
    while True:
        msg = conn.recv()
        if msg["cmd"] == "quit":
            break
        if msg["cmd"] == "batch":
            try:
                conn.send(await run_batch(host, msg))
            except AssertionError as error:          # a protocol failure: tell the engine, keep serving
                conn.send({"error_message": str(error), "index": [], "cost": [], "cycles": 0, "error": -1})
    conn.close()
