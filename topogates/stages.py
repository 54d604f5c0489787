"""Where a run's time goes, by stage (issue 17: "a per-stage profile: data generation,
carriers, embedding, shells, claims").

    @timed("carriers")
    def build_carrier(...): ...

    reset(); ...; profile()   ->  {"carriers": 1.9, "data": 41.0, ...}   (seconds, this process)

A stage's seconds are *exclusive* wall time: while a nested stage runs (``build_carrier``
inside a data step, ``shell_profile`` inside ``discover_gates``) the time is the inner
stage's, never counted twice, so the stages of a claim add up to at most its seconds and the
rest is the claim's own checking (``audits.runner`` reports it as ``claim``). Fan-out
(:func:`topogates.fanout.map_jobs`) counts its wall time under the stage of the job
function (:func:`stage_of`), so a D⁺ generated on both cores is ``data`` however many
processes ran it; the workers' own timers are not collected (their wall time is the
caller's).

Stages (:data:`STAGES`): ``data`` (MuJoCo / grid D⁺ generation), ``rollouts`` (planner,
executor and transfer rollouts), ``carriers`` (``build_carrier``), ``embedding`` (ψθ
training, or loading a checkpoint), ``executors`` (GCBC training), ``gates``
(``discover_gates`` outside its shells), ``shells`` (shell persistence profiles),
``waiting`` (for another claim process computing the same data,
``theorems.store.generation_lock``: the other claim's stage has the work).

Timing only: nothing here changes a result, so this module is left out of the registries'
code hashes (``theorems.store.CODE_EXCLUDED``); an edit here never stales a registry.
Written here (40 lines) rather than with ``cProfile``: that profiles every function call at
a 1.5–2× cost and knows nothing of stages; this costs two ``perf_counter`` calls per timed
call. Process-local and thread-local (a stage opened in one thread never closes in
another); the totals are summed over threads.
"""
from __future__ import annotations

import functools
import threading
import time
from contextlib import contextmanager
from typing import Callable, Iterator

__all__ = ["STAGES", "stage", "timed", "stage_of", "profile", "reset"]

STAGES = ("data", "rollouts", "carriers", "embedding", "executors", "gates", "shells", "waiting")

_totals: dict[str, float] = {}
_lock = threading.Lock()
_local = threading.local()


def _stack() -> list:
    s = getattr(_local, "stack", None)
    if s is None:
        s = _local.stack = []
    return s


def _add(name: str, dt: float) -> None:
    with _lock:
        _totals[name] = _totals.get(name, 0.0) + dt


@contextmanager
def stage(name: str) -> Iterator[None]:
    """Count the enclosed wall time under ``name`` (exclusive of nested stages)."""
    if name not in STAGES:
        raise ValueError(f"stage: one of {STAGES}, got {name!r}")
    st = _stack()
    now = time.perf_counter()
    if st:                                   # pause the enclosing stage
        outer = st[-1]
        _add(outer[0], now - outer[1])
    st.append([name, now])
    try:
        yield
    finally:
        now = time.perf_counter()
        _add(name, now - st.pop()[1])
        if st:                               # resume the enclosing stage
            st[-1][1] = now


def timed(name: str) -> Callable[[Callable], Callable]:
    """Decorator: every call of the function is time of stage ``name`` (:func:`stage`);
    ``stage_of(fn)`` is ``name``."""
    if name not in STAGES:
        raise ValueError(f"timed: one of {STAGES}, got {name!r}")

    def deco(fn: Callable) -> Callable:
        @functools.wraps(fn)
        def wrapper(*args, **kwargs):
            with stage(name):
                return fn(*args, **kwargs)
        wrapper.__stage__ = name
        return wrapper
    return deco


def stage_of(fn: Callable) -> str | None:
    """The stage a :func:`timed` function counts under, else ``None``."""
    return getattr(fn, "__stage__", None)


def profile() -> dict[str, float]:
    """Seconds per stage in this process since the last :func:`reset` (stages in
    :data:`STAGES` order; stages not entered are left out). A stage still open counts up
    to now."""
    now = time.perf_counter()
    with _lock:
        out = dict(_totals)
    st = getattr(_local, "stack", None)
    if st:
        out[st[-1][0]] = out.get(st[-1][0], 0.0) + now - st[-1][1]
    return {k: out[k] for k in STAGES if k in out}


def reset() -> None:
    """Zero the totals (the runner calls it before each claim). Open stages keep running
    and count from now."""
    now = time.perf_counter()
    with _lock:
        _totals.clear()
    st = getattr(_local, "stack", None)
    if st:
        st[-1][1] = now
