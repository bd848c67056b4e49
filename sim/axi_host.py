"""A host driver for the AXI top (:mod:`hw.bus.top`) over cocotbext-axi, shared by the AXI tests
(:mod:`sim.axi_tb`) and the AXI bridge of :class:`sim.engines.RTLEngine` (:mod:`sim.axi_bridge_tb`).

A batch: x0 and p as uint32 words, u as the bytes of the N * S input beats, little-endian
(:func:`hw.rollout.loader.input_beats`: beats i * S .. i * S + S - 1 are rollout i's, one iteration
each, K * nu float32).
"""

import logging

import cocotb
from cocotb.clock import Clock
from cocotb.triggers import ClockCycles
from cocotbext.axi import AxiLiteBus, AxiLiteMaster, AxiResp, AxiStreamBus, AxiStreamFrame, AxiStreamSink, AxiStreamSource

__all__ = ["AxiHost"]


class AxiHost:
    """Drives the AXI top like an embedded host: cocotbext-axi's AxiLiteMaster on ``s_axil``,
    AxiStreamSource on ``s_axis_u``, AxiStreamSink on ``m_axis_cost``; starts ``aclk`` (10 ns).

    Parameters
    ----------
    dut : the cocotb handle of the AXI top.
    regmap : :meth:`hw.bus.regmap.RegisterMap.to_dict` of its shape.
    beat_bytes : bytes of one ``s_axis_u`` beat (4 * K * nu).   beats_per_rollout : S.
    """

    def __init__(self, dut, regmap, beat_bytes, beats_per_rollout):
        self.dut = dut
        self.regs = {r["name"]: r for r in regmap["registers"]}
        self.beat_bytes, self.beats_per_rollout = beat_bytes, beats_per_rollout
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

    async def load(self, x0, p, u, n=None, writes=()):
        """Write N (default: one rollout per S beats of ``u``), x0, params and ``writes`` ((byte offset,
        value) pairs: the on-chip sampling words), send the inputs as one frame (TLAST on the last beat)."""
        beats = len(u) // self.beat_bytes
        await self.write("N", beats // self.beats_per_rollout if n is None else n)
        for k, word in enumerate(x0):
            await self.write(f"X0_{k}", word)
        for k, word in enumerate(p):
            await self.write(f"PARAMS_{k}", word)
        for addr, word in writes:
            await self.write(addr, word)
        await self.source.send(AxiStreamFrame(u))
        await self.source.wait()
        await self.until(lambda: self.read("U_COUNT"), beats)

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
