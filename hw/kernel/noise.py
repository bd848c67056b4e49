"""Counter-based Gaussian noise, written once in the dataflow DSL: numpy golden model and RTL.

``noise(seed, batch, i, t, c)`` is a pure function of its five numbers (no state), so every stage
can draw its own samples in any order and the host recomputes them vectorised in numpy. One
Threefry call serves :data:`PER_CALL` = 5 channels of a step (12 bits each of its 64).

Counter layout (all uint32; the host checks the ranges, :func:`sample`)
---------------------------------------------------------------------------
==========  =====================  ======================================
Threefry    bits                   value
==========  =====================  ======================================
key word 0  31..0                  ``seed``, 0 <= seed < 2^32
key word 1  31..0                  ``batch``, 0 <= batch < 2^32
counter 0   31..0                  rollout ``i``, 0 <= i < 2^32
counter 1   31..8 | 7..0           step ``t`` (0 <= t < 2^24) | call ``j = c // 5`` (0 <= j < 2^8)
==========  =====================  ======================================

Channel ``c`` is draw ``f = c % 5`` of call ``j``; a stage with nu <= 5 inputs makes one call per
step (``j = 0``), so c < :data:`CHANNEL_LIMIT` = 1280. Draw ``f``'s 12 bits (index bits 10..0,
then the sign) are, in the call's output words ``(w0, w1)``:

====  ===========================  ========
draw  index bits 10..0             sign
====  ===========================  ========
0     w0[10:0]                     w0[11]
1     w0[22:12]                    w0[23]
2     w1[10:0]                     w1[11]
3     w1[22:12]                    w1[23]
4     w1[26:24] . w0[31:24]        w1[27]
====  ===========================  ========

Construction
------------
1. Uniform bits: Threefry-2x32 with 20 rounds (Salmon et al., "Parallel random numbers: as easy as
   1, 2, 3", SC 2011; the Random123 default). ARX only: per round one 32-bit add, one rotate
   (wires), one XOR; a key injection every 4 rounds (the key schedule depends on the static seed
   and batch only, so it costs one dynamic add per word). 13 rounds is the fewest the paper finds
   Crush-resistant (BigCrush); 20 keeps its safety margin and matches the published known-answer
   vectors (``tests/test_noise.py`` checks them): 32 adders and 20 XORs per call (plus 5 adders
   and 2 XORs on the static key schedule), 26 cycles. No multiplier (Philox needs 32x32 -> 64 bit
   products). Measured at 200,000 draws (``bench/noise_stats.py``'s statistics with fewer rounds):
   6 rounds leave neighbouring seeds, batches and rollouts correlated at 0.05, 7 and 8 rounds still
   some neighbours at 0.01 (5 standard errors); 20 rounds keep a wide margin.
2. Gaussian: inversion of a 12-bit uniform by a table. The 4096 equal-probability bins of N(0, 1)
   (edges ``Phi^-1(k / 4096)``) each map to their conditional mean ``E[Z | Z in bin]``
   (:data:`MAGNITUDES`: the 2048 of the upper half, as float32; the lower half is their mirror, so
   a draw is a table magnitude with a random sign bit). No float operation: one ROM read
   (:func:`~hw.dataflow.lookup`) and the sign as bit 31. Exact properties of the distribution:
   mean 0 (symmetric), variance 1 - 3.1e-5 (the within-bin variance is lost), KS distance 1.5e-4
   to N(0, 1) (at the last bin, whose mean lies off its probability midpoint; half a bin, 1.2e-4,
   is the least any 4096-value distribution reaches), and the tails end at +-:data:`TAIL_END` =
   3.7392 (E[Z | Z > Phi^-1(4095/4096)]; a true normal exceeds it with probability 1.8e-4).
   ``bench/noise_stats.py --designs`` compares: 10 bits (512 entries) KS 6.1e-4, tails 3.37;
   14 bits (8192) 3.8e-5, 4.08; four 8-bit uniforms summed through a quantile table 1.3e-3 (two
   draws per call); the plain CLT of four 16-bit uniforms 7.4e-3. Latency 27 cycles (26 Threefry,
   1 ROM read). Hardware: the 2048 x 31-bit table (the sign column is constant) is a ROM with a
   synchronous read port, two lookups per copy (dual-port block RAM), so a 4-channel stage holds two
   copies: 4 RAMB36 on the xcu55c, no float core and no DSP in the generator.
"""

from statistics import NormalDist

import numpy as np

from hw.dataflow import as_float, lookup, rotl

__all__ = ["threefry2x32", "gaussian", "noise", "noise_step", "sample", "noise_stage", "NOISE_INPUTS",
           "TAIL_END", "MAGNITUDES", "PER_CALL", "STEP_LIMIT", "CHANNEL_LIMIT"]

