"""Accuracy of the DSL's float32 exp and reciprocal (hw.mppi) against float64, in ulp.

For every domain: the maximum error in ulp of the exact value (|y - f(x)| / ulp(f(x)), float64
reference, ulp of float32 at f(x), subnormal ulp 2^-149 below 2^-126), its distribution, and how
many results differ from the correctly rounded float32 by 0, 1, 2 or more units. Results that
overflow (the correctly rounded value is inf) must be inf and are counted apart.

    python bench/mppi_math_accuracy.py [--points 1000000] [--seed 1] [--json FILE] [--synth]

``--synth`` adds the Yosys xcup area (flat, out of context) of the exp, reciprocal and weight
datapaths at the default core latencies.
"""

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from hw.mppi.exp import exp                      # noqa: E402
from hw.mppi.reciprocal import reciprocal        # noqa: E402

BINS = (0.5, 1.0, 1.5, 2.0)


def ulp_of(ref):
    """float32 ulp at the float64 values ``ref`` (subnormal spacing 2^-149 below 2^-126)."""
    _, e = np.frexp(np.abs(ref))
    return np.ldexp(1.0, np.maximum(e - 24, -149))


def measure(fn, reference, x):
    """Error statistics of ``fn(x)`` (float32) against ``reference(x)`` (float64)."""
    with np.errstate(all="ignore"):
        y = fn(x)
        ref = reference(x.astype(np.float64))
        rounded = ref.astype(np.float32)
    overflow = np.isinf(rounded) & np.isfinite(ref)
    ok = np.isfinite(rounded)
    err = np.abs(y[ok].astype(np.float64) - ref[ok]) / ulp_of(ref[ok])
    units = np.abs(y[ok].view(np.int32).astype(np.int64) - rounded[ok].view(np.int32).astype(np.int64))
    edges = (0.0,) + BINS + (np.inf,)
    hist = {f"({lo:g}, {hi:g}]": int(np.sum((err > lo) & (err <= hi))) for lo, hi in zip(edges[:-1], edges[1:])}
    hist["0"] = int(np.sum(err == 0))
    worst = int(np.argmax(err))
    return {"points": int(x.size), "max_ulp": float(err.max()), "mean_ulp": float(err.mean()),
            "worst_x": float(x[ok][worst]), "ulp_histogram": hist,
            "units_from_correctly_rounded": {str(k): int(np.sum(units == k)) for k in (0, 1, 2)}
            | {">2": int(np.sum(units > 2))},
            "overflow_points": int(overflow.sum()), "overflow_all_inf": bool(np.all(np.isinf(y[overflow]))),
            "nan_results": int(np.sum(np.isnan(y)))}


def domains(points, rng):
    """(name, function, reference, float32 points) of every measured domain."""
    uniform = lambda lo, hi: rng.uniform(lo, hi, points).astype(np.float32)
    bits = lambda lo, hi: rng.integers(lo, hi, points, dtype=np.uint32).view(np.float32)
    e, r = np.exp, lambda d: 1.0 / d
    return [
        ("exp, weights' domain [-20, 0] (h = 20)", exp, e, uniform(-20, 0)),
        ("exp, [-104, 0], uniform", exp, e, uniform(-104, 0)),
        ("exp, underflow [-104, -87.3] (subnormal and zero results)", exp, e, uniform(-104, -87.3)),
        ("exp, (-2, 0], uniform float32 bit patterns", exp, e, -bits(0, 0x40000000)),
        ("exp, whole range [-104, 89]", exp, e, uniform(-104, 89)),
        ("reciprocal, positive normal d, random bits", reciprocal, r, bits(0x00800000, 0x7F800000)),
        ("reciprocal, [1, 2) every significand (2^23 points)", reciprocal, r,
         (np.arange(1 << 23, dtype=np.uint32) | 0x3F800000).view(np.float32)),
        ("reciprocal, subnormal d", reciprocal, r, bits(1, 0x00800000)),
        ("reciprocal, d > 2^125 (subnormal results)", reciprocal, r, bits(0x7E000000, 0x7F800000)),
    ]


