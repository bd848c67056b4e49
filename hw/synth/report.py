"""Text and markdown rendering of synthesis results."""

__all__ = ["markdown_table", "result_lines", "fmt"]


def fmt(value, digits=2):
    """A cell: ``-`` for ``None``, floats with ``digits`` decimals (integral floats as ints), else ``str``."""
    if value is None:
        return "-"
    if isinstance(value, float):
        return str(int(value)) if value.is_integer() and digits == 0 else f"{value:.{digits}f}"
    return str(value)


def markdown_table(headers, rows):
    """A GitHub-flavoured markdown table (list of lines) from headers and rows of cells."""
    lines = ["| " + " | ".join(headers) + " |", "|" + "|".join("---" for _ in headers) + "|"]
    lines += ["| " + " | ".join(fmt(c) if not isinstance(c, str) else c for c in row) + " |" for row in rows]
    return lines


def result_lines(result, title):
    """Readable lines for one :func:`hw.synth.synthesize` result (plus optional array fields)."""
    lp = result["longest_path"]
    path = ", ".join(f"{n} {t}" for t, n in lp["by_type"].items())
    lines = [title, f"  mode            {result['mode']}  ({len(result['units'])} unit(s), "
                    f"{'all cached' if result['cached'] else 'synthesised now'})"]
    rows = [("LUTs", result["luts"], result["lut_pct"]), ("FFs", result["ffs"], result["ff_pct"]),
            ("DSP48E2", result["dsps"], result["dsp_pct"]), ("BRAM36", result["bram36"], result["bram_pct"]),
            ("URAM288", result["uram"], result["uram_pct"])]
    for name, n, pct in rows:
        lines.append(f"  {name:<15} {fmt(n, 1) if isinstance(n, float) else n:>10}   {pct:8.4f} % of {result['device']}")
    lines += [f"  {'CARRY4':<15} {result['carry4']:>10}   (~{result['carry8_equiv']} CARRY8)",
              f"  {'MUXF7/8':<15} {result['muxf']:>10}",
              f"  LUT levels      {result['logic_levels']:>10}   (most LUTs on one register-to-register path)",
              f"  longest path    {lp['cells']:>10}   cells: {path or '-'}"]
    if result.get("fmax_est_mhz") is not None:
        lines.append(f"  fmax estimate   {result['fmax_est_mhz']:>10.1f}   MHz from the LUT levels (an estimate, "
                     "see hw.synth.estimate)")
    if result.get("rollout_steps_per_s"):
        lines.append(f"  rollout steps/s {result['rollout_steps_per_s']:>10.4g}   at that estimate")
    if result.get("rollouts_per_cycle") is not None:
        lines.append(f"  rollouts/cycle  {result['rollouts_per_cycle']:>10.3f}   (P / S)")
    if result.get("workarounds"):
        lines.append("  workarounds     " + ", ".join(f"{m}: {w}" for m, w in sorted(result["workarounds"].items()))
                     + "   (Yosys bug in the plain script; see hw.synth.flow.WORKAROUNDS)")
    t = result["timings_s"]
    lines.append(f"  time            {t['wall']:.1f} s wall, {t['yosys']:.1f} s in Yosys ({result['tool']})")
    return lines
