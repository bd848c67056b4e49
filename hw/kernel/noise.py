"""Counter-based Gaussian noise, written once in the dataflow DSL: numpy golden model and RTL.

``noise(seed, batch, i, t, c)`` is a pure function of its five numbers (no state), so every stage
can draw its own samples in any order and the host recomputes them vectorised in numpy. One
Threefry call gives two 32-bit words, one draw each (:data:`PER_CALL` = 2 channels of a step).

Counter layout (all uint32; the host checks the ranges, :func:`sample`)
---------------------------------------------------------------------------
==========  =====================  ======================================
Threefry    bits                   value
==========  =====================  ======================================
key word 0  31..0                  ``seed``, 0 <= seed < 2^32
key word 1  31..0                  ``batch``, 0 <= batch < 2^32
counter 0   31..0                  rollout ``i``, 0 <= i < 2^32
counter 1   31..8 | 7..0           step ``t`` (0 <= t < 2^24) | call ``j = c // 2`` (0 <= j < 2^8)
==========  =====================  ======================================

Channel ``c`` is word ``c % 2`` of call ``j`` (a 4-input stage makes two calls per step), so
c < :data:`CHANNEL_LIMIT` = 512. A draw's word ``w``:

=======  ======  ===============================================================
bits     name    use
=======  ======  ===============================================================
10..0    index   one of 2048 equal-probability bins of |Z|; 2047, the tail bin, is refined
20..11   r2      with index 2047: one of 1024 equal-probability sub-bins of the tail bin;
                 1023, its last, is refined
30..21   r3      with index 2047 and r2 1023: one of 1024 sub-bins of that last sub-bin
31       sign    the draw's sign bit
=======  ======  ===============================================================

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
2. Gaussian: inversion of a 32-bit uniform by one table of :data:`MAGNITUDES` (4096 float32 |z|,
   each the conditional mean ``E[Z | Z in bin]`` of its equal-probability bin of N(0, 1)): the 2047
   regular bins of the upper half (edges ``Phi^-1(k / 4096)``, probability 2^-12 each) at entries
   0 .. 2046, the tail bin's 1024 sub-bins (2^-22 each) at 2048 .. 3071, the last sub-bin's 1024
   (2^-32 each) at 3072 .. 4095; entries 2047 and 3071 (the refined bins' own means) are never
   read. The address is ``index``, else ``2048 | r2``, else ``3072 | r3`` (two ``==`` and two
   selects), the sign bit is ORed in: one ROM read, no float operation. Exact properties: mean 0
   (symmetric), variance 1 - 3.4e-6 (the within-bin variance is lost; 3.1e-5 without the tail
   levels), KS distance 1.3e-4 to N(0, 1) (half a regular bin, 1.2e-4, is the least steps of
   2^-12 reach), and the tails end at +-:data:`TAIL_END` = 6.3834 (E[Z | Z > Phi^-1(1 - 2^-32)];
   a true normal exceeds it with probability 8.7e-11). Reaching 6 sigma needs events of
   probability 2^-30, so about 30 uniform bits per draw; two draws per call keeps them independent
   (refinement bits shared with the neighbouring draws would tie a tail draw to them). The two
   levels cost 2048 more table entries than the plain 12-bit inversion, not the 2^20 of one flat
   table of the same tail. ``bench/noise_stats.py --designs`` compares the alternatives: 10, 12 and
   14-bit inversion without refinement (tails 3.37, 3.74, 4.08), four 8-bit uniforms summed through
   a quantile table, the plain CLT of four 16-bit uniforms. Latency 27 cycles (26 Threefry, 1 ROM
   read). Hardware: the 4096 x 31-bit table (the sign column is constant) is a ROM with a
   synchronous read port, two lookups per copy (dual-port block RAM), so a 4-channel stage holds two
   copies and makes two Threefry calls; no float core and no DSP in the generator.
"""

from statistics import NormalDist

import numpy as np

from hw.dataflow import as_float, lookup, rotl, where

__all__ = ["threefry2x32", "gaussian", "noise", "noise_step", "sample", "noise_stage", "NOISE_INPUTS",
           "TAIL_END", "MAGNITUDES", "PER_CALL", "STEP_LIMIT", "CHANNEL_LIMIT"]

#: Threefry-2x32 rotation constants (Random123 ``R_32x2``), round r uses ROTATIONS[r % 8].
ROTATIONS = (13, 15, 26, 6, 17, 29, 16, 24)
#: Skein key-schedule parity constant.
KS_PARITY = 0x1BD11BDA
#: Gaussian draws per Threefry call: one per 32-bit output word.
PER_CALL = 2
STEP_LIMIT = 1 << 24               # t < 2^24 (counter 1, bits 31..8)
CHANNEL_LIMIT = PER_CALL << 8      # c < 512: call j = c // 2 < 2^8 (counter 1, bits 7..0)
#: Bits of a draw's bin index (2^11 bins of |Z|) and of each tail refinement level (2^10 sub-bins).
INDEX_BITS, TAIL_BITS = 11, 10
#: Table addresses of the tail bin's sub-bins and of its last sub-bin's sub-bins.
LEVEL2, LEVEL3 = 1 << INDEX_BITS, 3 << TAIL_BITS


