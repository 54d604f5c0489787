"""The carrier benchmark still runs (no timing is asserted: speed targets live in
benchmarks/, reported as ratios measured in one run)."""
import sys
from pathlib import Path

BENCH = Path(__file__).resolve().parent.parent / "benchmarks"


def test_bench_carrier_runs_on_a_small_carrier(monkeypatch):
    monkeypatch.syspath_prepend(str(BENCH))
    import bench_carrier
    r = bench_carrier.bench(2000, repeat=1)
    assert r["P"] == 2000 and r["stats"].candidates > 0
    assert min(r["knn"], r["sorted_knn"], r["build"]) > 0
    assert set(r["stages"]) >= {"knn", "filter", "dijkstra", "total"}
    sys.modules.pop("bench_carrier", None)