def specials():
    """Named special inputs and their results (float32 bit patterns as hex)."""
    cases = {"exp": (exp, [0.0, -0.0, -np.inf, np.inf, np.nan, -1e30, -104.0, -103.97, 88.72, 88.73]),
             "reciprocal": (reciprocal, [0.0, -0.0, np.inf, -np.inf, np.nan, 1.0, -3.0, 2.0 ** -149, 2.0 ** -128, 2.0 ** 127])}
    out = {}
    for name, (fn, values) in cases.items():
        with np.errstate(all="ignore"):
            y = fn(np.array(values, dtype=np.float32))
        out[name] = {repr(v): f"{float(w)!r} (0x{int(w.view(np.uint32)):08X})" for v, w in zip(values, y)}
    return out


def synth_lines():
    """Yosys xcup LUT / FF / DSP, latency and float cores of the exp, reciprocal and weight datapaths: markdown."""
    from hw.dataflow import Datapath, trace
    from hw.dataflow.graph import CORE_OPS
    from hw.emit import write_verilog
    from hw.mppi.weights import WEIGHT_INPUTS, weight_fn
    from hw.synth import SynthUnit, synthesize

    out_dir = Path(__file__).resolve().parent.parent / "build" / "synth" / "verilog" / "mppi_math"
    cases = (("mppi_exp_dp", lambda x: {"y": [exp(x[0])]}, {"x": 1}, ()),
             ("mppi_reciprocal_dp", lambda x: {"y": [reciprocal(x[0])]}, {"x": 1}, ()),
             ("mppi_weight_dp", weight_fn, WEIGHT_INPUTS, ("wp",)))
    lines = ["| datapath | float cores | LUTs | FFs | DSPs | LUT levels | latency (cycles) |", "|---|---:|---:|---:|---:|---:|---:|"]
    for name, fn, inputs, static in cases:
        datapath = Datapath(trace(fn, inputs, static=static))
        cores = sum(v for op, v in datapath.graph.op_counts().items() if op in CORE_OPS)
        r = synthesize([SynthUnit((write_verilog(datapath, name, out_dir),), name)], mode="flat")
        lines.append(f"| {name} | {cores} | {r['luts']:,} | {r['ffs']:,} | {r['dsps']} | {r['logic_levels']} | "
                     f"{datapath.latency} |")
    return lines + ["", f"tool: {r['tool']}"]


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=1_000_000)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--json", type=Path)
    parser.add_argument("--synth", action="store_true", help="also the Yosys xcup area of the datapaths")
    args = parser.parse_args(argv)
    if args.points < 1:
        parser.error(f"--points must be >= 1, not {args.points}")
    rng = np.random.default_rng(args.seed)
    start = time.perf_counter()
    results = {}
    print("| domain | points | max ulp | mean ulp | 0 / 1 / 2 / >2 units from correctly rounded | overflows (all inf) |")
    print("|---|---:|---:|---:|---|---|")
    for name, fn, reference, x in domains(args.points, rng):
        stats = measure(fn, reference, x)
        results[name] = stats
        u = stats["units_from_correctly_rounded"]
        print(f"| {name} | {stats['points']:,} | {stats['max_ulp']:.3f} | {stats['mean_ulp']:.3f} | "
              f"{u['0']:,} / {u['1']:,} / {u['2']:,} / {u['>2']:,} | {stats['overflow_points']:,} "
              f"({stats['overflow_all_inf']}) |")
    results["specials"] = specials()
    for name, table in results["specials"].items():
        print(name + ": " + ", ".join(f"{k} -> {v}" for k, v in table.items()))
    print(f"{time.perf_counter() - start:.1f} s")
    if args.synth:
        results["synth"] = synth_lines()
        print("\n".join(results["synth"]))
    if args.json:
        args.json.write_text(json.dumps(results, indent=2))
    return results


if __name__ == "__main__":
    main()
