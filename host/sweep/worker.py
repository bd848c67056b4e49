"""What a Dask worker does for one run: fly the resolved scenario, score it, return the run record.

:func:`execute_run` is a plain function of a :class:`host.sweep.grid.RunSpec` (pickled to the worker)
and an engine name; it returns a JSON-ready dict that the client writes to ``OUT/runs/<run_id>.json``.
A flight whose plant state leaves the finite numbers raises :class:`FlightDiverged`, so it is retried
and then reported as a failure with that message instead of being scored on NaNs.
"""

import os
import platform
import time

import numpy as np

__all__ = ["execute_run", "FlightDiverged", "is_success", "failed_criteria", "SUCCESS_FINAL_ERROR_M",
           "SUCCESS_SETTLE_S"]

#: Success: no collision, final position error at most this (m) ...
SUCCESS_FINAL_ERROR_M = 0.02
#: ... and settled (within :data:`host.closed_loop.SETTLE_RADIUS_M` for good) by this time (s).
SUCCESS_SETTLE_S = 5.0


class FlightDiverged(RuntimeError):
    """The simulated vehicle's state became non-finite (inf or NaN)."""


def failed_criteria(metrics):
    """The success criteria a flight missed: a subset of ``["collided", "final_error", "settle"]``."""
    missed = []
    if metrics["collided"]:
        missed.append("collided")
    if not metrics["final_error_m"] <= SUCCESS_FINAL_ERROR_M:
        missed.append("final_error")
    settle = metrics["settle_time_s"]
    if settle is None or settle > SUCCESS_SETTLE_S:
        missed.append("settle")
    return missed


def is_success(metrics):
    """No collision, final error <= 2 cm, settled within 5 s (see :func:`failed_criteria`)."""
    return not failed_criteria(metrics)


def execute_run(spec, engine):
    """Fly ``spec.scenario`` on ``engine``; the run record (dict) or :class:`FlightDiverged`."""
    from host.commands.run import fly_and_score
    scenario = spec.scenario
    cfg = scenario.array_config()
    scenario.check_engine(cfg)
    start = time.perf_counter()
    flight, metrics = fly_and_score(scenario, cfg, engine, progress=False)
    bad = ~np.isfinite(flight.states).all(axis=1)
    if bad.any():
        raise FlightDiverged(f"plant state non-finite from t = {flight.t_s[np.argmax(bad)]:.2f} s "
                             f"(run {spec.run_id})")
    return {"run_id": spec.run_id, "cell_id": spec.cell_id, "cell": spec.cell, "seed": spec.seed,
            "variant": spec.variant, "success": is_success(metrics), "failed_criteria": failed_criteria(metrics),
            "metrics": metrics, "scenario": _jsonable(scenario.values),
            "worker": f"{platform.node()}:{os.getpid()}", "run_wall_time_s": time.perf_counter() - start}


def _jsonable(values):
    return {k: list(v) if isinstance(v, tuple) else v for k, v in values.items()}
