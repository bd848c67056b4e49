"""Hierarchical Verilog of a rollout array: each distinct module emitted once, instantiated by name.

Modules, leaves first: float cores (``fp32_<op>_l<latency>``), the rollout and terminal datapaths
(``<model>_rollout_dp``, ``<model>_terminal_dp``), the stage (``<model>_stage_s<S>_r<R>``), the
terminal stage, the pipeline (``<model>_pipeline_k<K>_s<S>_r<R>``) and the top
(``mppi_array_<tag>``), then the AXI top around it (``mppi_axi_<tag>``, :mod:`hw.bus.top`). Only
instance statements depend on P and K. ``<model>`` is
:attr:`hw.config.ArrayConfig.model_tag`: the model's name, with the vehicle's hash when the vehicle
is not the default, since the datapaths hold the vehicle's constants, then
:attr:`~hw.config.ArrayConfig.fold_tag` (e.g. ``_f4_4_1``) when the array is folded.
"""

import dataclasses
from dataclasses import dataclass
from pathlib import Path

from hw.bus import AxiTop
from hw.emit import ModuleLibrary

from .assemble import AssembledArray, assemble_array

__all__ = ["ArrayDesign", "build_array", "write_array"]


@dataclass(kw_only=True)
class ArrayDesign(AssembledArray):
    """A generated array: every fact of :class:`~.assemble.AssembledArray`, with its emitted modules
    (``library``) and the names of its tops: ``top`` the array (native ports), ``axi_top`` the AXI
    shell around it (:mod:`hw.bus.top`)."""

    top: str
    library: ModuleLibrary
    axi_top: str = ""

    @classmethod
    def of(cls, built, **fields):
        """The design of an assembled array (:class:`~.assemble.AssembledArray`), with ``fields``
        (``top``, ``library``, ``axi_top``) beside its facts."""
        return cls(**{f.name: getattr(built, f.name) for f in dataclasses.fields(AssembledArray)}, **fields)


def build_array(cfg, latencies=None):
    """Elaborate the array for ``cfg`` (an :class:`hw.config.ArrayConfig`) into an :class:`ArrayDesign`."""
    lib = ModuleLibrary()
    built = assemble_array(cfg, cfg.build_model(), latencies, instance=lib.instance, name=cfg.model_tag + cfg.fold_tag)
    top, axi_top = built.modules["array"], built.modules["axi"]
    lib.emit_top(built.array, top)
    lib.emit_top(AxiTop(lib.instance(top, None), built.regmap), axi_top)
    return ArrayDesign.of(built, top=top, library=lib, axi_top=axi_top)


def write_array(cfg, out_dir, latencies=None):
    """Write the array's modules, one file each, into ``out_dir``; returns ``(files, top)``."""
    design = build_array(cfg, latencies)
    return design.library.write(Path(out_dir)), design.top
