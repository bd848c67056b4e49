"""A campaign's summary, from its files: ``OUT/summary.json``, ``OUT/summary.md``, ``OUT/success.png``.

Everything is read back from ``OUT/runs/*.json`` and ``OUT/failures/*.json``, never from memory, so
the summary describes what is on disk: every run in OUT, whichever ``sweep`` command wrote it (several
commands into one OUT make one campaign). Runs are grouped into cells by ``cell_id`` (same scenario,
values, variant kind and engine; only the seed differs).

Per cell: ``runs`` (finished + failed), ``failed`` (failed twice: error, e.g. a diverging plant),
``success_rate`` = successes / runs (a failed run is not a success; success: no collision, final
error <= 2 cm, settled within 5 cm for good by 5 s), why the others missed (``missed``: runs per
criterion), final error median and 90th percentile, settle time median and 90th percentile (``None``
when more than that share never settled), minimum clearance (least and median over the runs),
input total variation (sum of |u_k - u_{k-1}| over the flight; per channel divided by its actuator
range and summed, median over the runs), non-finite costs (summed over the runs).
"""

import json
from pathlib import Path

import numpy as np

from .executor import FAILURES_DIR, RUNS_DIR, write_json_atomic

__all__ = ["load_records", "summarize_cells", "write_summary", "cell_label"]


def load_records(out_dir):
    """``(runs, failures)``: the run records and the failure records (those not finished since) in OUT."""
    out_dir = Path(out_dir)
    runs = [json.loads(p.read_text()) for p in sorted((out_dir / RUNS_DIR).glob("*.json"))]
    done = {r["run_id"] for r in runs}
    failures = [json.loads(p.read_text()) for p in sorted((out_dir / FAILURES_DIR).glob("*.json"))]
    return runs, [f for f in failures if f["run_id"] not in done]


def _quantile(values, q):
    """The q-quantile of ``values`` (``inf`` allowed) or ``None``: empty, or the quantile is infinite."""
    if not values:
        return None
    v = float(np.quantile(np.asarray(values, dtype=float), q, method="inverted_cdf"))
    return v if np.isfinite(v) else None


def cell_label(cell, with_rollouts=True):
    """Short text naming a cell: scenario, variant, engine (if not golden), its parameters."""
    parts = [cell["scenario"]]
    parts += [f"random {w}" for w in cell["randomize"]]
    if cell["engine"] != "golden":
        parts.append(cell["engine"])
    parts += [f"{k}={json.dumps(v).replace(' ', '')}" for k, v in sorted(cell["params"].items())
              if with_rollouts or k != "rollouts"]
    return ", ".join(parts)


def _cell_stats(cell, n, runs, failures):
    metrics = [r["metrics"] for r in runs]
    total = len(runs) + len(failures)
    successes = sum(r["success"] for r in runs)
    settle = [m["settle_time_s"] if m["settle_time_s"] is not None else np.inf for m in metrics]
    clearance = [m["min_clearance_m"] for m in metrics if m["min_clearance_m"] is not None]
    final = [m["final_error_m"] for m in metrics]
    tv = [m["input_total_variation"]["total_normalized"] for m in metrics]
    missed = {c: sum(c in r["failed_criteria"] for r in runs) for c in ("collided", "final_error", "settle")}
    return {
        **cell, "label": cell_label(cell), "N": n, "runs": total, "finished": len(runs), "failed": len(failures),
        "successes": successes, "success_rate": successes / total if total else None, "missed": missed,
        "seeds": sorted(r["seed"] for r in runs + failures),
        "final_error_m": {"median": _quantile(final, 0.5), "p90": _quantile(final, 0.9)},
        "settle_time_s": {"median": _quantile(settle, 0.5), "p90": _quantile(settle, 0.9),
                          "never": sum(s == np.inf for s in settle)},
        "min_clearance_m": {"min": min(clearance) if clearance else None, "median": _quantile(clearance, 0.5)},
        "input_total_variation": {"normalized_median": _quantile(tv, 0.5),
                                  "thrust_n_median": _quantile([m["input_total_variation"]["thrust_n"]
                                                                for m in metrics], 0.5)},
        "disturbance_error_m_s2": {"median": _quantile([m["disturbance_error_m_s2"] for m in metrics
                                                        if m.get("disturbance_error_m_s2") is not None], 0.5)},
        "nonfinite_costs": sum(m["nonfinite_costs"] for m in metrics),
        "mean_run_wall_time_s": float(np.mean([r["run_wall_time_s"] for r in runs])) if runs else None,
        "failures": [{"run_id": f["run_id"], "seed": f["seed"], "error": f["error"]} for f in failures],
    }


