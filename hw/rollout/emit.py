"""Hierarchical Verilog of a rollout array: each distinct module emitted once, instantiated by name.

Modules, leaves first: float cores (``fp32_<op>_l<latency>``), the rollout and terminal datapaths
(``<model>_rollout_dp``, ``<model>_terminal_dp``), the stage (``<model>_stage_s<S>_r<R>``), the
terminal stage, the pipeline (``<model>_pipeline_k<K>_s<S>_r<R>``) and the top
(``mppi_array_<tag>``), then the AXI top around it (``mppi_axi_<tag>``, :mod:`hw.bus.top`). Only instance statements depend on P and K. ``<model>`` is
:attr:`hw.config.ArrayConfig.model_tag`: the model's name, with the vehicle's hash when the vehicle
is not the default, since the datapaths hold the vehicle's constants.
"""

from dataclasses import dataclass
from pathlib import Path

from hw.bus import AxiTop, RegisterMap
from hw.dataflow import Datapath
from hw.emit import ModuleLibrary
from hw.fp import core_name, make_core
from hw.kernel import trace_stages

from .array import RolloutArray
from .pipeline import Pipeline
from .stage import RolloutStage, index_bits
from .terminal import TerminalStage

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
    axi_top: str = ""             # the AXI4-Lite / AXI4-Stream top around ``top`` (:mod:`hw.bus.top`)
    regmap: object = None         # its :class:`hw.bus.RegisterMap`

    def batch_cycles(self, n):
        """Cycles from ``start`` to the last cost entering a FIFO, for a batch of ``n`` rollouts."""
        cfg, L = self.cfg, self.loop_cycles
        per_pipe = -(-n // cfg.pipelines)
        groups = -(-per_pipe // L)
        last_group_start = (groups - 1) * cfg.stage_size * L
        last_slot = (per_pipe - 1) - (groups - 1) * L
        return last_group_start + last_slot + cfg.horizon * L + self.terminal_latency + 1

    def load_cycles(self, n):
        """Host cycles to load a batch: the register writes and one input beat per rollout."""
        return self.n_addr + 1 + n


def build_array(cfg, latencies=None):
    """Elaborate the array for ``cfg`` (an :class:`hw.config.ArrayConfig`) into an :class:`ArrayDesign`."""
    model, name = cfg.build_model(), cfg.model_tag
    rollout_graph, terminal_graph = trace_stages(model)
    lib = ModuleLibrary()
    core = lambda op, latency: lib.instance(core_name(op, latency), lambda: make_core(op, latency))
    rollout_dp = Datapath(rollout_graph, latencies, core_factory=core)
    terminal_dp = Datapath(terminal_graph, latencies, core_factory=core)
    R = -(-cfg.max_rollouts // cfg.pipelines)
    S, K = cfg.stage_size, cfg.stages
    nx, nu, n_p = model.nx, model.nu, model.params.size
    dp_name, term_dp_name = f"{name}_rollout_dp", f"{name}_terminal_dp"

    def make_stage():
        dp = lib.instance(dp_name, lambda: rollout_dp, separate=True)
        return RolloutStage(dp, rollout_dp.latency, nx, nu, n_p, S, R)

    def make_terminal():
        dp = lib.instance(term_dp_name, lambda: terminal_dp, separate=True)
        return TerminalStage(dp, terminal_dp.latency, nx, n_p, index_bits(R))

    stage_name = f"{name}_stage_s{S}_r{R}"
    pipe_name = f"{name}_pipeline_k{K}_s{S}_r{R}"

    def make_pipeline():
        stages = [lib.instance(stage_name, make_stage) for _ in range(K)]
        terminal = lib.instance(f"{name}_terminal_r{R}", make_terminal)
        return Pipeline(stages, terminal, nx, nu, n_p, index_bits(R), S, R)

    pipes = [lib.instance(pipe_name, make_pipeline) for _ in range(cfg.pipelines)]
    array = RolloutArray(cfg, pipes, nx, nu, n_p, rollout_dp.latency + 1, R)
    top = f"mppi_array_{cfg.tag}"
    lib.emit_top(array, top)
    regmap = RegisterMap(cfg, nx, nu, n_p)
    axi_top = f"mppi_axi_{cfg.tag}"
    lib.emit_top(AxiTop(lib.instance(top, None), regmap, array.n_addr), axi_top)
    return ArrayDesign(cfg, top, lib, array, rollout_dp.latency, terminal_dp.latency, rollout_dp.latency + 1, R,
                       array.n_addr, axi_top, regmap)


def write_array(cfg, out_dir, latencies=None):
    """Write the array's modules, one file each, into ``out_dir``; returns ``(files, top)``."""
    design = build_array(cfg, latencies)
    return design.library.write(Path(out_dir)), design.top
