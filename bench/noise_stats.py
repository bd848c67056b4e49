"""Statistics of the on-chip noise generator (``hw.kernel.noise``), numpy golden model.

Draws ``--draws`` values (default 10,000,000) in chunks of shape (2 seeds, 2 batches, R rollouts,
25 steps, 4 channels), so memory stays bounded (about 30 MB per million draws in a chunk), and
reports mean, variance, the exact Kolmogorov-Smirnov distance to N(0, 1) (from the counts of each
distinct float32 value: the generator has 8,188 of them), the extreme draws, the counts beyond
3, 4, 5 and 6 sigma against N(0, 1)'s, and the Pearson correlation between neighbouring seeds,
batches, rollouts, steps and channels.

``--synth`` instead synthesises with Yosys for the xcu55c (``hw.synth``, flat, out of context): the
generator's datapath (one Threefry call, its 2 draws; ``noise4_dp``: the 4 a quadrotor stage uses,
two calls),
its Threefry-2x32-20 part alone (``bits`` outputs) and a stage's whole 4-channel sampler (u =
clip(nominal + sigma * eps)); ``--units`` picks some.

``--ecp5 UNIT`` instead implements one of them on ECP5 (Yosys ``synth_ecp5`` + nextpnr-ecp5, out of
context, ``--seeds``): LUT4, DP16KD, MULT18 and fmax.

``--designs`` instead prints the exact distribution properties (no sampling) of the Gaussian
constructions considered: table inversion of a b-bit uniform (b = 10, 12, 14), the 12-bit one with
two 10-bit tail levels (the generator's), the sum of four 8-bit uniforms through a quantile table,
the plain CLT of four 16-bit uniforms: the numbers behind ``hw.kernel.noise``'s choice.

``--rtl N`` instead streams N counters (2 draws each) through the generator's datapath on
``--simulator`` (default Verilator) and compares every output bit-exact with the golden model.

Usage: ``python bench/noise_stats.py [--draws N] [--seed S] [--synth [--units U ..]] [--ecp5 UNIT [--seeds K]]
[--designs] [--rtl N [--simulator S]]``;
prints a markdown table.
"""

import argparse
import sys
import time
from pathlib import Path
from statistics import NormalDist

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from hw.kernel.noise import TAIL_END, sample  # noqa: E402

STEPS, CHANNELS = 25, 4
#: The statistical bounds the generator must meet (for >= 10,000,000 draws).
BOUNDS = {"|mean|": 1e-3, "|variance - 1|": 2e-3, "KS distance": 0.01, "|correlation|": 2e-3}
AXES = ("seed", "batch", "rollout", "step", "channel")
#: |z| thresholds whose exceedance counts are compared with N(0, 1)'s 2 Q(k).
TAIL_SIGMAS = (3, 4, 5, 6)
PLURAL = {"seed": "seeds", "batch": "batches", "rollout": "rollouts", "step": "steps", "channel": "channels"}


class _Pairs:
    """Running sums for the Pearson correlation of (x, y) pairs."""

    def __init__(self):
        self.n = 0
        self.sums = np.zeros(5)              # x, y, xx, yy, xy

    def add(self, x, y):
        x, y = x.astype(np.float64).ravel(), y.astype(np.float64).ravel()
        self.n += x.size
        self.sums += (x.sum(), y.sum(), x @ x, y @ y, x @ y)

    def corr(self):
        sx, sy, sxx, syy, sxy = self.sums / self.n
        return (sxy - sx * sy) / np.sqrt((sxx - sx * sx) * (syy - sy * sy))


