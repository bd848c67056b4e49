"""The MPPI controller: sample, ask an engine for the costs, weight, average, command.

Engine-agnostic: anything with ``costs(x0, u_seq, params) -> J`` (with ``sampling_source="onchip"``:
``costs_sampled(x0, nominal, sp, params, n) -> J``, the engine drawing the inputs itself) (x0 (13,) float32, u_seq (N, H, 4)
float32, J (N,) float32) will do, the numpy golden model and the RTL simulation alike. Everything the
controller computes after the engine is a deterministic function of the seed and the bits of J
(numpy's own float64 arithmetic, no BLAS, no threads), so two engines that return identical J give
byte-identical command sequences.

With ``averaging="onchip"`` (on-chip sampling too) the engine does the whole MPPI iteration:
``mppi_step(x0, nominal, sp, params, n, weighting=, h=, lam=) -> MppiResult`` (:mod:`hw.mppi.average`,
float32 weights and u*); the controller sends x0, the nominal, the sampling parameters and n, and
takes u* as it comes back. It never draws or regenerates the N x H inputs then; the command is a
function of the bits of u*, so two engines that return identical u* fly byte-identical flights.
"""

from dataclasses import dataclass

import numpy as np

from hw.config import SAMPLING_SOURCES
from hw.kernel.quadrotor import QuadrotorParams
from hw.mppi.weights import WEIGHTINGS as CHIP_WEIGHTINGS, check_weighting

from .onchip import SamplingParams, onchip_inputs
from .sampling import SAMPLING_MODES, nominal_sequence, sample_inputs
from .smoothing import SequenceSmoother, savitzky_golay_coefficients
from .weights import WEIGHTINGS, rollout_weights, weighted_sequence

__all__ = ["AVERAGING_MODES", "MPPIConfig", "MPPIController", "StepInfo"]

#: Where the weights and the weighted average u* are computed: on the host (float64,
#: :mod:`host.mppi.weights`) or on the chip (float32, :mod:`hw.mppi.average`, ``engine.mppi_step``).
AVERAGING_MODES = ("host", "onchip")


@dataclass(frozen=True)
class MPPIConfig:
    """Settings of the sampler and the weighting.

    Attributes
    ----------
    rollouts : N, sequences per batch (>= 1).
    horizon : H, steps per sequence (>= 1); the engine's model step is its dt.
    sigma : per-channel standard deviation (thrust N, torques N m), all > 0.
    sampling : ``"paper"`` or ``"standard"`` (see :mod:`host.mppi.sampling`).
    weighting : ``"normalized"`` or ``"median"`` (use ``h``) or ``"lambda"`` (uses ``lam``), see :mod:`host.mppi.weights`.
    h : the paper's sharpness, > 0.   lam : the classic temperature lambda, > 0.
    seed : seed of the sampler's :class:`numpy.random.Generator`; with on-chip sampling the
        generator's seed (:class:`SamplingParams`, 0 <= seed < 2^32).
    sampling_source : ``"host"`` (numpy draws U[N, H, 4] and the engine gets it) or ``"onchip"``
        (the engine draws U around the nominal with :class:`SamplingParams`, batch = the control
        step's number; the controller recomputes U with :func:`onchip_inputs` for the average).
    correlation : AR(1) correlation of the host's sampling noise along the horizon, in [0, 1) (0: white;
        see :mod:`host.mppi.sampling`); on-chip sampling draws white noise only, so it must be 0 there.
    averaging : ``"host"`` (the controller weights the costs and averages U in float64) or
        ``"onchip"`` (the engine's ``mppi_step`` returns u*, float32; needs ``sampling_source =
        "onchip"`` and a weighting the chip has, :data:`hw.mppi.weights.WEIGHTINGS`: not ``"median"``).
    """

    rollouts: int = 200
    horizon: int = 25
    sigma: tuple = (1.0, 0.02, 0.02, 0.005)
    sampling: str = "standard"
    weighting: str = "normalized"
    h: float = 20.0
    lam: float = 1.0
    seed: int = 0
    sampling_source: str = "host"
    correlation: float = 0.0
    averaging: str = "host"
    smoothing_window: int = 1
    smoothing_order: int = 0

    def __post_init__(self):
        if self.sampling_source not in SAMPLING_SOURCES:
            raise ValueError(f"MPPIConfig sampling_source {self.sampling_source!r} unknown; expected one of "
                             f"{SAMPLING_SOURCES}")
        for name in ("rollouts", "horizon"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"MPPIConfig {name} must be an integer >= 1, not {value!r}")
        if len(self.sigma) != 4 or not all(s > 0 for s in self.sigma):
            raise ValueError(f"MPPIConfig sigma must be 4 values > 0, not {self.sigma!r}")
        if self.sampling not in SAMPLING_MODES:
            raise ValueError(f"MPPIConfig sampling {self.sampling!r} unknown; expected one of {SAMPLING_MODES}")
        if self.weighting not in WEIGHTINGS:
            raise ValueError(f"MPPIConfig weighting {self.weighting!r} unknown; expected one of {WEIGHTINGS}")
        if not self.h > 0:
            raise ValueError(f"MPPIConfig h must be > 0, not {self.h!r}")
        if not self.lam > 0:
            raise ValueError(f"MPPIConfig lam must be > 0, not {self.lam!r}")
        if not 0.0 <= self.correlation < 1.0:
            raise ValueError(f"MPPIConfig correlation must be in [0, 1), not {self.correlation!r}")
        if self.correlation and self.sampling_source == "onchip":
            raise ValueError(f"MPPIConfig correlation {self.correlation!r} needs host sampling: the on-chip "
                             "generator draws white noise only")
        savitzky_golay_coefficients(self.smoothing_window, self.smoothing_order)     # ValueError naming the value
        if self.averaging not in AVERAGING_MODES:
            raise ValueError(f"MPPIConfig averaging {self.averaging!r} unknown; expected one of {AVERAGING_MODES}")
        if self.averaging == "onchip":
            if self.sampling_source != "onchip":
                raise ValueError(f"MPPIConfig averaging 'onchip' needs sampling_source 'onchip', not "
                                 f"{self.sampling_source!r}: the chip averages the inputs it drew itself")
            if self.weighting not in CHIP_WEIGHTINGS:
                raise ValueError(f"MPPIConfig weighting {self.weighting!r} is host-only; averaging 'onchip' has "
                                 f"{', '.join(CHIP_WEIGHTINGS)} (or use averaging 'host')")
            check_weighting(self.weighting, self.h, self.lam)        # h / lam also finite and > 0 in float32


