"""theorems.store.generation_lock: what two claim processes both miss is computed once."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from theorems import store
from theorems.claims import Context

pytest.importorskip("fcntl")


def test_two_missers_of_one_entry_compute_it_once_and_read_the_same_bytes(tmp_path):
    calls, logs, out = [], [], {}

    def compute(tag):
        def f():
            calls.append(tag)
            time.sleep(0.6)
            return {"x": np.arange(5.0) * (1 if tag == "a" else 2)}   # B's would differ
        return f

    def run(tag):
        out[tag] = store.cached_arrays("thing", {"k": 1}, compute(tag), cache_dir=tmp_path,
                                       log=logs.append)
    from topogates import stages
    a = threading.Thread(target=run, args=("a",))
    a.start()
    time.sleep(0.2)
    stages.reset()
    run("b")
    waited = stages.profile().get("waiting", 0.0)
    a.join()
    assert calls == ["a"]
    assert 0.2 <= waited <= 0.6        # b's wait counts as waiting, the work is a's
    assert not out["a"].hit and out["b"].hit and out["a"].sha256 == out["b"].sha256
    assert np.array_equal(out["b"].arrays["x"], np.arange(5.0))
    assert any(line.startswith("waiting for another process computing thing") for line in logs)
    # the lock is gone with its holder: a third caller reads without waiting
    logs.clear()
    assert store.cached_arrays("thing", {"k": 1}, compute("c"), cache_dir=tmp_path, log=logs.append).hit
    assert not any("waiting" in line for line in logs)


def test_different_entries_do_not_wait_for_each_other(tmp_path):
    started = []

    def compute(tag):
        def f():
            started.append((tag, time.perf_counter()))
            time.sleep(0.4)
            return {"x": np.zeros(2)}
        return f
    t = threading.Thread(target=store.cached_arrays, args=("thing", {"k": 1}, compute("a")),
                         kwargs={"cache_dir": tmp_path})
    t.start()
    time.sleep(0.05)
    store.cached_arrays("thing", {"k": 2}, compute("b"), cache_dir=tmp_path)
    t.join()
    (_, ta), (_, tb) = sorted(started)
    assert abs(tb - ta) < 0.3          # b started while a was still computing


def test_a_batch_of_d_plus_is_generated_once_by_two_claims(tmp_path):
    """``pointmaze_data.generate_missing``, the D⁺ path of both backends and of the embodiments:
    the second caller waits for the first, probes again and generates nothing."""
    from theorems.pointmaze_data import generate_missing
    from topogates.envs.oracle import OracleConfig
    ctx = Context(mode="all", cache_dir=tmp_path, quiet=True)
    cfgs = [OracleConfig(maze="medium", task=t, n_success=2) for t in (1, 2)]
    batches, out = [], {}

    def fake_generate(todo, workers=None, log=None):
        batches.append([c.task for c in todo])
        time.sleep(0.6)
        return [{"states": np.full((3, 4), float(c.task)), "lengths": np.array([3])} for c in todo]

    def run(tag):
        out[tag] = generate_missing(ctx, "pointmaze_dplus", cfgs, fake_generate, "D⁺")
    a = threading.Thread(target=run, args=("a",))
    a.start()
    time.sleep(0.2)
    run("b")
    a.join()
    assert batches == [[1, 2]]
    assert {k: v.sha256 for k, v in out["a"].items()} == {k: v.sha256 for k, v in out["b"].items()}
    assert all(v.hit for v in out["b"].values())


def test_a_killed_holder_leaves_no_stale_lock(tmp_path):
    lock = tmp_path / ".x.lock"
    code = ("import sys, time; from theorems.store import generation_lock\n"
            f"with generation_lock({str(lock)!r}):\n    print('held', flush=True); time.sleep(60)\n")
    p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True,
                         cwd=os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    try:
        assert p.stdout.readline().strip() == "held"
        p.send_signal(signal.SIGKILL)
        p.wait(timeout=30)
        logs = []
        t = time.perf_counter()
        with store.generation_lock(lock, log=logs.append):
            pass
        assert time.perf_counter() - t < 5 and not logs
    finally:
        if p.poll() is None:
            p.kill()
