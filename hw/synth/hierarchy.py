"""The module hierarchy of a Verilog design: which modules there are and how many instances of each.

Per-module synthesis needs, for every distinct module, the number of times the whole design holds it
(instances of instances multiply). :func:`units_from_hierarchy` reads that from the design itself with
Yosys (``read_verilog; hierarchy -top; proc; write_json``), so it works on any hierarchical Verilog, whoever
wrote it.
"""

import json
import re
import tempfile
from collections import Counter
from pathlib import Path

from .flow import SynthUnit, drop_zero_memory_init
from .yosys import run_yosys

__all__ = ["instance_counts", "units_from_hierarchy", "defining_files"]

_MODULE = re.compile(r"^\s*module\s+\\?([^\s(;#]+)", re.MULTILINE)


def defining_files(files):
    """Module name -> the file (among ``files``) whose text defines it."""
    where = {}
    for path in files:
        for name in _MODULE.findall(Path(path).read_text()):
            where.setdefault(name, Path(path))
    return where


def instance_counts(modules, top):
    """Instances of every module below and including ``top``.

    Parameters
    ----------
    modules : dict
        Module name -> Counter of child module name -> instances in one copy of it.
    top : str

    Returns
    -------
    dict
        Module name -> instances in the whole design (``top``: 1), in top-down order.
    """
    if top not in modules:
        raise ValueError(f"Top module {top!r} is not defined; modules: {', '.join(sorted(modules))}")
    order, seen = [], set()

    def visit(name, stack):
        if name in stack:
            raise ValueError(f"Module {name} instantiates itself (through {' -> '.join(stack)})")
        if name in seen:
            return
        for child in modules[name]:
            visit(child, stack + (name,))
        seen.add(name)
        order.append(name)

    visit(top, ())
    order.reverse()  # parents before children
    total = Counter({top: 1})
    for name in order:
        for child, n in modules[name].items():
            total[child] += total[name] * n
    return {name: total[name] for name in order}


def units_from_hierarchy(files, top):
    """One :class:`SynthUnit` per distinct module of the design, children black-boxed.

    Parameters
    ----------
    files : sequence of path-like
        The design's Verilog files.
    top : str
        Its top module.

    Returns
    -------
    list of SynthUnit
        Top first; each with its total instance count, its direct submodules as ``blackbox`` and as
        ``files`` only those defining it and them (so an edit to one module leaves the cached results
        of the modules that do not contain it valid).
    """
    files = [Path(f) for f in files]
    for path in files:
        if not path.is_file():
            raise FileNotFoundError(f"Verilog file {path} does not exist")
    with tempfile.TemporaryDirectory(prefix="mppi-hier-") as tmp:
        names = []
        for i, path in enumerate(files):
            names.append(f"f{i}_{path.name}")
            (Path(tmp) / names[-1]).write_text(drop_zero_memory_init(path.read_text()))   # as synthesis reads it
        run_yosys(f"read_verilog {' '.join(names)}\nhierarchy -top {top}\nproc\nwrite_json hierarchy.json\n", tmp)
        design = json.loads((Path(tmp) / "hierarchy.json").read_text())["modules"]
    user = {name for name, mod in design.items() if not mod.get("attributes", {}).get("blackbox")}
    modules = {name: Counter(cell["type"] for cell in design[name].get("cells", {}).values()
                             if cell["type"] in user) for name in user}
    counts = instance_counts(modules, top)
    where = defining_files(files)
    units = []
    for name, n in counts.items():
        needed = {where.get(m) for m in (name, *modules[name])}
        own = tuple(f for f in files if f in needed) if None not in needed else tuple(files)
        units.append(SynthUnit(own, name, n, tuple(sorted(modules[name]))))
    return units
