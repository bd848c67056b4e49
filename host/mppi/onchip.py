"""On-chip sampling, seen from the host: the sampling parameters and the inputs the chip draws.

With ``ArrayConfig(sampling="onchip")`` the host sends the chip only the nominal sequence (H x nu
float32) and :class:`SamplingParams`; every stage draws its rollouts' inputs itself,
u = clip(nominal[t] + sigma * eps(seed, batch, i, t, c), u_min, u_max) (:mod:`hw.kernel.sampling`).
:func:`onchip_inputs` recomputes those inputs bit for bit in numpy (the same DSL code the RTL is
compiled from), so the host can average them with the returned costs' weights.
"""

import math
from dataclasses import dataclass

import numpy as np

from hw.engine_protocol import check_nominal
from hw.kernel import MODELS
from hw.kernel.noise import STEP_LIMIT
from hw.kernel.sampling import sampled_inputs

__all__ = ["SamplingParams", "onchip_inputs", "COUNTER_LIMIT"]

#: seed and batch are uint32 key words of the generator: 0 <= value < 2^32.
COUNTER_LIMIT = 1 << 32


def _index(name, value):
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise TypeError(f"SamplingParams {name} must be an integer, not {value!r}")
    if not 0 <= int(value) < COUNTER_LIMIT:
        raise ValueError(f"SamplingParams {name} {int(value)} outside the counter's range [0, 2**32)")
    return int(value)


def _floats(name, values):
    try:
        values = tuple(float(v) for v in values)
    except (TypeError, ValueError):
        raise TypeError(f"SamplingParams {name} must be a sequence of numbers, not {values!r}") from None
    if not values:
        raise ValueError(f"SamplingParams {name} must have one value per input channel, not {values!r}")
    bad = [v for v in values if not math.isfinite(v)]
    if bad:
        raise ValueError(f"SamplingParams {name} must be finite, not {bad[0]!r} (in {values!r})")
    return values


@dataclass(frozen=True)
class SamplingParams:
    """What a stage needs to draw its inputs: generator key, per-channel spread and limits.

    Parameters
    ----------
    seed, batch : the generator's key words, integers in [0, 2^32). ``batch`` should change every
        batch (the controller passes its control-step counter).
    sigma : per-channel standard deviation, finite and > 0 (input units).
    u_min, u_max : per-channel limits, finite, u_min <= u_max.
    color : coefficient a of colored noise, 0 <= a < 1; only 0.0 (white noise) is built.

    Raises
    ------
    TypeError, ValueError
        Naming the field and the value: an index that is not an integer in [0, 2^32), a sigma <= 0
        or non-finite, a non-finite limit, u_min > u_max, lengths that differ, color outside [0, 1)
        (or not 0.0: colored noise is not built yet).
    """

    seed: int = 0
    batch: int = 0
    sigma: tuple = (1.0, 0.02, 0.02, 0.005)
    u_min: tuple = (0.0, -1.0, -1.0, -0.19)
    u_max: tuple = (24.0, 1.0, 1.0, 0.19)
    color: float = 0.0

    def __post_init__(self):
        set_ = lambda name, value: object.__setattr__(self, name, value)
        set_("seed", _index("seed", self.seed))
        set_("batch", _index("batch", self.batch))
        for name in ("sigma", "u_min", "u_max"):
            set_(name, _floats(name, getattr(self, name)))
        if not len(self.sigma) == len(self.u_min) == len(self.u_max):
            raise ValueError(f"SamplingParams sigma, u_min, u_max must have one value per channel each, not "
                             f"{len(self.sigma)}, {len(self.u_min)}, {len(self.u_max)}")
        bad = [s for s in self.sigma if not s > 0]
        if bad:
            raise ValueError(f"SamplingParams sigma must be > 0 on every channel, not {bad[0]!r} (in {self.sigma!r})")
        for c, (lo, hi) in enumerate(zip(self.u_min, self.u_max)):
            if lo > hi:
                raise ValueError(f"SamplingParams u_min[{c}] = {lo!r} is above u_max[{c}] = {hi!r}")
        if isinstance(self.color, bool) or not isinstance(self.color, (int, float, np.floating)) \
                or not 0 <= self.color < 1:
            raise ValueError(f"SamplingParams color must be a number in [0, 1), not {self.color!r}")
        if self.color != 0:
            raise ValueError(f"SamplingParams color {self.color!r}: colored noise is not built yet; use 0.0")
        set_("color", float(self.color))
        for name in ("sigma", "u_min", "u_max"):        # the values the chip gets must be float32 numbers
            values = np.asarray(getattr(self, name), dtype=np.float64)
            with np.errstate(over="ignore"):
                as32 = values.astype(np.float32)
            if not np.all(np.isfinite(as32)):
                raise ValueError(f"SamplingParams {name} {getattr(self, name)!r} overflows float32")
        if np.any(np.asarray(self.sigma, dtype=np.float32) <= 0):
            raise ValueError(f"SamplingParams sigma {self.sigma!r} has a value that is 0 in float32")

    @property
    def nu(self):
        return len(self.sigma)

    def words(self):
        """The sampling registers' uint32 words: seed, batch, sigma[c], u_min[c], u_max[c] (float32 bits)."""
        floats = np.array(self.sigma + self.u_min + self.u_max, dtype=np.float32).view(np.uint32)
        return np.concatenate([np.array([self.seed, self.batch], dtype=np.uint32), floats])

    def with_batch(self, batch):
        """The same parameters for another batch."""
        return SamplingParams(self.seed, batch, self.sigma, self.u_min, self.u_max, self.color)


def onchip_inputs(cfg, sp, nominal, n):
    """The inputs an on-chip sampling array draws for rollouts 0 .. n-1: (n, H, nu) float32, bit for bit.

    Parameters
    ----------
    cfg : :class:`hw.config.ArrayConfig` (any shape and any ``sampling``: the inputs depend on H and
        the model only, never on P, S or the folding).
    sp : :class:`SamplingParams`, one value per input channel of the model.
    nominal : (H, nu) float32, finite.   n : 1 <= n <= cfg.max_rollouts.

    Raises
    ------
    TypeError, ValueError
        Naming the bad argument, before any work.
    """
    if not isinstance(sp, SamplingParams):
        raise TypeError(f"sp must be a host.mppi.SamplingParams, not {type(sp).__name__}")
    nu = len(MODELS[cfg.model].input_names)
    if sp.nu != nu:
        raise ValueError(f"SamplingParams has {sp.nu} channels; model {cfg.model!r} has {nu} inputs")
    nominal = check_nominal(cfg, nominal, nu)
    if cfg.horizon >= STEP_LIMIT:
        raise ValueError(f"horizon {cfg.horizon} outside the generator's step range [0, {STEP_LIMIT})")
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not 1 <= n <= cfg.max_rollouts:
        raise ValueError(f"n = {n!r} rollouts; this array takes 1 to {cfg.max_rollouts}")
    f32 = lambda values: np.asarray(values, dtype=np.float32)
    return sampled_inputs(sp.seed, sp.batch, f32(sp.sigma), f32(sp.u_min), f32(sp.u_max), nominal, int(n))