@dataclass(frozen=True)
class StepInfo:
    """What one control step produced. Cost statistics are over the finite costs (NaN if none).

    With on-chip averaging the chip reports j_min and j_max (float32) but no mean and no weights:
    ``j_mean`` and ``effective_samples`` are NaN.
    """

    command: np.ndarray        # (4,) float64, the input to apply now
    u_star: np.ndarray         # (H, 4) float64, the averaged sequence
    j_min: float
    j_max: float
    j_mean: float
    nonfinite: int             # non-finite costs in this batch
    kept_previous: bool        # no finite cost: the previous command was kept
    effective_samples: float   # (sum w)^2 / sum w^2, between 1 and N (NaN if no weights)


class MPPIController:
    """Receding-horizon MPPI over an engine.

    Parameters
    ----------
    engine : rollout engine (``costs(x0, u_seq, params)``; ``costs_sampled`` with on-chip sampling,
        ``mppi_step`` with on-chip averaging).
    cost_params : :class:`host.mppi.CostParams` written to the engine with every batch.
    config : :class:`MPPIConfig`.
    vehicle : :class:`QuadrotorParams`, for the actuator limits and the initial (hover) input.

    Attributes
    ----------
    u_current : (4,) the last command (the paper's "current input" v).
    u_star : (H, 4) the last averaged sequence after smoothing (the ``standard`` warm start).
    nonfinite_costs : non-finite J seen so far.   batches_without_finite_cost : batches that had none.
    batch : the number of the next batch (on-chip sampling: the generator's batch word).
    """

    def __init__(self, engine, cost_params, config, vehicle=QuadrotorParams()):
        self.engine = engine
        self.cost_params = cost_params
        self.config = config
        self.u_min = np.asarray(vehicle.u_min, dtype=np.float64)
        self.u_max = np.asarray(vehicle.u_max, dtype=np.float64)
        self.rng = np.random.default_rng(config.seed)
        hover = np.array([vehicle.hover_thrust_n, 0.0, 0.0, 0.0])
        self.u_current = hover
        self.u_star = np.tile(hover, (config.horizon, 1))
        self.smoother = SequenceSmoother(config.smoothing_window, config.smoothing_order, hover)
        self.nonfinite_costs = 0
        self.batches_without_finite_cost = 0
        self.batch = 0
        if config.sampling_source == "onchip":       # checked now, not at the first step
            self.sampling_params(0)
        if config.averaging == "onchip" and not callable(getattr(engine, "mppi_step", None)):
            raise ValueError(f"MPPIConfig averaging 'onchip' needs an engine with mppi_step; "
                             f"{type(engine).__name__} has none")

    def sample(self):
        """The next batch u_seq[N, H, 4] float32 (draws from the generator)."""
        cfg = self.config
        nominal = nominal_sequence(cfg.sampling, self.u_current, self.u_star)
        return sample_inputs(self.rng, nominal, cfg.sigma, cfg.rollouts, self.u_min, self.u_max,
                             correlation=cfg.correlation)

    def sampling_params(self, batch):
        """:class:`SamplingParams` of batch number ``batch`` (on-chip sampling)."""
        cfg = self.config
        return SamplingParams(seed=cfg.seed, batch=batch, sigma=cfg.sigma, u_min=tuple(self.u_min),
                              u_max=tuple(self.u_max))

    def next_onchip_batch(self):
        """``(nominal (H, 4) float32, sp)`` of the next on-chip batch; advances :attr:`batch`."""
        nominal = nominal_sequence(self.config.sampling, self.u_current, self.u_star).astype(np.float32)
        sp = self.sampling_params(self.batch)
        self.batch += 1
        return nominal, sp

    def sample_onchip(self, x0):
        """One on-chip sampled batch: ``(u_seq, costs)``, the engine's costs and the inputs it drew."""
        cfg = self.config
        nominal, sp = self.next_onchip_batch()
        costs = self.engine.costs_sampled(x0, nominal, sp, self.cost_params, cfg.rollouts)
        return onchip_inputs(self.engine.cfg, sp, nominal, cfg.rollouts), costs

    def step_onchip_average(self, x0):
        """One control step with on-chip averaging: ``engine.mppi_step`` gives u*; returns :class:`StepInfo`.

        The engine gets x0, the nominal, the sampling parameters and n; u* (float32), as float64
        and smoothed, becomes the sequence and its step 0 the command. ``finite == 0`` keeps the previous command and
        sequence, as :meth:`update` does.
        """
        cfg = self.config
        nominal, sp = self.next_onchip_batch()
        res = self.engine.mppi_step(x0, nominal, sp, self.cost_params, cfg.rollouts, weighting=cfg.weighting,
                                    h=cfg.h, lam=cfg.lam)
        u_star = np.asarray(res.u_star)
        if u_star.shape != nominal.shape or u_star.dtype != np.float32:
            raise ValueError(f"engine returned u_star {u_star.dtype} {u_star.shape}; expected float32 {nominal.shape}")
        finite = int(res.finite)
        if not 0 <= finite <= cfg.rollouts:
            raise ValueError(f"engine returned finite = {finite} for a batch of {cfg.rollouts}")
        nonfinite = cfg.rollouts - finite
        self.nonfinite_costs += nonfinite
        nan = float("nan")
        if finite == 0:
            self.batches_without_finite_cost += 1
            self.smoother.keep(self.u_current)
            return StepInfo(self.u_current.copy(), self.u_star.copy(), nan, nan, nan, nonfinite, True, nan)
        self.u_star = self.smoother.smooth(u_star.astype(np.float64))
        self.u_current = self.u_star[0].copy()
        return StepInfo(self.u_current.copy(), self.u_star.copy(), float(res.j_min), float(res.j_max), nan,
                        nonfinite, False, nan)

    def update(self, u_seq, costs):
        """Fold one batch's costs into the controller state; returns :class:`StepInfo`."""
        cfg = self.config
        costs = np.asarray(costs)
        if costs.shape != (u_seq.shape[0],):
            raise ValueError(f"engine returned costs of shape {costs.shape}; expected ({u_seq.shape[0]},)")
        finite = np.isfinite(costs)
        nonfinite = int((~finite).sum())
        self.nonfinite_costs += nonfinite
        w = rollout_weights(costs, cfg.weighting, h=cfg.h, lam=cfg.lam)
        if w is None:
            self.batches_without_finite_cost += 1
            self.smoother.keep(self.u_current)
            nan = float("nan")
            return StepInfo(self.u_current.copy(), self.u_star.copy(), nan, nan, nan, nonfinite, True, nan)
        self.u_star = self.smoother.smooth(weighted_sequence(w, u_seq))
        self.u_current = self.u_star[0].copy()
        j = costs[finite].astype(np.float64)
        return StepInfo(self.u_current.copy(), self.u_star.copy(), float(j.min()), float(j.max()),
                        float(j.mean()), nonfinite, False, float(w.sum() ** 2 / (w * w).sum()))

    def step(self, x0):
        """One control step from the measured state ``x0`` (cast to float32 (13,)); returns :class:`StepInfo`.

        A batch without any finite cost keeps the previous command and the previous sequence and is
        counted in :attr:`batches_without_finite_cost`. With ``averaging="onchip"`` see
        :meth:`step_onchip_average`.
        """
        x0 = np.asarray(x0, dtype=np.float32)
        if self.config.averaging == "onchip":
            return self.step_onchip_average(x0)
        if self.config.sampling_source == "onchip":
            return self.update(*self.sample_onchip(x0))
        u_seq = self.sample()
        return self.update(u_seq, self.engine.costs(x0, u_seq, self.cost_params))
