"""What a rollout engine is: the interface the MPPI host talks to, and the check of one batch.

An engine computes the total cost J[i] of every rollout i of a batch, for the array configuration
``cfg`` it was built for (shape, model and vehicle). Two exist: the numpy golden model
(:class:`host.engines.GoldenEngine`) and the simulated RTL (:class:`sim.engines.RTLEngine`); both
derive from :class:`EngineBase` and return the same bits. This module sits in ``hw`` (numpy only, no
Amaranth) so that ``host`` and ``sim`` both import it and ``sim`` never imports ``host``.

``costs(x0, u_seq, params) -> J``

    x0 : (nx,) float32, the initial state of every rollout.
    u_seq : (N, H, nu) float32, 1 <= N <= cfg.max_rollouts, H = cfg.horizon.
    params : anything with ``to_vector() -> (n_params,) float32`` in the model's
        :class:`~hw.kernel.model.ParamLayout` order (e.g. :class:`host.mppi.CostParams`).
    J : (N,) float32, NaNs canonical (``0x7FC00000``).

``costs_sampled(x0, nominal, sp, params, n) -> J`` (on-chip sampling, :mod:`hw.kernel.sampling`)

    nominal : (H, nu) float32, finite: the centre the stages sample around.
    sp : the sampling parameters (:class:`host.mppi.SamplingParams`), anything with ``words() ->
        (2 + 3 nu,) uint32`` (seed, batch, sigma, u_min, u_max as float32 bits).
    n : the batch size, 1 <= n <= cfg.max_rollouts.
    J : (n,) float32, bit for bit the costs of the inputs :func:`host.mppi.onchip_inputs` gives.

A bad batch raises (``TypeError`` for a wrong dtype, ``ValueError`` for a wrong shape) before any
work. An engine is a context manager; ``close()`` releases what it holds (the simulator process).
"""

from typing import Protocol, runtime_checkable

import numpy as np

from hw.config import ArrayConfig
from hw.kernel.model import Model

__all__ = ["CostVector", "Engine", "EngineBase", "check_batch", "check_nominal", "check_sampled_batch"]


class CostVector(Protocol):
    """The runtime parameters of one batch, as the model's flat float32 parameter vector."""

    def to_vector(self) -> np.ndarray: ...


@runtime_checkable
class Engine(Protocol):
    """A rollout engine (see the module docstring for the shapes)."""

    cfg: ArrayConfig
    model: Model

    def costs(self, x0: np.ndarray, u_seq: np.ndarray, params: CostVector) -> np.ndarray: ...

    def close(self) -> None: ...

    def __enter__(self): ...

    def __exit__(self, *exc) -> None: ...


def check_batch(cfg: ArrayConfig, model: Model, x0, u_seq, params: CostVector):
    """Validate one batch against an array configuration; returns ``(x0, U, p)`` as float32 arrays.

    Raises
    ------
    TypeError
        x0, U or the parameter vector is not float32.
    ValueError
        A shape disagrees with ``cfg`` and ``model``: x0 (nx,), U (N, H, nu) with 1 <= N <= NMAX,
        p (n_params,).
    """
    x0 = np.asarray(x0)
    u_seq = np.asarray(u_seq)
    if x0.dtype != np.float32 or u_seq.dtype != np.float32:
        raise TypeError(f"x0 and U must be float32 arrays, not {x0.dtype} and {u_seq.dtype}")
    if x0.shape != (model.nx,):
        raise ValueError(f"x0 must have shape ({model.nx},), not {x0.shape}")
    if u_seq.ndim != 3 or u_seq.shape[1:] != (cfg.horizon, model.nu):
        raise ValueError(f"U must have shape (N, {cfg.horizon}, {model.nu}), not {u_seq.shape}")
    if not 1 <= u_seq.shape[0] <= cfg.max_rollouts:
        raise ValueError(f"batch of N = {u_seq.shape[0]} rollouts; this array takes 1 to {cfg.max_rollouts}")
    if not hasattr(params, "to_vector"):
        raise TypeError(f"params must have to_vector() (e.g. host.mppi.CostParams), not {type(params).__name__}")
    p = np.asarray(params.to_vector())
    if p.dtype != np.float32:
        raise TypeError(f"params.to_vector() must be float32, not {p.dtype}")
    if p.shape != (model.params.size,):
        raise ValueError(f"params.to_vector() must have shape ({model.params.size},) for model {model.name!r}, "
                         f"not {p.shape}")
    return x0, u_seq, p


def check_nominal(cfg: ArrayConfig, nominal, nu: int):
    """``nominal`` as the chip takes it: an (H, nu) float32 array of finite values, else an error naming it."""
    if not isinstance(nominal, np.ndarray):
        raise TypeError(f"nominal must be a numpy float32 array of shape ({cfg.horizon}, {nu}), "
                        f"not {type(nominal).__name__}")
    if nominal.dtype != np.float32:
        raise TypeError(f"nominal must be float32, not {nominal.dtype}")
    if nominal.shape != (cfg.horizon, nu):
        raise ValueError(f"nominal must have shape ({cfg.horizon}, {nu}), not {nominal.shape}")
    if not np.all(np.isfinite(nominal)):
        bad = tuple(np.argwhere(~np.isfinite(nominal))[0])
        raise ValueError(f"nominal[{bad[0]}, {bad[1]}] = {float(nominal[bad])!r} is not finite")
    return np.ascontiguousarray(nominal)


def check_sampled_batch(cfg: ArrayConfig, model: Model, x0, nominal, sp, params: CostVector, n):
    """Validate one on-chip sampled batch; returns ``(x0, nominal, sampling words, p, n)``.

    Raises ``TypeError`` / ``ValueError`` naming the bad argument (see the module docstring).
    """
    x0, _, p = check_batch(cfg, model, x0, np.zeros((1, cfg.horizon, model.nu), np.float32), params)
    nominal = check_nominal(cfg, nominal, model.nu)
    if not hasattr(sp, "words"):
        raise TypeError(f"sp must have words() (e.g. host.mppi.SamplingParams), not {type(sp).__name__}")
    words = np.asarray(sp.words())
    if words.dtype != np.uint32 or words.shape != (2 + 3 * model.nu,):
        raise ValueError(f"sp.words() must be {2 + 3 * model.nu} uint32 for model {model.name!r} "
                         f"({model.nu} inputs), not {words.shape} {words.dtype}")
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not 1 <= n <= cfg.max_rollouts:
        raise ValueError(f"n = {n!r} rollouts; this array takes 1 to {cfg.max_rollouts}")
    return x0, nominal, words, p, int(n)


class EngineBase:
    """What every engine shares: its configuration, the model built from it (with the configuration's
    vehicle), the batch check and the context-manager protocol.

    Parameters
    ----------
    cfg : ArrayConfig
    """

    def __init__(self, cfg: ArrayConfig):
        if not isinstance(cfg, ArrayConfig):
            raise TypeError(f"an engine needs an hw.config.ArrayConfig, not {type(cfg).__name__}")
        self.cfg = cfg
        self.model = cfg.build_model()

    def check_batch(self, x0, u_seq, params):
        """:func:`check_batch` against this engine's configuration and model."""
        return check_batch(self.cfg, self.model, x0, u_seq, params)

    def check_sampled_batch(self, x0, nominal, sp, params, n):
        """:func:`check_sampled_batch` against this engine's configuration and model."""
        return check_sampled_batch(self.cfg, self.model, x0, nominal, sp, params, n)

    def close(self):
        """Release what the engine holds (nothing here)."""

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
