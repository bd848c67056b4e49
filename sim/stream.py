"""Run vectors through a pipelined component's Verilog with :mod:`sim.stream_tb`."""

import os
import tempfile
from pathlib import Path

import numpy as np

from .runner import run_test

__all__ = ["stream_vectors"]


def stream_vectors(runner, toplevel, build_dir, *, inputs, outputs, latency, static=None, segment=None, settle=0, ii=1):
    """Stream ``inputs`` through a built design; return a dict output port -> (N, k) uint32.

    Parameters
    ----------
    inputs : dict port -> (N, k) uint32, one row per cycle.
    outputs : dict port -> k (32-bit words).
    static : dict port -> (S, k) uint32, held while the vectors of a segment flow.
    segment : (N,) non-decreasing ints, the static row each vector uses (default all 0).
    ii : cycles between input sets (a folded datapath's initiation interval; default 1).
    """
    if isinstance(ii, bool) or not isinstance(ii, int) or ii < 1:
        raise ValueError(f"ii must be a positive integer, not {ii!r}")
    inputs = {p: np.asarray(v, dtype=np.uint32).reshape(len(v), -1) for p, v in inputs.items()}
    n = len(next(iter(inputs.values())))
    segment = np.zeros(n, dtype=np.int64) if segment is None else np.asarray(segment, dtype=np.int64)
    if np.any(np.diff(segment) < 0):
        raise ValueError("segment indices must be non-decreasing")
    spec = {f"in_{p}": v for p, v in inputs.items()}
    spec.update({f"static_{p}": np.asarray(v, dtype=np.uint32).reshape(len(v), -1) for p, v in (static or {}).items()})
    spec.update(segment=segment, latency=latency, settle=settle, ii=ii,
                out_ports=np.array(list(outputs)), out_words=np.array(list(outputs.values())))
    with tempfile.TemporaryDirectory(prefix="stream_", dir=build_dir) as tmp:
        spec_path, results_path = Path(tmp) / "spec.npz", Path(tmp) / "out.npz"
        np.savez(spec_path, **spec)
        run_test(runner, toplevel, "sim.stream_tb", build_dir,
                 extra_env={"STREAM_SPEC": str(spec_path), "STREAM_RESULTS": str(results_path)},
                 log_file=Path(build_dir) / f"run_{os.getpid()}.log")
        with np.load(results_path) as z:
            results = {p: z[p] for p in outputs}
    for p, v in results.items():
        if len(v) != n:
            raise RuntimeError(f"{toplevel} returned {len(v)} values on {p} for {n} input vectors")
    return results
