"""The array's host protocol from a C++ main: batches at the speed of the bare Verilated model.

:class:`NativeBridge` compiles the array's top with ``sim/array_driver.cpp`` into one executable
(:func:`sim.runner.build_executable`, under ``build/sim/native/<top>/``) and talks to it over pipes
(binary, protocol in the C++ file). It answers the same batch messages as the cocotb bridge
(:mod:`sim.bridge_tb`) with the same replies, for a host that is always ready: what
``RTLEngine(driver="native")`` uses for flights. The protocol tests (back-pressure, pokes while busy,
inputs past N, the AXI top) stay on cocotb.

The model is at verilated.mk's ``-Os``, flat when every datapath has one instance (P = K = 1) and
hierarchical otherwise: the (P, H, S) = (1, 25, 25) on-chip sampled quadrotor array runs 50,000
cycles/s flat against 34,000 hierarchical, 43,000 at ``-O2`` and 20,000 under cocotb, while a flat
(2, 6, 3) array takes 92 s to build against 37 s hierarchical.
"""

import struct
import subprocess
from pathlib import Path

import numpy as np

from .batch import register_writes
from .runner import BUILD_ROOT, build_executable

__all__ = ["DRIVER_SOURCE", "NativeBridge", "build_native"]

#: The C++ main that runs the array's host protocol (read its header for the pipe protocol).
DRIVER_SOURCE = Path(__file__).with_name("array_driver.cpp")
_PREFIX = "Varray"
_BATCH, _QUIT = 1, 0
#: Bits of an o_cost payload that carry the rollout index (the word is above them).
_INDEX_BITS = 16


def build_native(design, files):
    """Path of the driver executable for ``design`` (an :class:`hw.rollout.ArrayDesign`, its Verilog
    ``files``), built if stale: hierarchical when a datapath has several instances (P x K > 1)."""
    cfg = design.cfg
    return build_executable(files, design.top, DRIVER_SOURCE, BUILD_ROOT / "sim" / "native" / design.top,
                            prefix=_PREFIX, hierarchical=cfg.pipelines * cfg.stages > 1,
                            what=f"the native driver of {design.top}")


class NativeBridge:
    """A running driver for one array; :meth:`request` takes and returns the cocotb bridge's messages."""

    def __init__(self, design, files):
        self.top, self.beat_words = design.top, design.layout.beat_words
        self.binary = build_native(design, files)
        self._process = subprocess.Popen([str(self.binary)], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                         stderr=subprocess.PIPE)

    def request(self, msg):
        """Serve one ``batch`` message (the keys :meth:`sim.engines.RTLEngine.run_batch` sends); the reply
        has ``index``, ``cost``, ``cycles``, ``error``, ``busy`` and, past the cycle limit, ``error_message``."""
        if msg["cmd"] != "batch":
            raise ValueError(f"the native driver serves batches only, not {msg['cmd']!r}")
        unsupported = [k for k in ("extra_u", "poke_while_busy") if k in msg]
        if msg.get("ready_probability", 1.0) < 1.0:
            unsupported.append("ready_probability < 1")
        if unsupported:
            raise ValueError(f"the native driver runs an always-ready host; {', '.join(unsupported)} need "
                             "RTLEngine(driver='cocotb')")
        writes = register_writes(msg)
        beats = b"".join(beat.to_bytes(4 * self.beat_words, "little") for beat in msg["u"])
        request = (struct.pack("<II", _BATCH, len(writes)) + struct.pack(f"<{2 * len(writes)}I", *sum(writes, ()))
                   + struct.pack("<II", len(msg["u"]), self.beat_words) + beats
                   + struct.pack("<Q", msg["cycle_limit"]))
        try:
            self._process.stdin.write(request)
            self._process.stdin.flush()
        except BrokenPipeError:
            self._died()
        status, cycles, error, busy, count = struct.unpack("<IQIII", self._read(24))
        words = np.frombuffer(self._read(8 * count), dtype="<u8")
        reply = {"index": (words & ((1 << _INDEX_BITS) - 1)).astype(np.int64).tolist(),
                 "cost": (words >> _INDEX_BITS).astype(np.uint32).tolist(),
                 "cycles": cycles, "error": error, "busy": busy}
        if status:
            reply["error_message"] = (f"array not done {msg['cycle_limit']} cycles after start "
                                      f"({count} of {msg['n']} costs)")
        return reply

    def _read(self, size):
        data = self._process.stdout.read(size)
        if len(data) != size:
            self._died()
        return data

    def _died(self):
        self._process.wait(timeout=10)
        message = self._process.stderr.read().decode(errors="replace").strip()
        raise RuntimeError(f"native driver of {self.top} stopped (exit {self._process.returncode}): "
                           f"{message or 'no message'}")

    def close(self):
        """End the driver (a quit request) and wait for it."""
        if self._process.poll() is None:
            try:
                self._process.stdin.write(np.array([_QUIT], dtype="<u4").tobytes())
                self._process.stdin.close()
                self._process.wait(timeout=10)
            except (BrokenPipeError, subprocess.TimeoutExpired):
                self._process.kill()
                self._process.wait()
        for stream in (self._process.stdout, self._process.stderr):
            stream.close()
