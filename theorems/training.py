"""Trainings that a claim or a registry writer runs one after another, trained side by side
on the fan-out executor first (issue 17: the longest serial chains of a cold run).

    prefetch_embeddings(ctx, [(carrier, EmbeddingConfig), ...])   ψθ checkpoints (T3.seed, T4)
    theorems.t6_wasserstein.prefetch_executors(ctx, seeds)        GCBC executors (T6)

A prefetch trains only what is not cached yet, each training one task of
:func:`topogates.envs.pointmaze.run_jobs` (local processes, or a Dask cluster), and puts the
results into the cache under the keys the serial code reads; that code then finds them
cached and runs as before. Nothing else changes.

Exact. ``train_embedding`` is a function of the carrier and the config under fixed numerics
(seeded generators, one thread, deterministic algorithms; ``topogates.embedding``), so a
checkpoint trained in a worker has the bytes it has when trained in this process
(``tests/test_training.py``). The numerics are part of every checkpoint key; a worker
whose numerics differ from the caller's (another CPU on a Dask cluster) refuses the task
(``RuntimeError``) instead of filling the caller's cache with weights of another kernel
configuration. The worker returns the checkpoint's bytes and the caller writes them, so a
remote worker needs no access to the cache directory.
"""
from __future__ import annotations

from typing import Iterable
from topogates.stages import timed

__all__ = ["prefetch_embeddings", "check_worker_numerics"]


class _Bytes:
    """A dict-backed checkpoint cache (``topogates.embedding.CheckpointCache``) in a worker."""

    def __init__(self):
        self.blobs: dict = {}

    def get(self, key):
        return self.blobs.get(key)

    def put(self, key, data):
        self.blobs[key] = bytes(data)
        return key


def check_worker_numerics(expected: dict) -> None:
    """RuntimeError unless this process's :func:`topogates.numerics.numerics_key` is ``expected``."""
    from topogates.numerics import numerics_key
    here = numerics_key()
    if here != expected:
        raise RuntimeError(f"training worker: numerics {here} differ from the caller's {expected}; "
                           "its weights would be cached under the caller's key (run the cluster on "
                           "one machine type, or without --scheduler)")


@timed("embedding")
def _embedding_job(job) -> tuple[str, bytes]:
    """Worker (module level, picklable): (key, checkpoint bytes) of one ψθ training."""
    carrier, cfg, expected = job
    from topogates import embedding as E
    check_worker_numerics(expected)
    cache = _Bytes()
    emb = E.train_embedding(carrier, E.EmbeddingConfig(**{**cfg, "hidden": tuple(cfg["hidden"])}), cache=cache)
    return emb.report.key, cache.blobs[emb.report.key]


def prefetch_embeddings(ctx, items: Iterable) -> int:
    """Train the ψθ of ``items`` ((carrier, EmbeddingConfig) pairs, default keys) whose
    checkpoints are not in ``ctx.cache_dir`` yet, side by side, and store them there.
    Returns how many were trained (none when fewer than two are missing: one training gains
    nothing from a pool)."""
    from theorems.store import checkpoint_cache
    from topogates import embedding as E
    from topogates.envs.pointmaze import run_jobs
    from topogates.numerics import numerics_key
    cache = checkpoint_cache(ctx.cache_dir)
    todo, seen = [], set()
    for carrier, cfg in items:
        key = E.checkpoint_key(carrier, cfg)
        if key in seen or cache.get(key) is not None:
            continue
        seen.add(key)
        todo.append((key, carrier, cfg))
    if len(todo) < 2:
        return 0
    ctx.log(f"training {len(todo)} ψθ side by side")
    nk = numerics_key()
    res = run_jobs(_embedding_job, [(c, cfg.to_json(), nk) for _, c, cfg in todo])
    for (key, _, _), (got, data) in zip(todo, res):
        if got != key:   # the same key function on both sides: a mismatch is a bug
            raise RuntimeError(f"prefetch_embeddings: worker trained key {got}, expected {key}")
        cache.put(key, data)
    return len(todo)
