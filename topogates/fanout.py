"""One executor interface for every fan-out (issue 17): data generation, rollouts,
regeneration and sweeps all call :func:`map_jobs` (``topogates.envs.pointmaze.run_jobs``
is a thin alias kept for its call sites).

Executors (:func:`use` / :func:`executor_from_spec`, ``verify.py --scheduler``):

* ``"local"`` (default) — a spawn-context process pool on this machine
  (``default_workers()`` processes, both cores here), or in-process with one worker;
* ``"local:N"`` — a ``dask.distributed.LocalCluster`` of N single-threaded worker
  processes, started here and closed at exit;
* ``"tcp://HOST:PORT"`` (any Dask scheduler address) — an existing Dask cluster.

Results are identical whichever executor runs the jobs: every job carries its own seeds,
results come back in job order (Dask futures are gathered in submission order), and
nothing depends on which worker ran what (tested: a small D⁺ generated locally and on a
2-worker LocalCluster is the same bytes). Dask is imported only when a Dask executor is
asked for; it is the optional extra ``topogates[cluster]``. Progress (tasks done /
remaining, ETA) goes to a ``log`` callable when given, else to the ``topogates.fanout``
logger at DEBUG (``verify.py -v`` shows it); this module configures no handler.

Written here rather than with ``concurrent.futures`` alone because the same call must run
on a Dask cluster without a second code path; ``distributed.Client`` already implements
``submit`` / ``gather`` on a cluster, so the Dask executor is a thin adapter to it.
"""
from __future__ import annotations

import atexit
import concurrent.futures as cf
import logging
import multiprocessing
import os
import time
from typing import Any, Callable, Sequence

__all__ = ["LocalExecutor", "DaskExecutor", "executor_from_spec", "use", "current", "map_jobs",
           "default_workers", "CLUSTER_INSTALL"]

_log = logging.getLogger(__name__)
#: how to install the optional Dask executor (pyproject extra ``cluster``)
CLUSTER_INSTALL = "pip install 'topogates[cluster]'"


def default_workers() -> int:
    """Both cores of the target machine (at most ``os.cpu_count()``)."""
    return max(1, min(2, os.cpu_count() or 1))


class _Progress:
    """Progress lines to ``log`` (None: the module logger at DEBUG): at most one per
    :data:`PROGRESS_EVERY` seconds, and the last."""

    def __init__(self, log, total: int):
        self.log, self.total, self.t0, self.last = log, total, time.perf_counter(), -1e9
        if log is None:
            self.log = _log.debug if _log.isEnabledFor(logging.DEBUG) else None

    def __call__(self, done: int) -> None:
        if self.log is None or self.total < 2:
            return
        now = time.perf_counter()
        if done < self.total and now - self.last < PROGRESS_EVERY:
            return
        self.last = now
        el = now - self.t0
        eta = el / done * (self.total - done) if done else float("nan")
        self.log(f"{done}/{self.total} tasks done, {self.total - done} remaining, ETA {eta:.0f} s")


PROGRESS_EVERY = 10.0


class LocalExecutor:
    """Processes on this machine (spawn context); in-process when ``workers`` is 1."""

    name = "local"

    def __init__(self, workers: int | None = None):
        workers = default_workers() if workers is None else int(workers)
        if workers < 1:
            raise ValueError(f"workers: must be >= 1, got {workers}")
        self.workers = workers

    def map(self, fn: Callable[[Any], Any], jobs: Sequence[Any], *, workers: int | None = None,
            log: Callable[[str], None] | None = None) -> list:
        n = self.workers if workers is None else int(workers)
        if n < 1:
            raise ValueError(f"workers: must be >= 1, got {n}")
        prog = _Progress(log, len(jobs))
        _log.debug("fan-out: %d jobs of %s on %d local process(es)", len(jobs), _name(fn),
                   1 if n == 1 or len(jobs) <= 1 else min(n, len(jobs)))
        if n == 1 or len(jobs) <= 1:
            out = []
            for j in jobs:
                out.append(fn(j))
                prog(len(out))
            return out
        ctx = multiprocessing.get_context("spawn")
        with cf.ProcessPoolExecutor(max_workers=min(n, len(jobs)), mp_context=ctx) as pool:
            futs = [pool.submit(fn, j) for j in jobs]
            for k, _ in enumerate(cf.as_completed(futs), 1):
                prog(k)
            return [f.result() for f in futs]          # job order


