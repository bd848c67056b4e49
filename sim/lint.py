"""``verilator --lint-only -Wall`` over generated Verilog, one module at a time, in bounded memory and time.

Each distinct module is linted once, on its own: the modules it instantiates are replaced by port-only
stubs (:func:`hw.emit.port_stub`), so Verilator checks the module's own logic and its pin connections
but never elaborates the hierarchy below. The cost of linting an array is then the cost of its largest
module (a datapath), whatever the number of pipelines P or stages K; linting the whole array
flattened grew past 23 GB for P = 6, K = 12.

Warnings that Amaranth's output produces by construction are waived in ``sim/lint.vlt`` (each kind
justified there); every other warning is returned, and the callers treat one as a failure. Each
Verilator run has a wall-clock limit and an address-space limit; exceeding either raises
:class:`LintError` with a message that says which.
"""

import os
import re
import resource
import signal
import subprocess
import tempfile
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

from hw.emit import instantiated, port_stub

from .runner import verilator_env

__all__ = ["WAIVERS", "TIME_LIMIT_S", "MEMORY_LIMIT_BYTES", "LintError", "LintReport", "lint", "lint_modules",
           "unused_waiver"]

WAIVERS = Path(__file__).with_name("lint.vlt")
TIME_LIMIT_S = 120                   # per Verilator run; the largest module (a datapath) takes ~1 s
MEMORY_LIMIT_BYTES = 2 ** 30         # address space per Verilator run; every module here lints in 64 MiB


class LintError(RuntimeError):
    """Verilator reported errors, or a run exceeded its time or memory limit."""


@dataclass
class LintReport:
    """What :func:`lint_modules` found: the modules linted and the unwaived warnings of each."""

    modules: list = field(default_factory=list)           # module names, in lint order
    warnings: dict = field(default_factory=dict)          # module name -> list of "%Warning-..." lines
    seconds: dict = field(default_factory=dict)           # module name -> wall time of its Verilator run
    peak_bytes: dict = field(default_factory=dict)        # module name -> peak resident memory of that run

    @property
    def count(self):
        """Number of unwaived warnings over all modules."""
        return sum(len(w) for w in self.warnings.values())

    def summary(self, limit=20):
        """The first ``limit`` warnings, one a line, then how many more."""
        lines = [w for ws in self.warnings.values() for w in ws]
        more = len(lines) - limit
        return "\n".join(lines[:limit] + ([f"... and {more} more"] if more > 0 else []))


def unused_waiver(path, text):
    """Control-file lines waiving UNUSEDSIGNAL on each line of ``text`` (file ``path``) but port declarations.

    Why Amaranth's output needs this is said in ``sim/lint.vlt``; Verilator reports an unused port on
    its ``input`` line, which stays checked.
    """
    lines = text.splitlines()
    ports = [i for i, line in enumerate(lines, 1) if re.match(r"\s*(input|output|inout)\b", line)]
    bounds = [0, *ports, len(lines) + 1]
    return "".join(f'lint_off -rule UNUSEDSIGNAL -file "{Path(path).resolve()}" -lines {a + 1}-{b - 1}\n'
                   for a, b in zip(bounds, bounds[1:]) if b - a > 1)


@dataclass(frozen=True)
class _Run:
    returncode: int
    stderr: str
    seconds: float
    peak_bytes: int        # largest resident set of the process and those it waited for (ru_maxrss)
    timed_out: bool


def _run_bounded(cmd, time_limit_s, memory_limit_bytes):
    """Run ``cmd`` in its own process group under an address-space limit; kill the group after the time limit."""
    def limit_memory():
        resource.setrlimit(resource.RLIMIT_AS, (memory_limit_bytes, memory_limit_bytes))
    start = time.monotonic()
    proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True, start_new_session=True, preexec_fn=limit_memory)
    timed_out = threading.Event()

    def kill():
        timed_out.set()
        try:
            os.killpg(proc.pid, signal.SIGKILL)   # the verilator script and verilator_bin below it
        except ProcessLookupError:                # it ended just as the time ran out
            pass
    timer = threading.Timer(time_limit_s, kill)
    timer.start()
    try:
        stderr = proc.stderr.read()
        _, status, usage = os.wait4(proc.pid, 0)    # wait4, not wait: its rusage gives the peak memory
    finally:
        timer.cancel()
        proc.stderr.close()
    proc.returncode = os.waitstatus_to_exitcode(status)
    return _Run(proc.returncode, stderr, time.monotonic() - start, usage.ru_maxrss * 1024, timed_out.is_set())


