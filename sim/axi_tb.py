"""cocotb tests of the AXI top (:mod:`hw.bus.top`) with cocotbext-axi's AxiLiteMaster,
AxiStreamSource and AxiStreamSink.

``AXI_SPEC`` names a JSON file written by ``tests/test_axi.py``: the register map
(:meth:`hw.bus.regmap.RegisterMap.to_dict`), the shape, the bytes of one input beat, and batches
(x0 and params as uint32 words, the input beats as hex, the golden costs as uint32). Costs are
compared as uint32, never as floats.
"""

import itertools
import json
import logging
import os
import random

import cocotb
from cocotb.clock import Clock
from cocotb.triggers import ClockCycles, RisingEdge
from cocotbext.axi import (AxiLiteBus, AxiLiteMaster, AxiResp, AxiStreamBus, AxiStreamFrame, AxiStreamSink,
                           AxiStreamSource)

SPEC = json.loads(open(os.environ["AXI_SPEC"]).read()) if "AXI_SPEC" in os.environ else None


class TB:
    """The AXI top with a register master, an input source and a cost sink, out of reset."""

    def __init__(self, dut):
        self.dut = dut
        self.regs = {r["name"]: r for r in SPEC["regmap"]["registers"]}
        self.beat_bytes = SPEC["beat_bytes"]
        cocotb.start_soon(Clock(dut.aclk, 10, unit="ns").start())
        self.axil = AxiLiteMaster(AxiLiteBus.from_prefix(dut, "s_axil"), dut.aclk, dut.aresetn, reset_active_level=False)
        self.source = AxiStreamSource(AxiStreamBus.from_prefix(dut, "s_axis_u"), dut.aclk, dut.aresetn,
                                      reset_active_level=False)
        self.sink = AxiStreamSink(AxiStreamBus.from_prefix(dut, "m_axis_cost"), dut.aclk, dut.aresetn,
                                  reset_active_level=False)
        for driver in (self.axil.write_if, self.axil.read_if, self.source, self.sink):
            driver.log.setLevel(logging.WARNING)          # one INFO line per transfer costs more than the RTL

    async def reset(self):
        self.dut.aresetn.value = 0
        await ClockCycles(self.dut.aclk, 4)
        self.dut.aresetn.value = 1
        await ClockCycles(self.dut.aclk, 2)

    def addr(self, name):
        return self.regs[name]["offset"]

    async def write(self, name_or_addr, value, expect=AxiResp.OKAY):
        addr = self.addr(name_or_addr) if isinstance(name_or_addr, str) else name_or_addr
        resp = await self.axil.write(addr, int(value).to_bytes(4, "little"))
        assert resp.resp == expect, f"write {name_or_addr} = {value:#x}: {resp.resp!r}, expected {expect!r}"

    async def read(self, name_or_addr, expect=AxiResp.OKAY):
        addr = self.addr(name_or_addr) if isinstance(name_or_addr, str) else name_or_addr
        resp = await self.axil.read(addr, 4)
        assert resp.resp == expect, f"read {name_or_addr}: {resp.resp!r}, expected {expect!r}"
        return int.from_bytes(resp.data, "little")

    async def load(self, batch):
        """Write N, x0 and params, send the inputs as one frame (TLAST on the last beat)."""
        await self.write("N", len(batch["golden"]))
        for k, word in enumerate(batch["x0"]):
            await self.write(f"X0_{k}", word)
        for k, word in enumerate(batch["p"]):
            await self.write(f"PARAMS_{k}", word)
        await self.source.send(AxiStreamFrame(bytes.fromhex(batch["u"])))
        await self.source.wait()
        await self.until(lambda: self.read("U_COUNT"), len(batch["golden"]))

    async def until(self, read, value, tries=200):
        """Poll ``await read()`` until it equals ``value`` (at most ``tries`` reads)."""
        for _ in range(tries):
            if (got := await read()) == value:
                return
        raise AssertionError(f"still {got:#x} after {tries} reads, expected {value:#x}")

    async def costs(self, n):
        """One frame from the cost sink, as {index: cost uint32}; checks it holds exactly n beats."""
        frame = await self.sink.recv()
        data = bytes(frame.tdata)
        assert len(data) == 8 * n, f"cost frame of {len(data) // 8} beats for a batch of {n} (TLAST misplaced)"
        out = {}
        for k in range(n):
            low = int.from_bytes(data[8 * k:8 * k + 4], "little")
            assert low >> 16 == 0, f"index word {low:#x} has bits above 15"
            out[low] = int.from_bytes(data[8 * k + 4:8 * k + 8], "little")
        assert sorted(out) == list(range(n)), f"indices {sorted(out)} for a batch of {n}"
        return out

    async def run(self, batch, irq=False):
        await self.load(batch)
        await self.write("CTRL", 0b101 if irq else 0b001)
        got = await self.costs(len(batch["golden"]))
        assert [got[i] for i in range(len(got))] == batch["golden"], "costs differ from the golden model"
        return got


