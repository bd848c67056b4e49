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

from dataclasses import dataclass
from pathlib import Path

from hw.bus import AxiTop, RegisterMap
from hw.emit import ModuleLibrary

from .array import RolloutArray
from .assemble import assemble_array
from .timing import ArrayTiming

__all__ = ["ArrayDesign", "build_array", "write_array"]


@dataclass
class ArrayDesign:
    """A generated array: its modules and the numbers the host and tests need."""

    cfg: object
    top: str
    library: ModuleLibrary
    array: RolloutArray
    rollout_latency: int          # datapath latency of one rollout iteration (cycles)
    terminal_latency: int
    loop_cycles: int              # L: stage recirculation period
    rollouts_per_pipeline: int    # R
    n_addr: int                   # register address of N
    settle_cycles: int = 0        # the most a start waits for the parameters to settle
    axi_top: str = ""             # the AXI4-Lite / AXI4-Stream top around ``top`` (:mod:`hw.bus.top`)
    regmap: object = None         # its :class:`hw.bus.RegisterMap`
    ii: int = 1                   # cycles between input sets of every datapath (1: spatial)

    @property
    def timing(self):
        """The static schedule's numbers (:class:`~.timing.ArrayTiming`)."""
        return ArrayTiming(self.cfg.pipelines, self.cfg.horizon, self.cfg.stage_size, self.ii, self.rollout_latency,
                           self.terminal_latency, self.settle_cycles)

    def batch_cycles(self, n):
        """Cycles from ``start`` to the last cost entering a FIFO, for a batch of ``n`` rollouts, at
        most (:meth:`~.timing.ArrayTiming.batch_cycles`: a folded array's start waits up to ii - 1
        cycles for the phase, included; a start right after a write of p up to ``settle_cycles``)."""
        return self.timing.batch_cycles(n)

    def load_cycles(self, n):
        """Host cycles to load a batch: the register writes and one input beat per rollout."""
        return self.n_addr + 1 + n


def build_array(cfg, latencies=None):
    """Elaborate the array for ``cfg`` (an :class:`hw.config.ArrayConfig`) into an :class:`ArrayDesign`."""
    lib = ModuleLibrary()
    model = cfg.build_model()
    built = assemble_array(cfg, model, latencies, instance=lib.instance, name=cfg.model_tag + cfg.fold_tag)
    top = f"mppi_array_{cfg.tag}"
    lib.emit_top(built.array, top)
    regmap = RegisterMap(cfg, model.nx, model.nu, model.params.size)
    axi_top = f"mppi_axi_{cfg.tag}"
    lib.emit_top(AxiTop(lib.instance(top, None), regmap, built.array.n_addr), axi_top)
    return ArrayDesign(cfg, top, lib, built.array, built.rollout_latency, built.terminal_latency, built.loop_cycles,
                       built.rollouts_per_pipeline, built.array.n_addr, built.settle_cycles, axi_top, regmap, built.ii)


def write_array(cfg, out_dir, latencies=None):
    """Write the array's modules, one file each, into ``out_dir``; returns ``(files, top)``."""
    design = build_array(cfg, latencies)
    return design.library.write(Path(out_dir)), design.top