def _lint_run(paths, top, waivers, time_limit_s, memory_limit_bytes):
    verilator_env()
    paths = [paths] if isinstance(paths, (str, os.PathLike)) else list(paths)
    cmd = ["verilator", "--lint-only", "-Wall", "-Wno-fatal", "--top-module", top,
           *map(str, waivers), *(str(Path(p).resolve()) for p in paths)]
    run = _run_bounded(cmd, time_limit_s, memory_limit_bytes)
    if run.timed_out:
        raise LintError(f"verilator lint of {top} exceeded its time limit of {time_limit_s} s "
                        f"(sim.lint.TIME_LIMIT_S) and was stopped")
    lines = run.stderr.splitlines()
    limit = f"its memory limit of {memory_limit_bytes / 2 ** 20:.0f} MiB of address space (sim.lint.MEMORY_LIMIT_BYTES)"
    if any(s in run.stderr for s in ("bad_alloc", "Cannot allocate memory", "ut of memory")):
        raise LintError(f"verilator lint of {top} exceeded {limit}")
    # The verilator script says "Command Failed" when verilator_bin died of a signal or could not start
    # at all; under an address-space limit, both mean that the limit was too small for it.
    if run.returncode < 0 or "%Error: Command Failed" in run.stderr:
        first = next((line for line in lines if line.startswith("%Error")), f"exit status {run.returncode}")
        raise LintError(f"verilator lint of {top} ended abnormally ({first[:80]}), most likely for exceeding {limit}")
    errors = [line for line in lines if line.startswith("%Error")]
    if errors or run.returncode != 0:
        raise LintError(f"verilator lint of {top} failed (exit status {run.returncode}):\n"
                        + "\n".join(errors or lines[-20:]))
    return [line for line in lines if line.startswith("%Warning")], run


def lint(paths, top, *, waivers=(WAIVERS,), time_limit_s=TIME_LIMIT_S, memory_limit_bytes=MEMORY_LIMIT_BYTES):
    """Lint Verilog file(s) whose top module is ``top``; return the unwaived ``%Warning`` lines.

    Everything ``top`` instantiates must be among ``paths`` (stubs will do). ``waivers`` are Verilator
    control files (``.vlt``), read before the sources; ``()`` lints with no waivers. Raises
    :class:`LintError` on a Verilator error, or when the run takes longer than ``time_limit_s``
    seconds or more than ``memory_limit_bytes`` of address space.
    """
    return _lint_run(paths, top, waivers, time_limit_s, memory_limit_bytes)[0]


def lint_modules(paths, *, waivers=(WAIVERS,), time_limit_s=TIME_LIMIT_S, memory_limit_bytes=MEMORY_LIMIT_BYTES,
                 jobs=None):
    """Lint each distinct module of ``paths`` once, its children as port-only stubs; a :class:`LintReport`.

    ``paths`` are Verilog files named ``<module>.v`` (as :meth:`hw.emit.ModuleLibrary.write` and
    :func:`hw.verilog.write_fp_cores` write them); a module instantiated by another must be among
    them. Files of the same module name must hold the same text (the float cores are written both into
    ``fp/`` and beside the array), and that module is linted once. ``waivers`` (control files) apply
    to every module, with :func:`unused_waiver` of its file beside them unless ``waivers`` is ``()``;
    the limits apply to each Verilator run, as in :func:`lint`; ``jobs`` runs at once (default: one
    per CPU, at most 4), so the memory in use is at most ``jobs`` times that of the largest module.
    """
    files, texts = {}, {}
    for path in map(Path, paths):
        name, text = path.stem, path.read_text()
        if name in texts and texts[name] != text:
            raise LintError(f"two different modules named {name}: {files[name]} and {path}")
        files.setdefault(name, path)
        texts[name] = text
    jobs = jobs or min(4, os.cpu_count() or 1)
    with tempfile.TemporaryDirectory(prefix="mppi-lint-") as tmp:
        tmp = Path(tmp)
        runs = []                                                  # (module, sources, control files)
        for name, path in files.items():
            children = instantiated(texts[name], texts.keys() - {name})
            for child in children:
                stub = tmp / f"{child}.v"                          # named after the module: no DECLFILENAME
                if not stub.exists():
                    stub.write_text(port_stub(texts[child], child))
            own = list(waivers)
            if own:
                own.append(tmp / f"{name}.unused.vlt")
                own[-1].write_text("`verilator_config\n" + unused_waiver(path, texts[name]))
            runs.append((name, [path, *(tmp / f"{c}.v" for c in children)], own))
        with ThreadPoolExecutor(jobs) as pool:
            results = list(pool.map(lambda r: _lint_run(r[1], r[0], r[2], time_limit_s, memory_limit_bytes), runs))
    report = LintReport()
    for (name, _, _), (warnings, run) in zip(runs, results):
        report.modules.append(name)
        report.warnings[name] = warnings
        report.seconds[name], report.peak_bytes[name] = run.seconds, run.peak_bytes
    return report
