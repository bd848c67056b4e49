"""Counter-based Gaussian noise, written once in the dataflow DSL: numpy golden model and RTL.

``noise(seed, batch, i, t, c)`` is a pure function of its five numbers (no state), so every stage
can draw its own samples in any order and the host recomputes them vectorised in numpy.

Counter layout (all uint32; the host checks the ranges, :func:`sample`)
---------------------------------------------------------------------------
==========  =====================  ======================================
Threefry    bits                   value
==========  =====================  ======================================
key word 0  31..0                  ``seed``, 0 <= seed < 2^32
key word 1  31..0                  ``batch``, 0 <= batch < 2^32
counter 0   31..0                  rollout ``i``, 0 <= i < 2^32
counter 1   31..8 | 7..0           step ``t`` (0 <= t < 2^24) | channel ``c`` (0 <= c < 2^8)
==========  =====================  ======================================

Construction
------------
1. Uniform bits: Threefry-2x32 with 20 rounds (Salmon et al., "Parallel random numbers: as easy as
   1, 2, 3", SC 2011; the Random123 default). ARX only: per round one 32-bit add, one rotate
   (wires), one XOR; a key injection every 4 rounds (the key schedule depends on the static seed
   and batch only, so it costs one dynamic add per word). 13 rounds is the fewest the paper finds
   Crush-resistant (BigCrush); 20 keeps its safety margin and matches the published known-answer
   vectors (``tests/test_noise.py`` checks them): 32 adders and 20 XORs per draw (plus 5 adders
   and 2 XORs on the static key schedule), 26 cycles. No multiplier (Philox needs 32x32 -> 64 bit
   products). Measured at 200,000 draws (``bench/noise_stats.py`` with fewer rounds): 6 rounds
   leave neighbouring seeds correlated at 0.07, 7 rounds at 0.007; 20 rounds keep a wide margin.
2. Gaussian: the 64 bits become four 16-bit uniforms summed as integers, ``S`` in [0, 262140]
   (Irwin-Hall, k = 4), centred exactly in float32 with the ``1.0 | bits`` trick
   (``s = (S - 131070) / 2^18`` in (-0.5, 0.5), no rounding), then corrected by an odd degree-7
   polynomial ``z = s (c1 + s^2 (c3 + s^2 (c5 + s^2 c7)))``, a least-squares fit (weighted by the
   density) of ``Phi^-1(F_IrwinHall)``. Float cores: 5 mul, 3 add, 1 sub. From the fit: KS
   distance 5.0e-4 to N(0, 1) (plain CLT with k = 4: 7.2e-3; degree 3: 1.7e-3; degree 5: 7.2e-4; ``bench/noise_stats.py --fit``),
   variance error 2e-6, and the tails end at |z| = 4.90 (P(|Z| > 4.9) = 1e-6 for a true normal).
   No exp/log/sqrt core is needed, unlike Box-Muller or inversion. Latency 46 cycles in all
   (26 Threefry, 2 integer sum, 18 float with the default core latencies).
"""

import numpy as np

from hw.dataflow import as_float, rotl

__all__ = ["threefry2x32", "gaussian", "noise", "sample", "noise_stage", "NOISE_INPUTS", "TAIL_END",
           "STEP_LIMIT", "CHANNEL_LIMIT"]

#: Threefry-2x32 rotation constants (Random123 ``R_32x2``), round r uses ROTATIONS[r % 8].
ROTATIONS = (13, 15, 26, 6, 17, 29, 16, 24)
#: Skein key-schedule parity constant.
KS_PARITY = 0x1BD11BDA
STEP_LIMIT = 1 << 24          # t < 2^24 (counter 1, bits 31..8)
CHANNEL_LIMIT = 1 << 8        # c < 2^8  (counter 1, bits 7..0)