def _bin_means(tail_probs):
    """float64 E[Z | Z in bin] of the bins between consecutive upper-tail probabilities ``tail_probs``
    (decreasing; edge ``z`` where P(Z > z) = q; 0 means +inf): ``(phi(a) - phi(b)) / (q_a - q_b)``."""
    normal = NormalDist()
    density = [normal.pdf(-normal.inv_cdf(q)) if q > 0 else 0.0 for q in tail_probs]
    return [(density[k] - density[k + 1]) / (tail_probs[k] - tail_probs[k + 1]) for k in range(len(tail_probs) - 1)]


def _table(index_bits=INDEX_BITS, tail_bits=TAIL_BITS):
    """The table and its law: float32 |z| means and float64 P(|Z| in each entry's bin). The 2^b
    equal-probability bins of |Z| (b = ``index_bits``), then, with ``tail_bits`` r > 0, the last
    bin's 2^r sub-bins and the last sub-bin's 2^r (layout in the module docstring; a refined bin's
    own entry has probability 0): 2^b + 2^(r+1) entries, 2^b without refinement."""
    bins, sub = 1 << index_bits, 1 << tail_bits
    levels = [[(bins - k) / (2 * bins) for k in range(bins + 1)]]            # upper-tail probabilities
    if tail_bits:
        levels += [[scale * (sub - k) / sub for k in range(sub + 1)] for scale in (1 / (2 * bins), 1 / (2 * bins * sub))]
    means, probs = [], []
    for level, q in enumerate(levels):
        means += _bin_means(q)
        probs += [2 * (q[k] - q[k + 1]) for k in range(len(q) - 2)] + [0.0 if level < len(levels) - 1 else 2 * q[-2]]
    return np.array(means, dtype=np.float32), np.array(probs)


#: The ROM: 4096 float32 |z| (module docstring), addressed by a draw's index, r2 and r3 bits.
MAGNITUDES = _table()[0]
_MAGNITUDE_BITS = MAGNITUDES.view(np.uint32)
#: |z| of the extreme draws (the last level-3 sub-bin's conditional mean): the tails end here.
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


def gaussian(w):
    """The float32 N(0, 1) draw of one 32-bit word ``w`` (layout in the module docstring).

    uint32 numpy arrays or scalars (golden) or a traced uint32 (RTL): masks and shifts are wires,
    the two tail tests 11- and 10-bit ANDs, then two selects of the ROM address and one read.
    """
    index = w & (LEVEL2 - 1)
    r2 = (w >> INDEX_BITS) & ((1 << TAIL_BITS) - 1)
    r3 = (w >> (INDEX_BITS + TAIL_BITS)) & ((1 << TAIL_BITS) - 1)
    tail = where(r2 == (1 << TAIL_BITS) - 1, r3 | LEVEL3, r2 | LEVEL2)
    address = where(index == LEVEL2 - 1, tail, index)
    return as_float(lookup(_MAGNITUDE_BITS, address) | (w & 0x80000000))


def noise_step(seed, batch, i, t, nu):
    """The ``nu`` draws of (seed, batch, i, t), channels c = 0 .. nu-1: a list of float32 values.

    ``ceil(nu / 2)`` Threefry calls. uint32 numpy arrays (golden) or traced values (RTL); ``nu`` a
    Python int, 1 .. :data:`CHANNEL_LIMIT`.
    """
    if isinstance(nu, bool) or not isinstance(nu, int) or not 1 <= nu <= CHANNEL_LIMIT:
        raise ValueError(f"channel count nu must be an integer in 1..{CHANNEL_LIMIT}, not {nu!r}")
    draws = []
    for j in range(-(-nu // PER_CALL)):
        words = threefry2x32(seed, batch, i, (t << 8) | j)
        draws += [gaussian(w) for w in words[:nu - j * PER_CALL]]
    return draws


def noise(seed, batch, i, t, c):
    """One N(0, 1) float32 draw per (seed, batch, i, t, c): uint32 numpy arrays (broadcast), layout
    in the module docstring. The same draws as :func:`noise_step` (which the datapaths use)."""
    w0, w1 = threefry2x32(seed, batch, i, (t << 8) | (c // PER_CALL))
    return gaussian(np.where(c % PER_CALL == 0, w0, w1))


def noise_stage(key, ctr):
    """The generator as a datapath function: ``key`` = [seed, batch], ``ctr`` = [i, t] (uint32).

    Outputs ``z`` (the 2 float32 draws of call j = 0, channels c = 0, 1) and ``bits`` (the two
    Threefry words they are made of, for bit-exact checks).
    """
    seed, batch = key
    i, t = ctr
    words = threefry2x32(seed, batch, i, t << 8)
    return {"z": [gaussian(w) for w in words], "bits": list(words)}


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
