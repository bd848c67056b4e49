"""Fan a campaign's runs out on ``dask.distributed`` and keep every result on disk as it arrives.

:func:`open_client` gives a client on a new :class:`distributed.LocalCluster` (W worker processes,
one thread each, a memory limit each, the dashboard on a free port) or on an existing scheduler
(``tcp://host:port``, a short connect timeout, so a wrong address fails in seconds). :func:`run_campaign` skips the runs
whose ``OUT/runs/<run_id>.json`` exists, builds each RTL shape once in this process (the workers
then find the simulator build up to date), submits the rest with one retry each, and as each
finishes writes its record atomically (a temporary file renamed over the final name, so an
interrupted campaign never leaves a half-written record), or, when both tries failed,
``OUT/failures/<run_id>.json`` with the error and its traceback.
"""

import json
import os
import tempfile
import time
import traceback
from contextlib import contextmanager
from pathlib import Path

from tqdm import tqdm

__all__ = ["open_client", "run_campaign", "write_json_atomic", "RUNS_DIR", "FAILURES_DIR", "CONNECT_TIMEOUT_S"]

RUNS_DIR = "runs"
FAILURES_DIR = "failures"
#: Seconds to wait for an existing scheduler before giving up.
CONNECT_TIMEOUT_S = 5


def write_json_atomic(path, obj):
    """Write ``obj`` as JSON to ``path`` through a temporary file in the same folder and a rename."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(fd, "w") as handle:
            json.dump(obj, handle, indent=1)
            handle.write("\n")
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _check_address(address):
    host, sep, port = address.removeprefix("tcp://").rpartition(":")
    if not sep or not host or not port.isdigit():
        raise ValueError(f"--scheduler {address!r}: expected tcp://HOST:PORT or HOST:PORT")


@contextmanager
def open_client(workers=2, scheduler=None, memory_limit="4GiB", connect_timeout_s=CONNECT_TIMEOUT_S):
    """``(client, executor)``: a Dask client and a JSON-ready description of where the runs execute.

    ``ValueError`` for a malformed or unreachable ``scheduler`` or a bad ``workers``, before anything runs.
    """
    from distributed import Client, LocalCluster
    if scheduler is not None:
        _check_address(scheduler)
        try:
            client = Client(scheduler, timeout=connect_timeout_s)
        except (OSError, TimeoutError) as error:
            raise ValueError(f"--scheduler {scheduler!r}: no scheduler reachable within {connect_timeout_s} s "
                             f"({error})") from None
        executor = {"kind": "scheduler", "address": scheduler,
                    "workers": len(client.scheduler_info().get("workers", {}))}
        try:
            yield client, executor
        finally:
            client.close()
        return
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"--workers must be a positive integer, not {workers!r}")
    with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, memory_limit=memory_limit,
                      dashboard_address=":0") as cluster, Client(cluster) as client:
        yield client, {"kind": "LocalCluster", "workers": workers, "threads_per_worker": 1,
                       "memory_limit": memory_limit}


def _prebuild(runs, engine):
    """Build every distinct RTL shape the runs need, here, once (no-op for the golden engine)."""
    if engine == "golden":
        return
    from sim.engines import build_array_sim
    for cfg in sorted({r.scenario.array_config() for r in runs}, key=lambda c: c.tag):
        build_array_sim(cfg, engine)


def _error_of(future):
    """``(one line, full traceback)`` of a future that did not finish (an error, or a lost worker)."""
    try:
        error = future.exception()
    except BaseException as other:          # cancelled: the worker or the scheduler went away
        error = other
        return f"{type(error).__name__}: {error} (future {future.status})", ""
    text = "".join(traceback.format_exception(type(error), error, future.traceback()))
    return f"{type(error).__name__}: {error}", text


def run_campaign(runs, out_dir, client, engine="golden", progress=True):
    """Execute the runs not yet on disk; returns ``{"executed", "skipped", "failed", "wall_time_s"}``.

    ``failed`` lists the run ids that failed twice (their records are in ``OUT/failures/``).
    """
    from distributed import as_completed

    from .worker import execute_run
    out_dir = Path(out_dir)
    runs_dir, failures_dir = out_dir / RUNS_DIR, out_dir / FAILURES_DIR
    pending = [r for r in runs if not (runs_dir / f"{r.run_id}.json").exists()]
    start = time.perf_counter()
    _prebuild(pending, engine)
    futures = {client.submit(execute_run, r, engine, retries=1, pure=False): r for r in pending}
    failed = []
    bar = tqdm(total=len(runs), initial=len(runs) - len(pending), desc="sweep", unit="run", disable=not progress)
    try:
        for future in as_completed(futures):
            spec = futures.pop(future)
            if future.status == "finished":
                write_json_atomic(runs_dir / f"{spec.run_id}.json", future.result())
                (failures_dir / f"{spec.run_id}.json").unlink(missing_ok=True)
            else:
                error, text = _error_of(future)
                failed.append(spec.run_id)
                write_json_atomic(failures_dir / f"{spec.run_id}.json", {
                    "run_id": spec.run_id, "cell_id": spec.cell_id, "cell": spec.cell, "seed": spec.seed,
                    "variant": spec.variant, "attempts": 2, "error": error, "traceback": text,
                    "scenario": {k: list(v) if isinstance(v, tuple) else v for k, v in spec.scenario.values.items()}})
            bar.update(1)
    finally:
        bar.close()
        for future in futures:
            future.cancel()
    return {"executed": len(pending), "skipped": len(runs) - len(pending), "failed": failed,
            "wall_time_s": time.perf_counter() - start}
