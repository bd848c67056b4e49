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
from dataclasses import dataclass, field
from pathlib import Path

from hw.emit import instantiated, port_stub

from .runner import verilator_env

__all__ = ["WAIVERS", "TIME_LIMIT_S", "MEMORY_LIMIT_BYTES", "LintError", "LintReport", "lint", "lint_modules"]

WAIVERS = Path(__file__).with_name("lint.vlt")
TIME_LIMIT_S = 120                   # per Verilator run; the largest module (a datapath) takes ~2 s
MEMORY_LIMIT_BYTES = 3 * 2 ** 30     # address space per Verilator run; the largest module needs ~0.2 GB


class LintError(RuntimeError):
    """Verilator reported errors, or a run exceeded its time or memory limit."""


@dataclass
class LintReport:
    """What :func:`lint_modules` found: the modules linted and the unwaived warnings of each."""

    modules: list = field(default_factory=list)           # module names, in lint order
    warnings: dict = field(default_factory=dict)          # module name -> list of "%Warning-..." lines

    @property
    def count(self):
        """Number of unwaived warnings over all modules."""
        return sum(len(w) for w in self.warnings.values())

    def summary(self, limit=20):
        """The first ``limit`` warnings, one a line, then how many more."""
        lines = [w for ws in self.warnings.values() for w in ws]
        more = len(lines) - limit
        return "\n".join(lines[:limit] + ([f"... and {more} more"] if more > 0 else []))


def _limit_memory(memory_limit_bytes):
    def preexec():
        resource.setrlimit(resource.RLIMIT_AS, (memory_limit_bytes, memory_limit_bytes))
    return preexec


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


def lint(paths, top, *, waivers=(WAIVERS,), time_limit_s=TIME_LIMIT_S, memory_limit_bytes=MEMORY_LIMIT_BYTES):
    """Lint Verilog file(s) whose top module is ``top``; return the unwaived ``%Warning`` lines.

    Everything ``top`` instantiates must be among ``paths`` (stubs will do). ``waivers`` are Verilator
    control files (``.vlt``), read before the sources; ``()`` lints with no waivers. Raises :class:`LintError` on a Verilator error, or when the
    run takes longer than ``time_limit_s`` seconds or more than ``memory_limit_bytes`` of address space.
    """
    verilator_env()
    paths = [paths] if isinstance(paths, (str, os.PathLike)) else list(paths)
    cmd = ["verilator", "--lint-only", "-Wall", "-Wno-fatal", "--top-module", top,
           *map(str, waivers), *(str(Path(p).resolve()) for p in paths)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True, preexec_fn=_limit_memory(memory_limit_bytes))
    try:
        _, stderr = proc.communicate(timeout=time_limit_s)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)       # the verilator script and verilator_bin below it
        proc.communicate()
        raise LintError(f"verilator lint of {top} exceeded its time limit of {time_limit_s} s "
                        f"(raise sim.lint.TIME_LIMIT_S only if the module really is that large)") from None
    lines = stderr.splitlines()
    if any(s in stderr for s in ("bad_alloc", "Cannot allocate memory", "Out of memory", "out of memory")):
        raise LintError(f"verilator lint of {top} exceeded its memory limit of "
                        f"{memory_limit_bytes / 2 ** 30:.1f} GiB of address space")
    errors = [line for line in lines if line.startswith("%Error")]
    if errors or proc.returncode != 0:
        raise LintError(f"verilator lint of {top} failed (exit status {proc.returncode}):\n"
                        + "\n".join(errors or lines[-20:]))
    return [line for line in lines if line.startswith("%Warning")]


def lint_modules(paths, *, waivers=(WAIVERS,), **limits):
    """Lint each distinct module of ``paths`` once, its children as port-only stubs; a :class:`LintReport`.

    ``paths`` are Verilog files named ``<module>.v`` (as :meth:`hw.emit.ModuleLibrary.write` and
    :func:`hw.verilog.write_fp_cores` write them); a module instantiated by another must be among
    them. Files of the same module name must hold the same text (the float cores are written both into
    ``fp/`` and beside the array), and that module is linted once. ``waivers`` (control files) apply
    to every module, with :func:`unused_waiver` of its file beside them unless ``waivers`` is ``()``;
    ``limits`` go to :func:`lint`.
    """
    files, texts = {}, {}
    for path in map(Path, paths):
        name, text = path.stem, path.read_text()
        if name in texts and texts[name] != text:
            raise LintError(f"two different modules named {name}: {files[name]} and {path}")
        files.setdefault(name, path)
        texts[name] = text
    report = LintReport()
    with tempfile.TemporaryDirectory(prefix="mppi-lint-") as tmp:
        stubs = {}
        for name, path in files.items():
            children = instantiated(texts[name], texts.keys() - {name})
            for child in children:
                if child not in stubs:
                    stubs[child] = Path(tmp) / f"{child}.v"      # named after the module: no DECLFILENAME
                    stubs[child].write_text(port_stub(texts[child], child))
            own = list(waivers)
            if own:
                own.append(Path(tmp) / f"{name}.unused.vlt")
                own[-1].write_text("`verilator_config\n" + unused_waiver(path, texts[name]))
            report.modules.append(name)
            report.warnings[name] = lint([path, *(stubs[c] for c in children)], name, waivers=own, **limits)
    return report
