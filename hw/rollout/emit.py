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

__all__ = ["ArrayDesign", "MppiCycles", "build_array", "write_array", "ARBITER_CYCLES"]

#: Cycles from a cost entering its pipeline's FIFO to its transfer from the arbiter's output register,
#: when the arbiter is free and ``o_cost`` ready (the FIFO's read, the registered output slot).
ARBITER_CYCLES = 2


@dataclass(frozen=True)
class MppiCycles:
    """Cycles of one MPPI iteration on an averaging array (:meth:`ArrayDesign.mppi_cycles`)."""

    rollouts: int                 # start to the N-th cost at the averaging unit
    averaging: int                # the unit's start to its done
    results: int                  # the result words on o_cost, one per cycle

    @property
    def total(self):
        """Start to the last result word."""
        return self.rollouts + self.averaging + self.results

    @property
    def averaging_share(self):
        """Averaging and result words over the rollouts (the issue's "averaging adds" figure)."""
        return (self.averaging + self.results) / self.rollouts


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
    sampling_addr: int = 0        # on-chip sampling: register address of the first sampling word
    n_sampling: int = 0           # on-chip sampling: sampling words (0: host sampling)
    averager: object = None       # on-chip averaging: the :class:`hw.mppi.averager.Averager` (for its cycles)
    averaging_addr: int = 0       # on-chip averaging: register address of AVG_ENABLE
    n_results: int = 0            # on-chip averaging: result words per averaged batch (H * nu + 4)
    terminal_ii: int = 0          # the terminal datapath's II when slower than ``ii`` (0: ``ii``)

    @classmethod
    def of(cls, built, **fields):
        """The design of an assembled array (:class:`~.assemble.AssembledArray`): its figures, with
        ``fields`` (``cfg``, ``top``, ``library``, ``axi_top``, ``regmap``) beside them."""
        array = built.array
        return cls(**fields, array=array, rollout_latency=built.rollout_latency,
                   terminal_latency=built.terminal_latency, loop_cycles=built.loop_cycles,
                   rollouts_per_pipeline=built.rollouts_per_pipeline, n_addr=array.n_addr,
                   settle_cycles=built.settle_cycles, ii=built.ii, sampling_addr=array.sampling_addr,
                   n_sampling=array.n_sampling, averager=built.averager, averaging_addr=array.averaging_addr,
                   n_results=array.n_results, terminal_ii=built.terminal_ii)

    @property
    def timing(self):
        """The static schedule's numbers (:class:`~.timing.ArrayTiming`)."""
        return ArrayTiming(self.cfg.pipelines, self.cfg.horizon, self.cfg.stage_size, self.ii, self.rollout_latency,
                           self.terminal_latency, self.settle_cycles, self.terminal_ii)

    def batch_cycles(self, n):
        """Cycles from ``start`` to the last cost entering a FIFO, for a batch of ``n`` rollouts, at
        most (:meth:`~.timing.ArrayTiming.batch_cycles`: a folded array's start waits up to
        ``timing.align - 1`` cycles for the phase, included; a start right after a write of p up to ``settle_cycles``)."""
        return self.timing.batch_cycles(n)

    def mppi_cycles(self, n):
        """On-chip averaging: :class:`MppiCycles` of a batch of ``n`` rollouts averaged on chip, from the
        cycle ``start`` is accepted to the first cycle ``done`` is high (the cycle after the last result
        word's transfer), with ``o_cost`` always ready; at most that for a folded array (its start
        waits 0 .. align - 1 cycles for the phase, counted as align - 1;
        :attr:`~.timing.ArrayTiming.align`).

        ``rollouts``: start to the N-th cost leaving the arbiter, which starts the unit
        (:meth:`~.timing.ArrayTiming.drain_cycles`: the static schedule's arrivals, queued one per cycle
        through the arbiter, :data:`ARBITER_CYCLES` behind the FIFO at the earliest);
        ``averaging``: :meth:`hw.mppi.averager.Averager.cycles` (start to done; a batch without a
        finite cost takes n + 4); ``results``: the H * nu + 4 words, one per cycle.
        """
        if self.averager is None:
            raise ValueError(f"{self.top} has no averaging unit (averaging {self.cfg.averaging!r}); "
                             "mppi_cycles needs ArrayConfig(averaging='onchip')")
        rollouts = self.timing.drain_cycles(n, arbiter=ARBITER_CYCLES)
        return MppiCycles(rollouts, self.averager.cycles(n), self.n_results)

    def bytes_per_batch(self, n):
        """Bytes the host sends the chip for a batch of ``n`` (32-bit register writes and input beats,
        H x nu float32 a rollout): N, x0, p, then n rollouts; on-chip sampling: the sampling words and
        one rollout, the nominal (on-chip averaging: and the three averaging words)."""
        beat = 4 * self.cfg.horizon * self.array.nu           # one rollout's S beats
        if self.n_sampling:
            return 4 * (self.n_addr + 1 + self.n_sampling + self.n_averaging) + beat
        return 4 * (self.n_addr + 1) + n * beat

    @property
    def n_averaging(self):
        """Averaging registers (3 with on-chip averaging, else 0)."""
        return self.array.n_averaging

    def bytes_from_chip(self, n, averaged=True):
        """Bytes the chip sends back for a batch of ``n`` on the native bus (48-bit index + word beats,
        counted as 8 bytes, as on AXI): the result words when ``averaged`` (on-chip averaging), else n costs."""
        return 8 * (self.n_results if averaged and self.averager is not None else n)

    def load_cycles(self, n):
        """Host cycles to load a batch: the register writes and S input beats per rollout, one cycle
        each (on-chip sampling: the sampling words (and averaging words) too, and the nominal's S beats)."""
        beats = 1 if self.n_sampling else n
        return self.n_addr + 1 + (self.n_sampling + self.n_averaging if self.n_sampling else 0) + beats * self.cfg.stage_size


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
    return ArrayDesign.of(built, cfg=cfg, top=top, library=lib, axi_top=axi_top, regmap=regmap)


def write_array(cfg, out_dir, latencies=None):
    """Write the array's modules, one file each, into ``out_dir``; returns ``(files, top)``."""
    design = build_array(cfg, latencies)
    return design.library.write(Path(out_dir)), design.top
