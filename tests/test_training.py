"""theorems.training: ψθ trained side by side in worker processes are the ψθ trained in
this process, weight for weight and bit for bit; a worker with other numerics refuses."""
from __future__ import annotations

from dataclasses import replace

import pytest

torch = pytest.importorskip("torch")

from theorems.claims import Context  # noqa: E402
from theorems.store import checkpoint_cache  # noqa: E402
from theorems.training import check_worker_numerics, prefetch_embeddings  # noqa: E402
from topogates import embedding as E  # noqa: E402
from topogates.numerics import numerics_key  # noqa: E402


def _tiny(seed: int) -> E.EmbeddingConfig:
    return replace(E.EmbeddingConfig(), seed=seed, max_steps=60, eval_every=20, hidden=(16, 16))


def test_prefetched_checkpoints_equal_training_here(strip_carrier, tmp_path):
    carrier, _ = strip_carrier
    ctx = Context(seed=0, mode="all", registry_dir=tmp_path / "reg", cache_dir=tmp_path / "cache", quiet=True)
    items = [(carrier, _tiny(s)) for s in (0, 1, 2)] + [(carrier, _tiny(0))]     # a duplicate
    assert prefetch_embeddings(ctx, items) == 3
    assert prefetch_embeddings(ctx, items) == 0                 # cached now
    cache = checkpoint_cache(ctx.cache_dir)
    for s in (0, 1, 2):
        got = E.train_embedding(carrier, _tiny(s), cache=cache)     # a cache hit
        assert getattr(got.report, "from_cache", False)
        ref = E.train_embedding(carrier, _tiny(s))                  # trained here
        a, b = got.model.state_dict(), ref.model.state_dict()
        assert a.keys() == b.keys()
        for k in a:
            assert torch.equal(a[k], b[k]), (s, k)
    other = E.train_embedding(carrier, _tiny(7)).model.state_dict()
    assert not all(torch.equal(other[k], b[k]) for k in b)


def test_a_single_missing_training_is_left_to_the_caller(strip_carrier, tmp_path):
    carrier, _ = strip_carrier
    ctx = Context(seed=0, mode="all", registry_dir=tmp_path / "reg", cache_dir=tmp_path / "cache", quiet=True)
    assert prefetch_embeddings(ctx, [(carrier, _tiny(0))]) == 0
    assert not list((tmp_path / "cache").rglob("*.pt"))


def test_a_worker_with_other_numerics_refuses():
    here = numerics_key()
    check_worker_numerics(here)
    with pytest.raises(RuntimeError, match="differ from the caller"):
        check_worker_numerics({**here, "cpu_capability": "SOMETHING_ELSE"})