def noise_statistics(draws, seed=0, rollouts_per_chunk=2500):
    """Statistics of at least ``draws`` draws (rounded up to whole chunks): a dict, see the module docstring."""
    if draws < 1:
        raise ValueError(f"draws must be >= 1, not {draws}")
    per_rollout = 4 * STEPS * CHANNELS
    rollouts = min(rollouts_per_chunk, -(-draws // per_rollout))
    chunks = -(-draws // (rollouts * per_rollout))
    s = np.arange(2).reshape(2, 1, 1, 1, 1) + seed
    b = np.arange(2).reshape(1, 2, 1, 1, 1) + 5
    t = np.arange(STEPS).reshape(1, 1, 1, STEPS, 1)
    c = np.arange(CHANNELS).reshape(1, 1, 1, 1, CHANNELS)
    n, total, total_sq = 0, 0.0, 0.0
    values, counts = np.zeros(0, np.float32), np.zeros(0, np.int64)
    pairs = {axis: _Pairs() for axis in AXES}
    lo, hi = np.inf, -np.inf
    beyond = np.zeros(len(TAIL_SIGMAS), np.int64)
    for k in range(chunks):
        i = (np.arange(rollouts) + k * rollouts).reshape(1, 1, rollouts, 1, 1)
        z = sample(s, b, i, t, c)
        z64 = z.astype(np.float64)
        n += z.size
        total += z64.sum()
        total_sq += (z64 * z64).sum()
        lo, hi = min(lo, z.min()), max(hi, z.max())
        beyond += [np.count_nonzero(np.abs(z) > k) for k in TAIL_SIGMAS]
        u, cnt = np.unique(z, return_counts=True)
        values, inverse = np.unique(np.concatenate([values, u]), return_inverse=True)
        merged = np.zeros(len(values), np.int64)
        np.add.at(merged, inverse, np.concatenate([counts, cnt]))
        counts = merged
        for axis, dim in zip(AXES, range(5)):
            take = lambda sl: z[(slice(None),) * dim + (sl,)]
            pairs[axis].add(take(slice(None, -1)), take(slice(1, None)))
    mean = total / n
    variance = total_sq / n - mean * mean
    phi = np.vectorize(NormalDist().cdf)(values.astype(np.float64))
    cdf_after = np.cumsum(counts) / n
    cdf_before = cdf_after - counts / n
    ks = max(np.max(np.abs(cdf_after - phi)), np.max(np.abs(cdf_before - phi)))
    return {"draws": n, "mean": mean, "variance": variance, "ks": ks, "min": float(lo), "max": float(hi),
            "distinct": len(values), "beyond": dict(zip(TAIL_SIGMAS, beyond.tolist())),
            "corr": {axis: pairs[axis].corr() for axis in AXES},
            "pairs": {axis: pairs[axis].n for axis in AXES}}


def table(stats):
    """Markdown lines: each statistic, its bound, pass/fail."""
    rows = [("|mean|", abs(stats["mean"]), BOUNDS["|mean|"]),
            ("|variance - 1|", abs(stats["variance"] - 1), BOUNDS["|variance - 1|"]),
            ("KS distance to N(0, 1)", stats["ks"], BOUNDS["KS distance"])]
    rows += [(f"|corr| neighbouring {PLURAL[axis]} ({stats['pairs'][axis]:,} pairs)", abs(stats["corr"][axis]),
              BOUNDS["|correlation|"]) for axis in AXES]
    lines = [f"{stats['draws']:,} draws; extremes {stats['min']:.4f} .. {stats['max']:.4f} "
             f"(tails end at +-{TAIL_END:.4f}); {stats['distinct']:,} distinct values", "",
             "| statistic | value | bound | |", "|---|---:|---:|---|"]
    lines += [f"| {name} | {value:.2e} | {bound:.0e} | {'ok' if value <= bound else 'FAIL'} |"
              for name, value, bound in rows]
    # Against the table's exact law (its bins straddle k: at k = 3 a bin is 2.4e-4 of probability),
    # and beside N(0, 1)'s, which the table follows to within a bin.
    from hw.kernel.noise import MAGNITUDES, _table
    probs = _table()[1]
    tails_ok = True
    lines += ["", "| tail | draws beyond | the table's law expects | N(0, 1) expects | within 5 sd + 1 of the table's |",
              "|---|---:|---:|---:|---|"]
    for k, count in stats["beyond"].items():
        expected = stats["draws"] * probs[MAGNITUDES > k].sum()
        ok = abs(count - expected) <= 5 * np.sqrt(expected) + 1
        tails_ok &= ok
        lines.append(f"| \\|z\\| > {k} | {count:,} | {expected:,.1f} | "
                     f"{stats['draws'] * 2 * (1 - NormalDist().cdf(k)):,.1f} | {'ok' if ok else 'FAIL'} |")
    return lines, tails_ok and all(value <= bound for _, value, bound in rows)


def _discrete_properties(values, probs):
    """KS distance to N(0, 1), variance - 1 and the largest |value| of a discrete distribution."""
    order = np.argsort(values)
    values, probs = np.asarray(values, np.float64)[order], np.asarray(probs, np.float64)[order]
    phi = np.vectorize(NormalDist().cdf)(values)
    after = np.cumsum(probs)
    ks = max(np.max(np.abs(after - phi)), np.max(np.abs(after - probs - phi)))
    mean = probs @ values
    return ks, probs @ values ** 2 - mean * mean - 1, np.max(np.abs(values))


def design_lines():
    """Exact properties of the candidate Gaussian constructions (module docstring): markdown lines."""
    from math import comb
    from hw.kernel.noise import TAIL_BITS, _table
    normal = NormalDist()
    lines = ["| construction | uniform bits per draw | draws per Threefry call | table | KS distance | variance - 1 | tails end at |",
             "|---|---:|---:|---|---:|---:|---:|"]
    for bits, tail_bits in ((10, 0), (12, 0), (14, 0), (12, TAIL_BITS)):
        m, p = _table(bits - 1, tail_bits)
        m, p = m.astype(np.float64), p / 2
        ks, var, tail = _discrete_properties(np.concatenate([-m, m]), np.concatenate([p, p]))
        name = (f"inversion, 2^{bits} bin means, two 2^{tail_bits}-bin tail levels (chosen)" if tail_bits
                else f"inversion, 2^{bits} bin means")
        uniform = bits + 2 * tail_bits
        lines.append(f"| {name} | {uniform} | {64 // uniform} | {len(m):,} x 31 bit | {ks:.1e} | {var:.1e} | {tail:.2f} |")
    counts = np.ones(256)                               # sum of four 8-bit uniforms, S in 0..1020
    for _ in range(3):
        counts = np.convolve(counts, np.ones(256))
    probs = counts / counts.sum()
    mid = np.cumsum(probs) - probs / 2                  # the quantile of each S's mid-probability
    z = np.vectorize(normal.inv_cdf)(mid)
    ks, var, tail = _discrete_properties(z, probs)
    lines.append(f"| Irwin-Hall 4 x 8 bit, quantile table | 32 | 2 | 511 x 31 bit | {ks:.1e} | {var:.1e} | {tail:.2f} |")
    # plain CLT, four 16-bit uniforms scaled to variance 1: the continuous Irwin-Hall(4) approximation
    x = np.linspace(-2 * np.sqrt(3), 2 * np.sqrt(3), 20_001)         # z = (u - 2) / sqrt(1/3), u in [0, 4]
    u = x / np.sqrt(3) + 2
    cdf = sum((-1) ** j * comb(4, j) * np.clip(u - j, 0, None) ** 4 for j in range(5)) / 24
    ks = np.max(np.abs(cdf - np.vectorize(normal.cdf)(x)))
    lines.append(f"| CLT, 4 x 16 bit, one scale multiply | 64 | 1 | - | {ks:.1e} | 0 | {x[-1]:.2f} |")
    return lines


def rtl_vectors(n, rng):
    """Streamed counters (i, t) (n, 2), key rows (seed, batch) (8, 2), the segment of each vector.

    Edge values first: zero and all-ones counters and keys, the top bit of i, t's last step.
    """
    ctr = np.stack([rng.integers(0, 2 ** 32, n, dtype=np.uint64), rng.integers(0, 2 ** 24, n)],
                   axis=1).astype(np.uint32)
    edges = np.array([[0, 0], [0xFFFFFFFF, 2 ** 24 - 1], [0x80000000, 1], [1, 0]], np.uint32)
    ctr[:min(n, 4)] = edges[:min(n, 4)]
    key = np.array([[0, 0], [0xFFFFFFFF, 0xFFFFFFFF], [7, 3], *rng.integers(0, 2 ** 32, (5, 2))], dtype=np.uint32)
    return ctr, key, np.repeat(np.arange(len(key)), -(-n // len(key)))[:n]


def rtl_mismatches(n, simulator="verilator", seed=None):
    """Run ``n`` counters through the RTL generator; return the indices of rows differing from golden
    (the 2 draws ``z`` and both Threefry words, all 32 bits) and a description of the first one."""
    from hw.dataflow import trace
    from hw.kernel.noise import NOISE_INPUTS, noise_stage
    from sim.datapath import run_datapath

    if n < 1:
        raise ValueError(f"RTL vector count must be >= 1, not {n}")
    ctr, key, segment = rtl_vectors(n, np.random.default_rng(n if seed is None else seed))
    graph = trace(noise_stage, NOISE_INPUTS, static=("key",), uint32=("key", "ctr"))
    rtl = run_datapath(graph, "noise_dp", {"ctr": ctr}, {"key": key}, segment, simulator)
    with np.errstate(over="ignore"):
        golden = noise_stage([key[segment, 0], key[segment, 1]], [ctr[:, k] for k in range(2)])
    z = np.stack(golden["z"], axis=1).view(np.uint32)
    bits = np.stack(golden["bits"], axis=1)
    bad = np.nonzero(np.any(rtl["z"] != z, axis=1) | np.any(rtl["bits"] != bits, axis=1))[0]
    first = "" if not len(bad) else (
        f"first: ctr {ctr[bad[0]]} key {key[segment[bad[0]]]} rtl {rtl['z'][bad[0]]} {rtl['bits'][bad[0]]} "
        f"golden {z[bad[0]]} {bits[bad[0]]}")
    return bad, first


def _unit_graphs():
    """name -> graph of the synthesised units: the generator (2 draws of one call), the generator as a
    4-channel stage uses it, its Threefry part, and a stage's whole 4-channel sampler."""
    from hw.dataflow import trace
    from hw.kernel.noise import NOISE_INPUTS, noise_stage, noise_step
    from hw.kernel.sampling import sampled_input

    threefry_only = lambda key, ctr: {"bits": noise_stage(key, ctr)["bits"]}
    four = lambda key, ctr: {"z": noise_step(*key, *ctr, 4)}
    sampler = lambda key, ctr, nominal, sp: {"u": sampled_input(key, ctr, nominal, sp)}
    kw = dict(static=("key",), uint32=("key", "ctr"))
    return {"noise_dp": trace(noise_stage, NOISE_INPUTS, **kw), "noise4_dp": trace(four, NOISE_INPUTS, **kw),
            "noise_threefry_dp": trace(threefry_only, NOISE_INPUTS, **kw),
            "sampler4_dp": trace(sampler, {"key": 2, "ctr": 2, "nominal": 4, "sp": 12}, static=("key", "sp"),
                                 uint32=("key", "ctr"))}


def _unit_verilog(name):
    """The unit's flat Verilog (cores inside) under build/synth/verilog/noise and its datapath."""
    from hw.dataflow import Datapath
    from hw.emit import write_verilog
    datapath = Datapath(_unit_graphs()[name])
    out_dir = Path(__file__).resolve().parent.parent / "build" / "synth" / "verilog" / "noise"
    return write_verilog(datapath, name, out_dir), datapath


def synth_lines(names=None):
    """Yosys xcup LUT / FF / DSP / BRAM36 / CARRY8 of the units of :func:`_unit_graphs`: markdown."""
    from hw.synth import SynthUnit, synthesize

    lines = ["| datapath | LUTs | FFs | DSPs | BRAM36 | CARRY8 (equiv.) | LUT levels | latency (cycles) |",
             "|---|---:|---:|---:|---:|---:|---:|---:|"]
    for name in names or _unit_graphs():
        path, datapath = _unit_verilog(name)
        r = synthesize([SynthUnit((path,), name)], mode="flat")
        lines.append(f"| {name} | {r['luts']:,} | {r['ffs']:,} | {r['dsps']} | {r['bram36']} | {r['carry8_equiv']} | "
                     f"{r['logic_levels']} | {datapath.latency} |")
    return lines + ["", f"tool: {r['tool']}"]


def ecp5_lines(name, seeds=1):
    """LUT4 / FF / DP16KD / MULT18 / fmax of one unit on ECP5 (``hw.synth.implement``, out of context): markdown."""
    from hw.synth.implement import implement_design
    path, _ = _unit_verilog(name)
    r = implement_design((path,), name, seeds=seeds)
    if not r["fits"]:
        return [f"{name}: does not fit: {r['message']}"]
    return ["| unit | LUT4 | FF | DP16KD | MULT18 | fmax median (MHz) | best | seeds |", "|---|---:|---:|---:|---:|---:|---:|---:|",
            f"| {name} | {r['lut4']:,} | {r['ff']:,} | {r['dp16kd']} | {r['mult18']} | {r['fmax_mhz']} | "
            f"{r['fmax_best_mhz']} | {seeds} |", "", f"critical path: {r['critical_path']}", f"tool: {r['tool']}"]


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--draws", type=int, default=10_000_000)
    parser.add_argument("--seed", type=int, default=0, help="first of the two seeds drawn")
    parser.add_argument("--synth", action="store_true", help="synthesise the generator (Yosys, xcu55c) instead")
    parser.add_argument("--units", nargs="+", help="with --synth: only these units (noise_dp, noise4_dp, "
                        "noise_threefry_dp, sampler4_dp)")
    parser.add_argument("--ecp5", metavar="UNIT", help="implement one unit on ECP5 (nextpnr) instead")
    parser.add_argument("--seeds", type=int, default=1, help="with --ecp5: placement seeds")
    parser.add_argument("--rtl", type=int, metavar="N", help="check N counters RTL vs golden instead")
    parser.add_argument("--designs", action="store_true", help="exact properties of the candidate constructions instead")
    parser.add_argument("--simulator", default="verilator", choices=("verilator", "icarus"))
    args = parser.parse_args(argv)
    start = time.perf_counter()
    if args.designs:
        print("\n".join(design_lines()))
        return 0
    if args.rtl is not None:
        bad, first = rtl_mismatches(args.rtl, args.simulator)
        print(f"{args.rtl:,} counters on {args.simulator}: {len(bad):,} rows differ from golden {first}"
              f"({time.perf_counter() - start:.1f} s)")
        return 0 if not len(bad) else 1
    if args.ecp5:
        print("\n".join(ecp5_lines(args.ecp5, args.seeds)))
        print(f"\n{time.perf_counter() - start:.1f} s")
        return 0
    if args.synth:
        print("\n".join(synth_lines(args.units)))
        print(f"\n{time.perf_counter() - start:.1f} s")
        return 0
    stats = noise_statistics(args.draws, args.seed)
    lines, ok = table(stats)
    print("\n".join(lines))
    print(f"\n{time.perf_counter() - start:.1f} s")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
