"""Hierarchical Verilog of a rollout array: each distinct module emitted once, instantiated by name.

Modules, leaves first: float cores (``fp32_<op>_l<latency>``), the rollout and terminal datapaths
(``<model>_rollout_dp``, ``<model>_terminal_dp``), the stage (``<model>_stage_s<S>_r<R>``), the
terminal stage, the pipeline (``<model>_pipeline_k<K>_s<S>_r<R>``) and the top
(``mppi_array_<tag>``). Only instance statements depend on P and K. ``<model>`` is
:attr:`hw.config.ArrayConfig.model_tag`: the model's name, with the vehicle's hash when the vehicle
is not the default, since the datapaths hold the vehicle's constants.
"""

from dataclasses import dataclass
from pathlib import Path

from hw.emit import ModuleLibrary

from .array import RolloutArray
from .assemble import assemble_array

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

    def batch_cycles(self, n):
        """Cycles from ``start`` to the last cost entering a FIFO, for a batch of ``n`` rollouts
        (at most: a start right after a write of p waits up to ``settle_cycles`` more)."""
        cfg, L = self.cfg, self.loop_cycles
        per_pipe = -(-n // cfg.pipelines)
        groups = -(-per_pipe // L)
        last_group_start = (groups - 1) * cfg.stage_size * L
        last_slot = (per_pipe - 1) - (groups - 1) * L
        return self.settle_cycles + last_group_start + last_slot + cfg.horizon * L + self.terminal_latency + 1

    def load_cycles(self, n):
        """Host cycles to load a batch: the register writes and one input beat per rollout."""
        return self.n_addr + 1 + n


def build_array(cfg, latencies=None):
    """Elaborate the array for ``cfg`` (an :class:`hw.config.ArrayConfig`) into an :class:`ArrayDesign`."""
    lib = ModuleLibrary()
    built = assemble_array(cfg, cfg.build_model(), latencies, instance=lib.instance, name=cfg.model_tag)
    top = f"mppi_array_{cfg.tag}"
    lib.emit_top(built.array, top)
    return ArrayDesign(cfg, top, lib, built.array, built.rollout_latency, built.terminal_latency, built.loop_cycles,
                       built.rollouts_per_pipeline, built.array.n_addr, built.settle_cycles)


def write_array(cfg, out_dir, latencies=None):
    """Write the array's modules, one file each, into ``out_dir``; returns ``(files, top)``."""
    design = build_array(cfg, latencies)
    return design.library.write(Path(out_dir)), design.top
