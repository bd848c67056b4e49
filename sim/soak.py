"""Fast bit-exact soak of the float32 cores: a Verilator C++ driver, no Python per cycle.

:mod:`sim.fp` streams pairs through cocotb (both simulators, every test); this module is the fast path
for long soaks. :func:`build_driver` compiles one core's Verilog with ``sim/soak_driver.cpp`` into a
stand-alone executable (one per ``(op, latency)``, under ``build/soak/``). :class:`CoreDriver` runs it
and exchanges chunks of operand pairs over pipes (binary uint32, protocol in the C++ file), and
:func:`soak` checks ``pairs`` pairs from :func:`hw.fp.vectors.mixed_pairs` against
:data:`hw.fp.REFERENCE` on all 32 bits, generating and checking the next chunk in Python while the
driver simulates the current one (two processes, so two CPU cores stay busy). Memory is bounded by
the chunk size; time by the driver itself, which ends with an error as soon as a result is missing or
late, so every chunk takes ``n + latency`` cycles at most. ::

    result = soak("mul", 2, 10_000_000, np.random.default_rng(1))
    result.mismatches, result.pairs_per_s, result.examples     # examples: the first Mismatch rows
"""

import subprocess
import time
from collections import deque
from pathlib import Path
from typing import Callable, NamedTuple, NoReturn, Sequence

import numpy as np

from hw.emit import write_verilog
from hw.fp import MAX_LATENCY, REFERENCE, assert_no_flush_to_zero, core_name, make_core, resolve_latency
from hw.fp.vectors import mixed_pairs

from .runner import BUILD_ROOT, build_executable

__all__ = ["DRIVER_SOURCE", "DEFAULT_CHUNK", "SHOWN_MISMATCHES", "Mismatch", "SoakResult", "build_driver",
           "CoreDriver", "soak", "plan"]

#: The C++ main that clocks the core (read its header for the pipe protocol).
DRIVER_SOURCE = Path(__file__).with_name("soak_driver.cpp")
#: Pairs per chunk: 12 bytes in and 4 out per pair, so about 16 MiB of pipe traffic and a few tens of
#: MiB of numpy temporaries per chunk.
DEFAULT_CHUNK = 1 << 20
#: Mismatching pairs kept (the first ones) in a :class:`SoakResult`.
SHOWN_MISMATCHES = 5


def build_driver(op: str, latency: int | None = None) -> Path:
    """Path of the soak executable for ``op``'s core at ``latency`` (``None``: default), built if stale.

    The core's Verilog is written by :func:`hw.emit.write_verilog` (the file :mod:`sim.fp` simulates);
    :func:`sim.runner.build_executable` compiles it with the driver into ``build/soak/<core_name>/Vsoak``
    (``--prefix Vsoak``, ``-DFP_LATENCY=<latency>``, the model and the driver at ``-O2`` instead of
    verilated.mk's ``-Os``).
    """
    latency = resolve_latency(op, latency)
    name = core_name(op, latency)
    source = write_verilog(make_core(op, latency), name, BUILD_ROOT / "verilog" / "fp")
    return build_executable([source], name, DRIVER_SOURCE, BUILD_ROOT / "soak" / name, prefix="Vsoak",
                            args=["-O3", "-CFLAGS", f"-DFP_LATENCY={latency}",
                                  "-MAKEFLAGS", "OPT_FAST=-O2 OPT_GLOBAL=-O2"],
                            what=f"the soak driver for {name}")


def _check_operands(a: np.ndarray, b: np.ndarray) -> None:
    for name, x in (("a", a), ("b", b)):
        if not isinstance(x, np.ndarray) or x.dtype != np.uint32 or x.ndim != 1:
            raise TypeError(f"Soak operand {name} must be a 1-D numpy array of dtype uint32, not "
                            f"{type(x).__name__} {getattr(x, 'dtype', '')} {getattr(x, 'shape', '')}")
    if a.shape != b.shape:
        raise ValueError(f"Soak operands must have the same shape, not {a.shape} and {b.shape}")


