"""On-chip sampled inputs, written once in the dataflow DSL: u = clip(nominal[t] + sigma * eps, u_min, u_max).

The sampled input of rollout ``i`` at step ``t``, channel ``c`` is

    eps = noise(seed, batch, i, t, c)                 (:mod:`hw.kernel.noise`; a Threefry call per 2 channels)
    v   = nominal[t][c] + sigma[c] * eps              (float32 mul, then float32 add)
    v   = where(v < u_min[c], u_min[c], v)            (clip by compare and select)
    u   = where(u_max[c] < v, u_max[c], v)

so the host (numpy, :func:`sampled_inputs`) and the chip (the traced graph, :func:`trace_sampled_stage`)
compute the same bits. The on-chip rollout stage is this sampling followed by the model's step in
one graph (:func:`sampled_rollout_stage_fn`): the spatial and the folding compilers build it as they
build any graph.

Input groups of the sampled rollout graph (:data:`SAMPLED_INPUTS`):

=============  =======  ======  ===============================================================
group          type     static  contents
=============  =======  ======  ===============================================================
``x``, ``c``   float32  no      state and running cost, as in the host-sampled stage
``u``          float32  no      the nominal u[t] (nu words): the host's centre of the batch
``p``          float32  yes     the model's cost parameters
``key``        uint32   yes     (seed, batch): the generator's key
``ctr``        uint32   no      (i, t): global rollout index and horizon step
``sp``         float32  yes     sigma (nu), u_min (nu), u_max (nu)
=============  =======  ======  ===============================================================
"""

import numpy as np

from hw.dataflow import trace, where

from .noise import noise_step

__all__ = ["sampled_input", "sampled_rollout_stage_fn", "trace_sampled_stage", "sampled_inputs",
           "sampled_input_groups", "sampling_register_names"]


def sampling_register_names(nu):
    """Names of the sampling parameter words in register order: seed, batch, sigma[c], u_min[c], u_max[c]."""
    return (["seed", "batch"] + [f"sigma[{c}]" for c in range(nu)] + [f"u_min[{c}]" for c in range(nu)]
            + [f"u_max[{c}]" for c in range(nu)])


def sampled_input(key, ctr, nominal, sp):
    """The sampled input vector (nu values) of one (rollout, step).

    Parameters
    ----------
    key : [seed, batch] (uint32).   ctr : [i, t] (uint32).
    nominal : nu float32, the nominal input at step t.
    sp : 3 * nu float32: sigma, u_min, u_max.
    """
    nu = len(nominal)
    seed, batch = key
    i, t = ctr
    sigma, lo, hi = sp[:nu], sp[nu:2 * nu], sp[2 * nu:3 * nu]
    u = []
    for c, eps in enumerate(noise_step(seed, batch, i, t, nu)):
        v = nominal[c] + sigma[c] * eps
        v = where(v < lo[c], lo[c], v)
        u.append(where(hi[c] < v, hi[c], v))
    return u


def sampled_rollout_stage_fn(model):
    """One on-chip sampled rollout iteration: u = :func:`sampled_input`, then the model's step."""
    def sampled_rollout_stage(x, c, u, p, key, ctr, sp):
        x_next, cost = model.step(x, sampled_input(key, ctr, u, sp), p)
        return {"x_next": x_next, "c_next": [c[0] + cost]}
    return sampled_rollout_stage


def sampled_input_groups(model):
    """Input groups of the sampled rollout graph: name -> word count (order of the stage function)."""
    return {"x": model.nx, "c": 1, "u": model.nu, "p": model.params.size, "key": 2, "ctr": 2, "sp": 3 * model.nu}


def trace_sampled_stage(model):
    """The graph of :func:`sampled_rollout_stage_fn` (``p``, ``key``, ``sp`` static; ``key``, ``ctr`` uint32)."""
    return trace(sampled_rollout_stage_fn(model), sampled_input_groups(model), static=("p", "key", "sp"),
                 uint32=("key", "ctr"))


def sampled_inputs(seed, batch, sigma, u_min, u_max, nominal, n):
    """The golden model of the sampler: (n, H, nu) float32, exactly the inputs the chip uses.

    ``nominal`` (H, nu) float32; ``sigma``, ``u_min``, ``u_max`` (nu,) float32; seed and batch in
    [0, 2^32), H < 2^24 (checked by the caller, :func:`host.mppi.onchip_inputs`). Evaluates
    :func:`sampled_input` on numpy arrays over every (i, t), i = 0 .. n-1, t = 0 .. H-1.
    """
    horizon, nu = nominal.shape
    i = np.repeat(np.arange(n, dtype=np.uint32), horizon)
    t = np.tile(np.arange(horizon, dtype=np.uint32), n)
    key = [np.uint32(seed), np.uint32(batch)]
    rows = [np.ascontiguousarray(np.tile(nominal[:, c], n)) for c in range(nu)]
    sp = [np.float32(v) for v in (*sigma, *u_min, *u_max)]
    with np.errstate(all="ignore"):
        u = sampled_input(key, [i, t], rows, sp)
    return np.stack(u, axis=-1).astype(np.float32).reshape(n, horizon, nu)
