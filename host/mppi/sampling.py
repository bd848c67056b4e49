"""Input sampling: N perturbed input sequences around a nominal one, clipped to the actuator limits.

Two nominals (``SAMPLING_MODES``):

``paper``
    Algorithm 1 of the paper: every sequence is drawn from N(v, sigma) with v the current input
    (the last command) repeated over the whole horizon.
``standard``
    The usual MPPI warm start: the previous optimal sequence u*[H, 4] shifted one step earlier, its
    last step repeated, so the plan made at the last control step is refined rather than rebuilt.

Smoother sampling (``correlation`` a, 0 <= a < 1): the noise of each sequence is an AR(1) process
along the horizon, e_0 = n_0, e_t = a e_{t-1} + sqrt(1 - a^2) n_t, n_t white N(0, 1): every step
keeps the standard deviation sigma, but neighbouring steps are correlated (a) so a sequence's torque
noise does not average out over the horizon as white noise does: its attitude, hence its lateral
excursion, wanders about sqrt((1 + a) / (1 - a)) times further (a = 0.8: 3x), which lets a 0.5 s
horizon see round a wall. With a = 0 (the default) the draws are the white ones, bit for bit.

The noise is drawn in float64 from the caller's seeded :class:`numpy.random.Generator`, added to the
nominal, clipped to [u_min, u_max] and only then cast to float32: the engine never sees an input the
actuators could not apply, and the averaged command (a convex combination of feasible inputs) is
feasible too (the smoothing filter after it, :mod:`host.mppi.smoothing`, is not a convex combination).
"""

import numpy as np

__all__ = ["SAMPLING_MODES", "nominal_sequence", "sample_inputs"]

SAMPLING_MODES = ("paper", "standard")


def nominal_sequence(mode, u_current, u_star_prev):
    """The centre of the next batch: float64 (H, nu).

    Parameters
    ----------
    mode : ``"paper"`` or ``"standard"``.
    u_current : (nu,) the current input v (the last command).
    u_star_prev : (H, nu) the previous optimal sequence (used by ``standard`` only).
    """
    u_star_prev = np.asarray(u_star_prev, dtype=np.float64)
    if mode == "paper":
        return np.broadcast_to(np.asarray(u_current, dtype=np.float64), u_star_prev.shape).copy()
    if mode == "standard":
        return np.concatenate([u_star_prev[1:], u_star_prev[-1:]], axis=0)
    raise ValueError(f"sampling mode {mode!r} unknown; expected one of {', '.join(SAMPLING_MODES)}")


def sample_inputs(rng, nominal, sigma, n_rollouts, u_min, u_max, correlation=0.0):
    """N clipped perturbations of ``nominal``: float32 u_seq[N, H, nu].

    Parameters
    ----------
    rng : :class:`numpy.random.Generator` (the only source of randomness; seeded by the caller).
    nominal : (H, nu) centre of the distribution.
    sigma : (nu,) per-channel standard deviation (same units as the inputs), all > 0.
    n_rollouts : N >= 1.
    u_min, u_max : (nu,) actuator limits.
    correlation : a in [0, 1), the AR(1) correlation of the noise between neighbouring steps.
    """
    nominal = np.asarray(nominal, dtype=np.float64)
    sigma = np.asarray(sigma, dtype=np.float64)
    if nominal.ndim != 2 or sigma.shape != nominal.shape[1:]:
        raise ValueError(f"nominal (H, nu) and sigma (nu,) disagree: {nominal.shape} and {sigma.shape}")
    if not np.all(sigma > 0):
        raise ValueError(f"sigma must be > 0 on every channel, not {sigma.tolist()}")
    if n_rollouts < 1:
        raise ValueError(f"rollouts must be >= 1, not {n_rollouts}")
    if not 0.0 <= correlation < 1.0:
        raise ValueError(f"sampling correlation must be in [0, 1), not {correlation!r}")
    noise = rng.standard_normal((n_rollouts,) + nominal.shape)
    if correlation > 0:
        scale = np.sqrt(1.0 - correlation * correlation)
        for t in range(1, nominal.shape[0]):
            noise[:, t] = correlation * noise[:, t - 1] + scale * noise[:, t]
    u_seq = np.clip(nominal + sigma * noise, np.asarray(u_min, dtype=np.float64), np.asarray(u_max, dtype=np.float64))
    return u_seq.astype(np.float32)
