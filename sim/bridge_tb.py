"""cocotb bridge testbench: serves batches to the rollout array, like a host driver over a bus.

Connects to the :class:`sim.engines.RTLEngine` listening at ``BRIDGE_ADDRESS`` (a Unix socket,
``multiprocessing.connection`` framing, key ``BRIDGE_AUTHKEY``), then for every ``batch`` message
drives the array's host protocol (see :mod:`hw.rollout.array`): write N, x0, p (and any further
``writes``, e.g. the on-chip sampling words); stream the N input sequences (S beats per rollout;
on-chip sampling: the nominal's); pulse ``start``; collect (index, word) from ``o_cost`` with the requested back-pressure until
``done`` (N costs, or the result words of a batch averaged on chip: the testbench does not care
which); reply with what it saw. A ``quit`` message ends the simulation.

Signals are driven and sampled at the falling clock edge.
"""

import os
import random
from multiprocessing.connection import Client

import cocotb
from cocotb.clock import Clock
from cocotb.triggers import FallingEdge, First, RisingEdge, Timer
from cocotb.utils import get_sim_time

from sim.batch import register_writes

#: Clock period (ns); cycle counts taken from simulation time divide by it.
PERIOD_NS = 10


async def run_batch(dut, edge, msg):
    n = msg["n"]
    for addr, value in register_writes(msg):
        dut.cfg_we.value = 1
        dut.cfg_addr.value = addr
        dut.cfg_data.value = value
        await edge
    dut.cfg_we.value = 0
    u_valid, u_payload, u_ready = dut.i_u__valid, dut.i_u__payload, dut.i_u__ready
    for beat in msg["u"] + msg.get("extra_u", []):     # extra: inputs beyond N, the array must refuse them
        u_valid.value = 1
        u_payload.value = beat
        while True:                              # held until taken: ready (registered state, settled
            taken = int(u_ready.value)           # half a cycle ago) is what the next rising edge sees
            await edge
            if taken:
                break
    u_valid.value = 0
    dut.start.value = 1
    await edge
    dut.start.value = 0
    rng = random.Random(msg.get("seed", 0))
    p_ready = msg.get("ready_probability", 1.0)
    valid, payload, ready, done = dut.o_cost__valid, dut.o_cost__payload, dut.o_cost__ready, dut.done
    index, cost, cycles = [], [], 1
    limit = msg["cycle_limit"]
    poke = msg.get("poke_while_busy")            # protocol test: start, a register write and an input
    skip_idle = p_ready >= 1.0 and poke is None
    t_start = get_sim_time(unit="ns") - PERIOD_NS      # the start cycle is cycle 1
    while not done.value:                        # beat while busy, all of which the array must refuse
        if cycles == poke:
            dut.start.value = dut.cfg_we.value = u_valid.value = 1
            dut.cfg_addr.value = 0
            dut.cfg_data.value = 0x7F800001
        elif poke is not None and cycles == poke + 1:
            dut.start.value = dut.cfg_we.value = u_valid.value = 0
        if cycles > limit:
            return {"error_message": f"array not done {limit} cycles after start ({len(index)} of {n} costs)",
                    "index": index, "cost": cost, "cycles": cycles, "error": int(dut.error.value)}
        if skip_idle and not valid.value:        # nothing to take: let the simulator run to the next
            ready.value = 1                      # cost or done without a Python round trip per cycle
            await First(RisingEdge(valid), RisingEdge(done), Timer(PERIOD_NS * (limit + 1 - cycles), unit="ns"))
            await edge
            cycles = round((get_sim_time(unit="ns") - t_start) / PERIOD_NS)
            continue
        go = p_ready >= 1.0 or rng.random() < p_ready
        ready.value = int(go)
        if go and valid.value:
            word = int(payload.value)
            index.append(word & 0xFFFF)
            cost.append(word >> 16)
        await edge
        cycles += 1
    ready.value = 0
    return {"index": index, "cost": cost, "cycles": cycles, "error": int(dut.error.value),
            "busy": int(dut.busy.value)}


@cocotb.test()
async def serve(dut):
    conn = Client(os.environ["BRIDGE_ADDRESS"], family="AF_UNIX", authkey=os.environ["BRIDGE_AUTHKEY"].encode())
    cocotb.start_soon(Clock(dut.clk, PERIOD_NS, unit="ns").start())
    edge = FallingEdge(dut.clk)
    for name in ("cfg_we", "cfg_addr", "cfg_data", "start", "i_u__valid", "i_u__payload", "o_cost__ready"):
        getattr(dut, name).value = 0
    dut.rst.value = 1
    await edge
    await edge
    dut.rst.value = 0
    await edge
    conn.send({"ready": True})
    while True:
        msg = conn.recv()
        if msg["cmd"] == "quit":
            break
        if msg["cmd"] == "batch":
            conn.send(await run_batch(dut, edge, msg))
        elif msg["cmd"] == "start":               # a bare start pulse (protocol tests)
            dut.start.value = 1
            await edge
            dut.start.value = 0
            await edge
            conn.send({"error": int(dut.error.value), "busy": int(dut.busy.value)})
    conn.close()