class DaskExecutor:
    """A ``dask.distributed`` cluster: an address, or a LocalCluster of ``n`` workers."""

    name = "dask"

    def __init__(self, address: str | None = None, *, n_workers: int | None = None):
        try:
            from distributed import Client, LocalCluster
        except ImportError as exc:     # the optional extra 'cluster' is not installed
            raise ModuleNotFoundError(f"a Dask executor needs the packages dask and distributed, which are "
                                      f"not installed ({type(exc).__name__}: {exc}); install them with "
                                      f"`{CLUSTER_INSTALL}`", name="distributed") from exc
        self.cluster = None
        if address is None:
            self.cluster = LocalCluster(n_workers=int(n_workers or default_workers()), threads_per_worker=1,
                                        processes=True, dashboard_address=None)
            address = self.cluster.scheduler_address
            _log.info("fan-out: dask LocalCluster of %d workers at %s", int(n_workers or default_workers()),
                      address)
        else:
            _log.info("fan-out: dask cluster at %s", address)
        self.client = Client(address)
        self.address = address
        atexit.register(self.close)

    def map(self, fn: Callable[[Any], Any], jobs: Sequence[Any], *, workers: int | None = None,
            log: Callable[[str], None] | None = None) -> list:
        from distributed import as_completed
        prog = _Progress(log, len(jobs))
        _log.debug("fan-out: %d jobs of %s on the dask cluster at %s", len(jobs), _name(fn), self.address)
        futs = [self.client.submit(fn, j, pure=False) for j in jobs]
        for k, _ in enumerate(as_completed(futs), 1):
            prog(k)
        return self.client.gather(futs)                 # submission (= job) order

    def close(self) -> None:
        for obj in (getattr(self, "client", None), getattr(self, "cluster", None)):
            if obj is not None:
                try:
                    obj.close()
                except Exception:  # noqa: BLE001 - closing at exit must not raise
                    pass
        self.client = self.cluster = None


def _name(fn) -> str:
    return f"{getattr(fn, '__module__', '?')}.{getattr(fn, '__qualname__', repr(fn))}"


def executor_from_spec(spec: str | None):
    """``None`` / ``"local"`` / ``"local:N"`` / a Dask scheduler address (see the module
    docstring); ValueError naming the argument otherwise."""
    if spec is None or spec == "local":
        return LocalExecutor()
    if not isinstance(spec, str):
        raise ValueError(f"--scheduler: expected 'local', 'local:N' or a Dask address, got {spec!r}")
    if spec.startswith("local:"):
        n = spec.split(":", 1)[1]
        if not n.isdigit() or int(n) < 1:
            raise ValueError(f"--scheduler {spec!r}: N in 'local:N' must be a positive integer")
        return DaskExecutor(n_workers=int(n))
    if "://" in spec or ":" in spec:
        return DaskExecutor(spec)
    raise ValueError(f"--scheduler {spec!r}: expected 'local', 'local:N' or a Dask scheduler address "
                     f"such as tcp://10.0.0.1:8786")


_CURRENT: dict = {"executor": None}


def use(executor) -> None:
    """Make ``executor`` the one :func:`map_jobs` uses (None: back to the local default)."""
    _CURRENT["executor"] = executor


def current():
    if _CURRENT["executor"] is None:
        _CURRENT["executor"] = LocalExecutor()
    return _CURRENT["executor"]


def map_jobs(fn: Callable[[Any], Any], jobs: Sequence[Any], *, workers: int | None = None,
             log: Callable[[str], None] | None = None) -> list:
    """``[fn(job) for job in jobs]`` on the current executor, in job order. ``workers``
    caps the local pool (ignored by a Dask cluster, whose size is the cluster's). The
    wall time counts as the stage of ``fn`` (:func:`topogates.stages.stage_of`), if any."""
    from topogates.stages import stage, stage_of
    name = stage_of(fn)
    if name is None:
        return current().map(fn, list(jobs), workers=workers, log=log)
    with stage(name):
        return current().map(fn, list(jobs), workers=workers, log=log)