class CoreDriver:
    """A running soak executable for one ``(op, latency)``; use as a context manager.

    :meth:`submit` sends a chunk and returns at once while the driver simulates it; :meth:`result`
    waits for the oldest chunk's results. Submit at most one chunk ahead of the results read: the
    driver writes a whole chunk's results before it reads the next chunk, so a second unread chunk
    would fill both pipes and deadlock.
    """

    def __init__(self, op: str, latency: int | None = None):
        self.op, self.latency = op, resolve_latency(op, latency)
        binary = build_driver(op, self.latency)
        self._process = subprocess.Popen([str(binary)], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                         stderr=subprocess.PIPE)
        self._pending = deque()

    def __enter__(self) -> "CoreDriver":
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()

    def close(self) -> None:
        """End the driver (closing its input ends it) and wait for it."""
        if self._process.poll() is None:
            self._process.stdin.close()
            try:
                self._process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self._process.kill()
                self._process.wait()
        for stream in (self._process.stdout, self._process.stderr):
            stream.close()

    def submit(self, a: np.ndarray, b: np.ndarray) -> None:
        """Send ``a, b`` (1-D uint32 arrays of one length) to be simulated, one pair per cycle."""
        _check_operands(a, b)
        if len(self._pending) >= 1:
            raise RuntimeError("CoreDriver.submit: read the previous chunk's results first (pipes would deadlock)")
        try:
            self._process.stdin.write(np.uint64(a.size).astype("<u8").tobytes())
            self._process.stdin.write(a.astype("<u4", copy=False).tobytes())
            self._process.stdin.write(b.astype("<u4", copy=False).tobytes())
            self._process.stdin.flush()
        except BrokenPipeError:
            self._died()
        self._pending.append(a.size)

    def result(self) -> np.ndarray:
        """Results (uint32, input order) of the oldest submitted chunk; waits for the simulation."""
        n = self._pending.popleft()
        raw = self._process.stdout.read(4 * n)
        if len(raw) != 4 * n:
            self._died()
        return np.frombuffer(raw, dtype="<u4").astype(np.uint32)

    def run(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Results of ``op`` on every pair, in one round trip."""
        self.submit(a, b)
        return self.result()

    def _died(self) -> NoReturn:
        self._process.wait(timeout=10)
        message = self._process.stderr.read().decode(errors="replace").strip()
        raise RuntimeError(f"soak driver for {core_name(self.op, self.latency)} stopped (exit "
                           f"{self._process.returncode}): {message or 'no message'}")


class Mismatch(NamedTuple):
    """One pair whose RTL result differs from the reference (all four as uint32 bit patterns)."""

    a: int
    b: int
    rtl: int
    ref: int

    def __str__(self) -> str:
        return f"a=0x{self.a:08X} b=0x{self.b:08X} rtl=0x{self.rtl:08X} ref=0x{self.ref:08X}"


class SoakResult(NamedTuple):
    """Outcome of :func:`soak` for one ``(op, latency)``; ``seconds`` is wall time from the first
    chunk generated to the last checked (the build excluded)."""

    op: str
    latency: int
    pairs: int
    mismatches: int
    seconds: float
    examples: tuple[Mismatch, ...]

    @property
    def pairs_per_s(self) -> float:
        return self.pairs / self.seconds if self.seconds > 0 else float("inf")


def soak(op: str, latency: int | None, pairs: int, rng: np.random.Generator, *, chunk: int = DEFAULT_CHUNK,
         reference: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None,
         progress: Callable[[int, int], None] | None = None) -> SoakResult:
    """Check ``pairs`` random pairs of ``op`` at ``latency`` on Verilator against the reference.

    Parameters
    ----------
    op : str, one of :data:`hw.fp.OPS`.
    latency : int or None, the core's latency in cycles (``None``: the default).
    pairs : int, >= 1, pairs to check, drawn by :func:`hw.fp.vectors.mixed_pairs` in chunks.
    rng : numpy.random.Generator, the source of the vectors.
    chunk : int, >= 1, pairs per chunk (bounds memory).
    reference : callable ``(a, b) -> uint32``, default ``hw.fp.REFERENCE[op]`` (tests pass a wrong one
        to see mismatches counted).
    progress : called with ``(pairs, mismatches)`` of every chunk checked.

    Returns
    -------
    SoakResult
    """
    latency = resolve_latency(op, latency)
    for label, value in (("pairs", pairs), ("chunk", chunk)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
            raise ValueError(f"Soak {label} must be a positive integer, not {value!r}")
    assert_no_flush_to_zero()
    reference = REFERENCE[op] if reference is None else reference
    sizes = [chunk] * (pairs // chunk) + ([pairs % chunk] if pairs % chunk else [])
    mismatches, examples = 0, []

    def check(a, b, ref, rtl):
        nonlocal mismatches
        bad = np.flatnonzero(rtl != ref)
        mismatches += bad.size
        examples.extend(Mismatch(int(a[i]), int(b[i]), int(rtl[i]), int(ref[i]))
                        for i in bad[:max(0, SHOWN_MISMATCHES - len(examples))])
        if progress is not None:
            progress(a.size, bad.size)

    with CoreDriver(op, latency) as driver:
        start = time.monotonic()
        a, b = mixed_pairs(sizes[0], rng)
        driver.submit(a, b)
        current = (a, b, reference(a, b))
        for n in sizes[1:]:
            a, b = mixed_pairs(n, rng)              # while the driver simulates the current chunk
            upcoming = (a, b, reference(a, b))
            rtl = driver.result()
            driver.submit(a, b)
            check(*current, rtl)
            current = upcoming
        check(*current, driver.result())
        seconds = time.monotonic() - start
    return SoakResult(op, latency, int(pairs), mismatches, seconds, tuple(examples))


def plan(ops: Sequence[str], pairs: int, latencies: Sequence[int] | None = None) -> list[tuple[str, int, int]]:
    """The soak's runs, ``[(op, latency, pairs)]``: each op's ``pairs`` split as evenly as possible over
    ``latencies`` (default every latency its core accepts, 0 .. ``MAX_LATENCY[op]``; duplicates dropped),
    the lower latencies taking the remainder; a latency that would get no pair is left out.

    Raises ``ValueError`` naming an unknown op, a latency an op's core does not accept, or ``pairs < 1``.
    """
    if isinstance(pairs, bool) or not isinstance(pairs, (int, np.integer)) or pairs < 1:
        raise ValueError(f"Soak pairs must be a positive integer, not {pairs!r}")
    rows = []
    for op in ops:
        resolve_latency(op)                                   # names an unknown op
        chosen = (list(range(MAX_LATENCY[op] + 1)) if latencies is None
                  else sorted({resolve_latency(op, x) for x in latencies}))
        base, extra = divmod(int(pairs), len(chosen))
        rows += [(op, latency, base + (i < extra)) for i, latency in enumerate(chosen) if base + (i < extra)]
    return rows