def random_pauses(seed, p_pause):
    rng = random.Random(seed)
    return (rng.random() < p_pause for _ in itertools.count())


@cocotb.test()
async def registers(dut):
    """Identification constants, read-back of every writable register, START / SOFT_RESET read 0."""
    tb = TB(dut)
    await tb.reset()
    for r in SPEC["regmap"]["registers"]:
        if r["value"] is not None:
            assert await tb.read(r["name"]) == r["value"], r["name"]
    rng = random.Random(1)
    words = {name: rng.getrandbits(32) for name in tb.regs if name.startswith(("X0_", "PARAMS_"))}
    for name, word in words.items():
        await tb.write(name, word)
    for name, word in words.items():
        assert await tb.read(name) == word, name
    await tb.write("N", SPEC["nmax"])
    assert await tb.read("N") == SPEC["nmax"]
    await tb.write("CTRL", 0b100)                   # IRQ_EN alone
    assert await tb.read("CTRL") == 0b100
    assert await tb.read("STATUS") == 0 and await tb.read("U_COUNT") == 0
    assert dut.irq.value == 0


@cocotb.test()
async def error_responses(dut):
    """DECERR for unmapped addresses, SLVERR for read-only, partial strobes, bad N, refused START and
    locked writes while busy; none of them changes anything, and the batch's costs stay golden."""
    tb = TB(dut)
    await tb.reset()
    for addr in (0x028, 0x03C, 0x054, tb.addr("X0_0") + 4 * SPEC["nx"], tb.addr("PARAMS_0") + 4 * SPEC["n_params"],
                 0xFFC):
        assert await tb.read(addr, AxiResp.DECERR) == 0
        await tb.write(addr, 0x1234, AxiResp.DECERR)
    await tb.write("MAGIC", 0, AxiResp.SLVERR)
    assert await tb.read("MAGIC") == 0x4D505049
    await tb.write("X0_0", 0x11111111)
    resp = await tb.axil.write(tb.addr("X0_0") + 1, b"\x22")              # WSTRB = 0b0010
    assert resp.resp == AxiResp.SLVERR
    resp = await tb.axil.write(tb.addr("X0_0"), b"\x33\x33")              # WSTRB = 0b0011
    assert resp.resp == AxiResp.SLVERR
    assert await tb.read("X0_0") == 0x11111111
    await tb.write("N", 0, AxiResp.SLVERR)
    await tb.write("N", SPEC["nmax"] + 1, AxiResp.SLVERR)
    assert await tb.read("N") == 0
    await tb.write("CTRL", 1, AxiResp.SLVERR)                           # N = 0: nothing to start
    batch = SPEC["batches"][0]
    n = len(batch["golden"])
    await tb.write("N", n)
    await tb.write("CTRL", 1, AxiResp.SLVERR)                           # inputs not loaded
    assert await tb.read("STATUS") & 1 == 0
    tb.sink.pause = True                                                 # hold the costs: stay busy
    await tb.load(batch)
    await tb.write("CTRL", 1)
    assert await tb.read("STATUS") & 1 == 1
    await tb.write("X0_0", 0x7F800001, AxiResp.SLVERR)
    await tb.write("PARAMS_0", 0x7F800001, AxiResp.SLVERR)
    await tb.write("N", 1, AxiResp.SLVERR)
    await tb.write("CTRL", 1, AxiResp.SLVERR)
    await tb.write("STATUS", 0xFF)                                       # W1C is not locked
    await tb.write("CTRL", 0)                                            # nor IRQ_EN
    assert await tb.read("X0_0") == batch["x0"][0] and await tb.read("N") == n
    assert await tb.read("STATUS") & 0xF1 == 1                           # busy, no array error
    tb.sink.pause = False
    got = await tb.costs(n)
    assert [got[i] for i in range(n)] == batch["golden"]