#: Centre of S = four 16-bit uniforms summed, as float32 1 + 131070 / 2^18 (exact).
_CENTRE = np.float32(1.0 + 131070 / 2 ** 18)
#: Odd polynomial coefficients c1, c3, c5, c7 (float32) mapping s in (-0.5, 0.5) to z.
_C1, _C3, _C5, _C7 = (np.float32(v) for v in (6.6430658, 5.54406379, -32.43574822, 243.41879762))
#: |z| of the extreme draws (S = 0 and S = 262140, s = -+131070 / 2^18): the tails end here.
TAIL_END = 4.9024

#: The datapath's input groups: ``key`` = (seed, batch), a runtime parameter; ``ctr`` = (i, t, c).
NOISE_INPUTS = {"key": 2, "ctr": 3}


def threefry2x32(k0, k1, x0, x1, rounds=20):
    """Threefry-2x32-``rounds`` of counter (x0, x1) under key (k0, k1): two uint32 words.

    Works on numpy uint32 arrays (golden) and traced uint32 values (RTL) alike. ``rounds`` is a
    multiple of 4 up to 20 or 13 (the paper's minimum, injections after rounds 3, 7, 11 only).
    """
    ks = (k0, k1, k0 ^ k1 ^ KS_PARITY)
    x0 = x0 + ks[0]
    x1 = x1 + ks[1]
    for r in range(rounds):
        x0 = x0 + x1
        x1 = rotl(x1, ROTATIONS[r % 8])
        x1 = x1 ^ x0
        if r % 4 == 3:                          # key injection s = (r + 1) / 4
            s = (r + 1) // 4
            x0 = x0 + ks[s % 3]
            x1 = x1 + (ks[(s + 1) % 3] + s)     # the sum of two statics stays static
    return x0, x1


def noise(seed, batch, i, t, c):
    """One N(0, 1) float32 draw per (seed, batch, i, t, c) (uint32 each; layout in the module docstring)."""
    return gaussian(*threefry2x32(seed, batch, i, (t << 8) | c))


def gaussian(w0, w1):
    """The float32 N(0, 1) draw made of two uniform uint32 words (module docstring, step 2)."""
    total = ((w0 & 0xFFFF) + (w0 >> 16)) + ((w1 & 0xFFFF) + (w1 >> 16))      # S in [0, 4 * 65535]
    s = as_float((total << 5) | 0x3F800000) - _CENTRE                       # (S - 131070) / 2^18, exact
    s2 = s * s
    p = ((_C7 * s2 + _C5) * s2 + _C3) * s2 + _C1
    return p * s


def noise_stage(key, ctr):
    """The generator as a datapath function: ``key`` = [seed, batch], ``ctr`` = [i, t, c] (uint32).

    Outputs ``z`` (the float32 draw) and ``bits`` (the two Threefry words, for bit-exact checks).
    """
    seed, batch = key
    i, t, c = ctr
    w0, w1 = threefry2x32(seed, batch, i, (t << 8) | c)
    return {"z": [gaussian(w0, w1)], "bits": [w0, w1]}


def _checked(name, value, limit):
    value = np.asarray(value)
    if value.dtype.kind not in "ui":
        raise TypeError(f"{name} must be integers, not {value.dtype}")
    if value.size and (value.min() < 0 or value.max() >= limit):
        bad = value[(value < 0) | (value >= limit)].flat[0]
        raise ValueError(f"{name} {int(bad)} outside the counter's range [0, {limit})")
    return value.astype(np.uint32)


def sample(seed, batch, i, t, c):
    """:func:`noise` on numpy integer arrays (broadcast), range-checked: float32 array."""
    args = np.broadcast_arrays(_checked("seed", seed, 1 << 32), _checked("batch", batch, 1 << 32),
                               _checked("rollout i", i, 1 << 32), _checked("step t", t, STEP_LIMIT),
                               _checked("channel c", c, CHANNEL_LIMIT))
    with np.errstate(over="ignore"):
        return noise(*(np.array(a, dtype=np.uint32, ndmin=1) for a in args)).reshape(args[0].shape)
