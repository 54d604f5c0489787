"""topogates.fanout: one executor interface, local processes or a Dask cluster, with the
same bytes either way (issue 17)."""
from __future__ import annotations

import numpy as np
import pytest

from topogates import fanout


def _square(x):
    return int(x) * int(x)


def test_local_executor_keeps_job_order_for_any_worker_count():
    jobs = list(range(7))
    one = fanout.LocalExecutor(1).map(_square, jobs)
    two = fanout.LocalExecutor(2).map(_square, jobs)
    assert one == two == [j * j for j in jobs]
    with pytest.raises(ValueError, match="workers"):
        fanout.LocalExecutor(0)


@pytest.mark.parametrize("spec", ["local:0", "local:x", "nowhere", 3])
def test_a_bad_scheduler_is_an_error_naming_the_flag(spec):
    with pytest.raises(ValueError, match="--scheduler"):
        fanout.executor_from_spec(spec)


def test_progress_lines_name_done_remaining_and_eta():
    lines = []
    fanout.LocalExecutor(1).map(_square, list(range(3)), log=lines.append)
    assert lines and lines[-1].startswith("3/3 tasks done, 0 remaining, ETA")


def test_dplus_on_a_two_worker_local_cluster_is_the_same_bytes_as_local():
    """A small regeneration both ways: the gymnasium-robotics oracle D⁺ of one task
    (4 successes in batches of 2, so several jobs) through the local pool and through a
    2-worker dask LocalCluster, compared by content hash."""
    pytest.importorskip("distributed")
    from theorems.store import arrays_sha256
    from topogates.envs.oracle import OracleConfig, generate
    cfg = OracleConfig(maze="medium", task=1, n_success=4, batch=2, seed=3)
    local = generate(cfg, workers=2)
    dask = fanout.executor_from_spec("local:2")
    try:
        fanout.use(dask)
        lines = []
        remote = fanout.map_jobs(_square, list(range(5)), log=lines.append)
        assert remote == [j * j for j in range(5)] and lines
        on_dask = generate(cfg, workers=2)
    finally:
        fanout.use(None)
        dask.close()
    assert arrays_sha256({k: np.asarray(v) for k, v in local.items()}) == \
        arrays_sha256({k: np.asarray(v) for k, v in on_dask.items()})


def test_cli_refuses_a_bad_scheduler_with_exit_2(capsys):
    import verify
    assert verify.main(["--check", "--scheduler", "local:0"]) == 2
    assert "--scheduler 'local:0'" in capsys.readouterr().err