@cocotb.test()
async def back_pressure_and_irq(dut):
    """Random gaps on both streams; costs bit-exact; TLAST on the last cost; the input stream stalls
    (never drops) once N beats are in; irq on done when enabled, cleared by W1C."""
    tb = TB(dut)
    await tb.reset()
    tb.source.set_pause_generator(random_pauses(2, 0.5))
    tb.sink.set_pause_generator(random_pauses(3, 0.6))
    for k, batch in enumerate(SPEC["batches"]):
        irq = k % 2 == 0
        await tb.run(batch, irq=irq)
        await tb.until(lambda: tb.read("STATUS"), 0b10)
        assert await tb.read("STATUS") == 0b10 and await tb.read("COST_COUNT") == len(batch["golden"])
        assert dut.irq.value == int(irq)
        await tb.write("STATUS", 0b10)
        assert await tb.read("STATUS") == 0 and dut.irq.value == 0
    # A beat beyond N waits in the source until N is written again, then lands.
    tb.source.set_pause_generator(None)
    beat = bytes(tb.beat_bytes)
    await tb.source.send(AxiStreamFrame(beat))
    await ClockCycles(dut.aclk, 20)
    assert dut.s_axis_u_tvalid.value == 1 and dut.s_axis_u_tready.value == 0
    assert await tb.read("U_COUNT") == len(SPEC["batches"][-1]["golden"])
    await tb.write("N", 1)
    await tb.source.wait()
    assert await tb.read("U_COUNT") == 1 and await tb.read("STATUS") == 0


@cocotb.test()
async def tlast_checked(dut):
    """TLAST on a beat other than the N-th sets STATUS.ERR_TLAST (sticky, W1C); so does its absence."""
    tb = TB(dut)
    await tb.reset()
    beat = bytes(tb.beat_bytes)
    await tb.write("N", 3)
    for _ in range(3):                                   # three one-beat frames: TLAST on every beat
        await tb.source.send(AxiStreamFrame(beat))
    await tb.source.wait()
    await ClockCycles(dut.aclk, 2)
    assert await tb.read("STATUS") == 0x80
    await tb.write("STATUS", 0x80)
    assert await tb.read("STATUS") == 0
    await tb.write("N", 2)
    await tb.source.send(AxiStreamFrame(beat * 3))       # TLAST on beat 3: beat 2 lacks it
    await ClockCycles(dut.aclk, 30)
    assert await tb.read("STATUS") == 0x80 and await tb.read("U_COUNT") == 2
    await tb.write("N", 1)                               # writing N clears it; the third beat lands
    await tb.source.wait()
    await ClockCycles(dut.aclk, 2)
    assert await tb.read("STATUS") == 0 and await tb.read("U_COUNT") == 1


@cocotb.test()
async def soft_reset_mid_batch(dut):
    """CTRL.SOFT_RESET while busy: the bus write completes OKAY, the array and the registers are
    back at reset, and the next batch is bit-exact."""
    tb = TB(dut)
    await tb.reset()
    batch = SPEC["batches"][0]
    tb.sink.pause = True
    await tb.load(batch)
    await tb.write("CTRL", 0b101)
    await ClockCycles(dut.aclk, 5)
    assert await tb.read("STATUS") & 1 == 1
    await tb.write("CTRL", 0b010)
    await RisingEdge(dut.aclk)
    assert await tb.read("STATUS") == 0 and await tb.read("N") == 0 and await tb.read("X0_0") == 0
    assert await tb.read("CTRL") == 0 and await tb.read("COST_COUNT") == 0 and dut.m_axis_cost_tvalid.value == 0
    tb.sink.pause = False
    await ClockCycles(dut.aclk, 10)
    assert tb.sink.empty()
    for batch in SPEC["batches"]:
        await tb.run(batch)
