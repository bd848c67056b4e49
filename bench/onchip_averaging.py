"""Cycles, bytes and area of one MPPI iteration averaged on chip (``ArrayConfig(averaging="onchip")``).

    python bench/onchip_averaging.py [-P 2] [-H 25] [-S 5] [-N 200] [--synth] [--synth-array]

Cycles (:meth:`hw.rollout.assemble.AssembledArray.mppi_cycles`, the model the RTL tests check against the
simulation): start to the N-th cost at the averaging unit, the unit's passes, the result words.
Bytes per control step each way, counted from the register map: host -> chip the register writes (N,
x0, p, the sampling and averaging words, 4 bytes each) and the nominal (H x nu float32, S beats); chip ->
host the result words (H x nu + 4), as 64-bit beats on AXI (``m_axis_cost``) and as the 48-bit
(index, word) payload of the native ``o_cost``. On AXI two control writes more (CTRL = START | IRQ_EN,
STATUS = DONE to clear), as :mod:`host.link` counts them. ``--synth``: Yosys xcup LUT / FF / DSP of the
averaging unit (per module: its own logic once, each float core once x its count); ``--synth-array``
also the array with and without the unit (long: the whole array per module).
"""

import argparse
import json
import time
from pathlib import Path

from hw.config import ArrayConfig
from hw.rollout import build_array
from hw.rollout.arbiter import INDEX_BITS
from host.link import link_bytes


def traffic(design, n):
    """{bus: (bytes host -> chip, bytes chip -> host)} of one averaged batch of ``n``
    (:func:`host.link.link_bytes`; the native bus writes no CTRL / STATUS and sends 48-bit result beats)."""
    averaged, sampled = (link_bytes(design.cfg, mode, n) for mode in ("onchip_averaging", "onchip_sampling"))
    native_out = design.layout.output_words(n, averaged=True) * (INDEX_BITS + 32) // 8
    return {"native": (averaged.to_chip_total - averaged.to_chip["control"], native_out),
            "axi": (averaged.to_chip_total, averaged.from_chip_total),
            "host averaging, axi": (sampled.to_chip_total, sampled.from_chip_total)}


def synth_averager(design, out_dir):
    from hw.synth import synthesize
    from hw.synth.hierarchy import units_from_hierarchy
    files = design.library.write(out_dir)
    name = design.modules["averager"]
    return synthesize(units_from_hierarchy(files, name), mode="per-module", jobs=1)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-P", type=int, default=2)
    parser.add_argument("-H", type=int, default=25)
    parser.add_argument("-S", type=int, default=5)
    parser.add_argument("-N", type=int, default=200)
    parser.add_argument("--synth", action="store_true")
    parser.add_argument("--synth-array", action="store_true")
    parser.add_argument("--json", type=Path)
    args = parser.parse_args(argv)
    cfg = ArrayConfig(pipelines=args.P, horizon=args.H, stage_size=args.S, max_rollouts=args.N,
                      sampling="onchip", averaging="onchip")
    start = time.monotonic()
    design = build_array(cfg)
    cycles = design.mppi_cycles(args.N)
    out = {"shape": cfg.tag, "n": args.N, "cycles": {"rollouts": cycles.rollouts, "averaging": cycles.averaging,
                                                     "results": cycles.results, "total": cycles.total,
                                                     "averaging_share": cycles.averaging_share}}
    print(f"{cfg.tag}, N = {args.N} (built in {time.monotonic() - start:.0f} s)")
    print(f"cycles: rollouts {cycles.rollouts}, averaging {cycles.averaging}, result words {cycles.results}, "
          f"total {cycles.total}; averaging + results add {100 * cycles.averaging_share:.0f} % to the rollouts")
    out["bytes"] = traffic(design, args.N)
    for bus, (up, down) in out["bytes"].items():
        print(f"bytes per control step, {bus}: host -> chip {up}, chip -> host {down}")
    if args.synth or args.synth_array:
        root = Path(__file__).resolve().parent.parent / "build" / "synth" / "verilog" / "onchip_averaging"
        r = synth_averager(design, root / cfg.tag)
        out["averager"] = {k: r[k] for k in ("luts", "ffs", "dsps", "logic_levels", "tool") if k in r}
        print(f"averaging unit (Yosys xcup, per module): {r['luts']:,} LUTs, {r['ffs']:,} FFs, {r['dsps']} DSPs "
              f"({r.get('tool', '')})")
    if args.synth_array:
        from hw.synth import synthesize
        from hw.synth.hierarchy import units_from_hierarchy
        for key, c in (("array_with", cfg), ("array_without", ArrayConfig(
                pipelines=args.P, horizon=args.H, stage_size=args.S, max_rollouts=args.N, sampling="onchip"))):
            d = build_array(c)
            files = d.library.write(root / c.tag)
            r = synthesize(units_from_hierarchy(files, d.top), mode="per-module", jobs=1)
            out[key] = {k: r[k] for k in ("luts", "ffs", "dsps") if k in r}
            print(f"{d.top}: {r['luts']:,} LUTs, {r['ffs']:,} FFs, {r['dsps']} DSPs")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(out, indent=2) + "\n")


if __name__ == "__main__":
    main()
