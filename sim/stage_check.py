"""A compiled stage (spatial or folded) against the golden model on all 32 bits of every output.

The stage vectors (:func:`hw.kernel.vectors.stage_vectors`: inf/NaN, zeros, subnormals, box faces
mixed in) stream through the stage's datapath on a simulator; the golden model evaluates the same
kernel function on the same bits. Shared by the stage tests, the folding tests and
``bench/fold_bit_exact.py``.
"""

import numpy as np

from hw.kernel import rollout_stage_fn, terminal_stage_fn, trace_stages
from hw.kernel.golden import eval_stage
from hw.kernel.vectors import stage_vectors

from .datapath import run_datapath

__all__ = ["stage_mismatches"]


def stage_mismatches(model, stage, simulator, n, rng, module_name, budget=None):
    """Run ``n`` vectors of ``model``'s ``stage`` ("rollout" or "terminal") on ``simulator``.

    ``budget`` (units per kind, see :mod:`hw.dataflow.modulo`) folds the datapath; ``None`` is the
    spatial one. Returns ``(mismatching rows, inf/NaN golden outputs)``; prints the first mismatch of
    each output group and segment in hex.
    """
    graph = trace_stages(model)[0 if stage == "rollout" else 1]
    fn = rollout_stage_fn(model) if stage == "rollout" else terminal_stage_fn(model)
    streamed, static, segment = stage_vectors(model, n, max(1, n // 100), rng, with_u=(stage == "rollout"))
    rtl = run_datapath(graph, module_name, streamed, static, segment, simulator, budget=budget)
    mismatches, specials = 0, 0
    for s in np.unique(segment):
        rows = segment == s
        golden = eval_stage(fn, **{g: v[rows] for g, v in streamed.items()}, p=static["p"][s])
        for group, bits in golden.items():
            bad = np.nonzero(np.any(bits != rtl[group][rows], axis=1))[0]
            mismatches += len(bad)
            specials += int(np.sum((bits & 0x7F800000) == 0x7F800000))
            if len(bad):
                i = bad[0]
                print(f"{group} row {i}: rtl {[hex(v) for v in rtl[group][rows][i]]} golden {[hex(v) for v in bits[i]]}")
    return mismatches, specials