def summarize_cells(runs, failures):
    """One statistics dict per cell, sorted by scenario, variant, parameters and N."""
    groups = {}
    for record in runs + failures:
        entry = groups.setdefault(record["cell_id"], {"cell": record["cell"], "runs": [], "failures": [],
                                                      "N": record["scenario"]["rollouts"]})
        entry["failures" if "error" in record else "runs"].append(record)
    cells = [_cell_stats(g["cell"], g["N"], g["runs"], g["failures"]) for g in groups.values()]
    return sorted(cells, key=lambda c: (c["scenario"], c["randomize"], c["engine"],
                                        cell_label(c, with_rollouts=False), c["N"]))


def _fmt(value, scale=1.0, digits=2):
    return "-" if value is None else f"{value * scale:.{digits}f}"


def summary_markdown(cells):
    """The per-cell table (Markdown)."""
    lines = ["| cell | N | runs | failed | success | missed: collided / final error / settle | "
             "final error median / p90 (cm) | settle median / p90 (s) | min clearance least / median (cm) | "
             "input TV (normalized, median) | thrust TV median (N) | disturbance error median (m/s^2) | "
             "non-finite costs |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for c in cells:
        m, fe, st, cl = c["missed"], c["final_error_m"], c["settle_time_s"], c["min_clearance_m"]
        rate = "-" if c["success_rate"] is None else f"{c['successes']}/{c['runs']} ({100 * c['success_rate']:.0f} %)"
        lines.append(f"| {cell_label(c, with_rollouts=False)} | {c['N']} | {c['runs']} | {c['failed']} | {rate} | "
                     f"{m['collided']} / {m['final_error']} / {m['settle']} | {_fmt(fe['median'], 100)} / "
                     f"{_fmt(fe['p90'], 100)} | {_fmt(st['median'])} / {_fmt(st['p90'])} | "
                     f"{_fmt(cl['min'], 100, 1)} / {_fmt(cl['median'], 100, 1)} | "
                     f"{_fmt(c['input_total_variation']['normalized_median'], 1, 1)} | "
                     f"{_fmt(c['input_total_variation']['thrust_n_median'], 1, 0)} | "
                     f"{_fmt(c['disturbance_error_m_s2']['median'], 1, 3)} | {c['nonfinite_costs']} |")
    failures = [(c, f) for c in cells for f in c["failures"]]
    if failures:
        lines += ["", "Failed runs (both tries):", ""]
        lines += [f"- {f['run_id']} ({cell_label(c)}, seed {f['seed']}): {f['error']}" for c, f in failures]
    return "\n".join(lines) + "\n"


def plot_success(cells, path):
    """``success.png``: success rate against N, one line per cell family (all but N equal)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    lines = {}
    for c in cells:
        lines.setdefault(cell_label(c, with_rollouts=False).replace("plant.", ""), []).append((c["N"], c["success_rate"] or 0.0))
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for i, (label, points) in enumerate(lines.items()):
        n, rate = zip(*sorted(points))
        ax.plot(n, [100 * r for r in rate], marker="os^vDP"[i % 6], linestyle=("-", "--", ":")[i // 6 % 3],
                alpha=0.85, label=label)
    ax.set_xscale("log")
    ax.set_xlabel("rollouts N")
    ax.set_ylabel("success rate (%)")
    ax.set_ylim(-3, 103)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.2), ncol=1)
    ax.set_title("success: no collision, final error <= 2 cm, settled by 5 s", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return Path(path)


def write_summary(out_dir, executor, campaign=None):
    """Write summary.json, summary.md and success.png into ``out_dir`` from its files; returns the cells."""
    out_dir = Path(out_dir)
    runs, failures = load_records(out_dir)
    cells = summarize_cells(runs, failures)
    write_json_atomic(out_dir / "summary.json", {"executor": executor, "campaign": campaign or {}, "cells": cells})
    text = summary_markdown(cells)
    (out_dir / "summary.md").write_text(text)
    if cells:
        plot_success(cells, out_dir / "success.png")
    return cells