#: Threefry-2x32 rotation constants (Random123 ``R_32x2``), round r uses ROTATIONS[r % 8].
ROTATIONS = (13, 15, 26, 6, 17, 29, 16, 24)
#: Skein key-schedule parity constant.
KS_PARITY = 0x1BD11BDA
#: Gaussian draws per Threefry call (12 bits each of its 64).
PER_CALL = 5
STEP_LIMIT = 1 << 24               # t < 2^24 (counter 1, bits 31..8)
CHANNEL_LIMIT = PER_CALL << 8      # c < 1280: call j = c // 5 < 2^8 (counter 1, bits 7..0)
#: Bits of uniform per draw: 11 index bits and a sign.
INDEX_BITS = 11


def _magnitudes(index_bits=INDEX_BITS):
    """float32 E[Z | Z in bin 2^b + k] for the upper 2^b of the 2^(b+1) equal-probability bins of
    N(0, 1) (b = ``index_bits``): ``(phi(a_k) - phi(b_k)) * 2^(b+1)`` with the bin edges a_k, b_k."""
    bins, normal = 2 << index_bits, NormalDist()
    edges = [normal.inv_cdf(k / bins) for k in range(bins // 2, bins)]
    density = [normal.pdf(e) for e in edges] + [0.0]           # phi at the edges; 0 at +inf
    return np.array([(density[k] - density[k + 1]) * bins for k in range(bins // 2)], dtype=np.float32)


#: The ROM: the 2048 bin magnitudes (float32, increasing), indexed by a draw's 11 index bits.
MAGNITUDES = _magnitudes()
_MAGNITUDE_BITS = MAGNITUDES.view(np.uint32)
#: |z| of the extreme draws (the last bin's conditional mean): the tails end here.
TAIL_END = float(MAGNITUDES[-1])

#: The datapath's input groups: ``key`` = (seed, batch), a runtime parameter; ``ctr`` = (i, t).
NOISE_INPUTS = {"key": 2, "ctr": 2}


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


def gaussian(w0, w1, f):
    """Draw ``f`` (0 .. 4) of a Threefry call's words ``(w0, w1)``: float32 N(0, 1), module docstring.

    The table reads the low 11 bits of ``index`` (:func:`~hw.dataflow.lookup` is mod its length);
    the sign bit is shifted to bit 31 (the constant shifts are wires).
    """
    if f < 4:
        w, shift = (w0, w1)[f // 2], 12 * (f % 2)
        index = w >> shift if shift else w
        sign = (w >> (shift + INDEX_BITS)) << 31
    elif f == 4:
        index = (w0 >> 24) | ((w1 >> 24) << 8)
        sign = (w1 >> 27) << 31
    else:
        raise ValueError(f"draw {f!r} of a Threefry call; a call has draws 0 .. {PER_CALL - 1}")
    return as_float(lookup(_MAGNITUDE_BITS, index) | sign)


def noise_step(seed, batch, i, t, nu):
    """The ``nu`` draws of (seed, batch, i, t), channels c = 0 .. nu-1: a list of float32 values.

    ``ceil(nu / 5)`` Threefry calls (one for nu <= 5). uint32 numpy arrays (golden) or traced
    values (RTL); ``nu`` a Python int, 1 .. :data:`CHANNEL_LIMIT`.
    """
    if isinstance(nu, bool) or not isinstance(nu, int) or not 1 <= nu <= CHANNEL_LIMIT:
        raise ValueError(f"channel count nu must be an integer in 1..{CHANNEL_LIMIT}, not {nu!r}")
    draws = []
    for j in range(-(-nu // PER_CALL)):
        w0, w1 = threefry2x32(seed, batch, i, (t << 8) | j)
        draws += [gaussian(w0, w1, f) for f in range(min(PER_CALL, nu - j * PER_CALL))]
    return draws


def noise(seed, batch, i, t, c):
    """One N(0, 1) float32 draw per (seed, batch, i, t, c): uint32 numpy arrays (broadcast), layout
    in the module docstring. The same draws as :func:`noise_step` (which the datapaths use)."""
    w0, w1 = threefry2x32(seed, batch, i, (t << 8) | (c // PER_CALL))
    f = np.asarray(c % PER_CALL, dtype=np.intp)
    return np.choose(f, [gaussian(w0, w1, k) for k in range(PER_CALL)])


def noise_stage(key, ctr):
    """The generator as a datapath function: ``key`` = [seed, batch], ``ctr`` = [i, t] (uint32).

    Outputs ``z`` (the 5 float32 draws of one call, channels c = 0 .. 4) and ``bits`` (the two
    Threefry words, for bit-exact checks).
    """
    seed, batch = key
    i, t = ctr
    w0, w1 = threefry2x32(seed, batch, i, t << 8)
    return {"z": [gaussian(w0, w1, f) for f in range(PER_CALL)], "bits": [w0, w1]}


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
