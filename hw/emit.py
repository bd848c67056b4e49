"""Verilog emission: deterministic module names, each distinct module emitted once.

Amaranth emits one Verilog module per *instance*: a datapath of 150 float cores would repeat the
adder 40 times. :class:`ModuleLibrary` instead emits a component the first time its module name is
asked for and hands back a :class:`BlackBox` with the same ports, which elaborates to an
``Instance`` of that module by name; parents built from black boxes therefore contain only their own
logic, and the Verilog size does not grow with the number of instances.

The same split serves the lint (``sim.lint``): :func:`port_stub` turns an emitted module into a
port-only stand-in and :func:`instantiated` names the modules a text instantiates, so each distinct
module is linted once, on its own, with its children as black boxes.
"""

import re
from pathlib import Path

from amaranth.back import verilog
from amaranth.hdl import ClockSignal, Instance, ResetSignal
from amaranth.lib import wiring
from amaranth.lib.wiring import In

__all__ = ["to_verilog", "write_verilog", "port_stub", "instantiated", "BlackBox", "ModuleLibrary"]


def to_verilog(component, name):
    """Verilog text of an Amaranth component; its top module is called ``name``."""
    return verilog.convert(component, name=name, emit_src=False)


def write_verilog(component, name, out_dir):
    """Write ``out_dir/name.v`` (unchanged files keep their timestamp); return its path."""
    return _write(Path(out_dir) / f"{name}.v", to_verilog(component, name))


def _write(path, text):
    path.parent.mkdir(parents=True, exist_ok=True)
    if not path.exists() or path.read_text() != text:
        path.write_text(text)
    return path


def _port_names(text, name):
    match = re.search(rf"^module\s+{re.escape(name)}\s*\(([^)]*)\)", text, re.MULTILINE)
    if match is None:
        raise RuntimeError(f"module {name} not found in its own Verilog")
    return {p.strip() for p in match.group(1).split(",") if p.strip()}


def _module_body(text, name):
    """The text of module ``name`` in ``text``, from its header to its ``endmodule``."""
    match = re.search(rf"^module\s+{re.escape(name)}\s*\(.*?^endmodule\b", text, re.MULTILINE | re.DOTALL)
    if match is None:
        raise RuntimeError(f"module {name} not found in its own Verilog")
    return match.group(0)


def port_stub(text, name):
    """Verilog of a port-only stand-in for module ``name`` of ``text``: its header and port declarations.

    The parent of ``name`` can then be elaborated (pin names, widths and directions checked) without
    elaborating ``name`` itself. The stub drives nothing and reads nothing; the two warnings that
    follow from that (outputs undriven, inputs unused) are switched off inside it.
    """
    body = _module_body(text, name)
    header = re.match(r"module\s+\S+\s*\([^)]*\);", body).group(0)
    ports = re.findall(r"^[ \t]*(?:input|output|inout)\b[^;]*;", body, re.MULTILINE)
    return "\n".join([
        f"// Port-only stand-in for {name} (generated for the lint; {name} is linted on its own).",
        header,
        "  /* verilator lint_off UNDRIVEN */",
        "  /* verilator lint_off UNUSEDSIGNAL */",
        *(f"  {port.strip()}" for port in ports),
        "endmodule",
        "",
    ])


def instantiated(text, names):
    """The members of ``names`` (module names) that ``text`` instantiates, in first-use order."""
    found = re.findall(r"^[ \t]*([^\s(]+)[ \t]+[^\s(]+[ \t]*\(", text, re.MULTILINE)   # "<module> <instance> ("
    names = set(names)
    return list(dict.fromkeys(m for m in found if m in names))


def _mark_hier_block(text, name):
    marked, count = re.subn(rf"^(module\s+{re.escape(name)}\s*\([^)]*\);)", r"\1 /*verilator hier_block*/",
                            text, count=1, flags=re.MULTILINE)
    if count != 1:
        raise RuntimeError(f"module {name} header not found in its own Verilog")
    return marked


class BlackBox(wiring.Component):
    """Stands in for an emitted module: same signature, elaborates to ``Instance(module_name, ...)``."""

    def __init__(self, signature, module_name, clocked):
        self.module_name = module_name
        self._clocked = clocked
        super().__init__(signature)

    def elaborate(self, platform):
        ports = {}
        if self._clocked:
            ports.update(i_clk=ClockSignal("sync"), i_rst=ResetSignal("sync"))
        for path, member, value in self.signature.flatten(self):
            port = "__".join(str(p) for p in path)
            ports[("i_" if member.flow == In else "o_") + port] = value
        return Instance(self.module_name, **ports)


class ModuleLibrary:
    """Distinct modules of a design, emitted once each, in the order first asked for.

    ``instance(name, build)`` returns a fresh :class:`BlackBox` of module ``name``; ``build()`` (a
    component) is called and emitted only the first time ``name`` is seen.
    """

    def __init__(self):
        self.texts = {}        # module name -> Verilog text
        self._meta = {}        # module name -> (signature, clocked)
        self.counts = {}       # module name -> number of instances handed out

    def instance(self, name, build, *, separate=False):
        """A black box of module ``name``; ``build()`` makes the component the first time.

        ``separate`` marks the module ``/*verilator hier_block*/`` so that Verilator (run with
        ``--hierarchical``) compiles it once however many instances there are; other tools read
        the mark as a comment. Worth it for big modules with many instances (datapaths): Verilator
        otherwise generates code per instance. Small modules (float cores) are better inlined into
        them: one hierarchical block per core costs a call per core per evaluation, 4.5x slower.
        """
        if name not in self.texts:
            component = build()
            text = to_verilog(component, name)
            if separate:
                text = _mark_hier_block(text, name)
            self.add(name, text, component.signature)
        signature, clocked = self._meta[name]
        self.counts[name] += 1
        return BlackBox(signature, name, clocked)

    def add(self, name, text, signature):
        """Record an emitted module (a top, or a module emitted by other means)."""
        ports = _port_names(text, name)
        self.texts[name] = text
        self._meta[name] = (signature, "clk" in ports)
        self.counts.setdefault(name, 0)

    def emit_top(self, component, name):
        """Emit a top-level component (which may contain black boxes of this library)."""
        self.add(name, to_verilog(component, name), component.signature)

    def write(self, out_dir):
        """One file per module, ``out_dir/<module>.v``; returns the paths (dependencies first)."""
        return [_write(Path(out_dir) / f"{name}.v", text) for name, text in self.texts.items()]

    def line_count(self):
        return sum(len(text.splitlines()) for text in self.texts.values())
