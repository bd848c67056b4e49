"""Where every word of a batch goes and comes from, for one array shape: the one definition.

The native register map (word addresses of ``cfg_addr``, :mod:`.regfile`), the input stream
(``i_u`` / ``s_axis_u`` beats, :func:`.loader.input_beats`), the result words of a batch averaged
on chip and the words a batch moves each way are all derived here from the shape
(:class:`hw.config.ArrayConfig`) and the model's sizes. The register file, the array, the AXI top
and its register map (:mod:`hw.bus.regmap`), the engines (:mod:`sim.engines`), the link budget
(:mod:`host.link`) and the cycle figures (:class:`hw.rollout.assemble.AssembledArray`) read it;
none recomputes it.

Native register map (one 32-bit word per address; :data:`CFG_ADDR_BITS` wide):

=========================  =============================================================
``0 .. nx-1``              x0[k], the initial state (float32 bits)
``nx .. nx+np-1``          p[k], the cost parameters (float32 bits)
``n_addr = nx+np``         N, the batch size (unsigned integer)
``sampling_addr ..``       on-chip sampling only (``n_sampling`` words): seed, batch (uint32),
                           sigma[c], u_min[c], u_max[c] (float32 bits)
``averaging_addr ..``      on-chip averaging only (:data:`AVERAGING_REGISTERS`)
=========================  =============================================================
"""

from dataclasses import dataclass

from hw.kernel.sampling import sampling_register_names

__all__ = ["HostLayout", "CFG_ADDR_BITS", "AVERAGING_REGISTERS", "RESULT_SCALARS"]

#: Width of the native ``cfg_addr`` port (word addresses; AXI has its own, :data:`hw.bus.regmap.AXIL_ADDR_BITS`).
CFG_ADDR_BITS = 8
#: Averaging registers after the sampling words (on-chip averaging).
AVERAGING_REGISTERS = ("AVG_ENABLE", "AVG_MODE", "AVG_TEMPERATURE")
#: Result words after u* (H * nu words) of a batch averaged on chip: float32 bits, ``finite`` a uint32.
RESULT_SCALARS = ("j_min", "j_max", "weight_sum", "finite")


@dataclass(frozen=True)
class HostLayout:
    """The host-visible layout of one array shape.

    Parameters
    ----------
    horizon, stage_size, stages, max_rollouts : H, S, K = H / S, NMAX.
    nx, nu, n_params : the model's sizes.
    onchip_sampling, onchip_averaging : ``cfg.sampling == "onchip"``, ``cfg.averaging == "onchip"``.

    Raises
    ------
    ValueError
        The registers do not fit :data:`CFG_ADDR_BITS` (names every count).
    """

    horizon: int
    stage_size: int
    stages: int
    max_rollouts: int
    nx: int
    nu: int
    n_params: int
    onchip_sampling: bool = False
    onchip_averaging: bool = False

    @classmethod
    def of(cls, cfg, nx, nu, n_params):
        """The layout of array ``cfg`` (:class:`hw.config.ArrayConfig`) for a model of these sizes."""
        return cls(cfg.horizon, cfg.stage_size, cfg.stages, cfg.max_rollouts, nx, nu, n_params,
                   cfg.sampling == "onchip", cfg.averaging == "onchip")

    def __post_init__(self):
        if self.registers > 2 ** CFG_ADDR_BITS:
            extra = f", sampling: {self.n_sampling}" if self.n_sampling else ""
            extra += f", averaging: {self.n_averaging}" if self.n_averaging else ""
            raise ValueError(f"{self.registers} registers (x0: {self.nx}, p: {self.n_params}, N: 1{extra}) do not "
                             f"fit the {CFG_ADDR_BITS}-bit cfg_addr, which addresses {2 ** CFG_ADDR_BITS}")

    # -- native register map (word addresses) --------------------------------------------------
    @property
    def params_addr(self):
        """Address of p[0] (x0[k] is at k)."""
        return self.nx

    @property
    def n_addr(self):
        """Address of N: writing it announces a batch."""
        return self.nx + self.n_params

    @property
    def sampling_names(self):
        """Names of the sampling words in address order (on-chip sampling; else empty)."""
        return tuple(sampling_register_names(self.nu)) if self.onchip_sampling else ()

    @property
    def n_sampling(self):
        return len(self.sampling_names)

    @property
    def sampling_addr(self):
        """Address of the first sampling word (seed)."""
        return self.n_addr + 1

    @property
    def averaging_names(self):
        """:data:`AVERAGING_REGISTERS` with on-chip averaging, else empty."""
        return AVERAGING_REGISTERS if self.onchip_averaging else ()

    @property
    def n_averaging(self):
        return len(self.averaging_names)

    @property
    def averaging_addr(self):
        """Address of AVG_ENABLE."""
        return self.sampling_addr + self.n_sampling

    @property
    def registers(self):
        """Register words: x0, p, N, the sampling and the averaging words; a host writes all of them for
        every batch (the parameters move with the reference, the sampling key with the batch)."""
        return self.n_addr + 1 + self.n_sampling + self.n_averaging

    # -- input stream ----------------------------------------------------------------------------
    @property
    def beat_words(self):
        """Float32 words of an input beat: K * nu, one iteration s of a rollout (word k * nu + c is
        channel c at step k * S + s)."""
        return self.stages * self.nu

    @property
    def rollouts_per_batch(self):
        """Rollouts a batch's input stream carries: ``None`` (N) or 1 (on-chip sampling: the nominal)."""
        return 1 if self.onchip_sampling else None

    def input_beats(self, n):
        """Input beats of a batch of ``n`` rollouts: S per rollout sent (the nominal's S on chip).
        ``n`` may be an Amaranth value (the AXI top counts with it)."""
        return self.stage_size * (self.rollouts_per_batch or n)

    # -- results ----------------------------------------------------------------------------------
    @property
    def result_names(self):
        """Words of a batch averaged on chip, in the order they leave (index k on ``o_cost``):
        ``u_star[t][c]`` at k = t * nu + c, then :data:`RESULT_SCALARS`; empty without on-chip averaging."""
        if not self.onchip_averaging:
            return ()
        return tuple(f"u_star[{t}][{c}]" for t in range(self.horizon) for c in range(self.nu)) + RESULT_SCALARS

    @property
    def result_words(self):
        """H * nu + 4 with on-chip averaging, else 0."""
        return len(self.result_names)

    def result_word(self, name):
        """Index k of result word ``name`` (e.g. ``"j_min"``)."""
        return self.result_names.index(name)

    # -- what a batch moves ---------------------------------------------------------------------
    def batch_words(self, n):
        """32-bit words the host writes for a batch of ``n`` on the native bus: every register, then the
        input beats' words (with on-chip sampling one rollout's, the nominal, whatever ``n``)."""
        return self.registers + self.input_words(n)

    def input_words(self, n):
        """Float32 words of a batch's input beats."""
        return self.beat_words * self.input_beats(n)

    def output_words(self, n, averaged=False):
        """Words (one 64-bit beat each, index and word) a batch sends back: the result words when
        ``averaged`` (on-chip averaging), else ``n`` costs."""
        if averaged and not self.onchip_averaging:
            raise ValueError("a batch is averaged on chip only with on-chip averaging")
        return self.result_words if averaged else n
