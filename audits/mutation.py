r"""Fault injection: can the checks catch a wrong algorithm?

    python -m audits.mutation                     # the whole catalogue (a benchmark-like job)
    python -m audits.mutation --quick             # one or two faults per module
    python -m audits.mutation --gate 0.9          # exit 1 when the kill rate is below 0.9
    python -m audits.mutation --list              # the catalogue and whether each fault applies
    python -m audits.mutation --only M03 --json out.json --md out.md -j 2

Each fault of :data:`CATALOGUE` is one *semantic* change to ``topogates`` (the elder rule
reversed, σ = 1 instead of 1/2, single-source Dijkstra, ...), written as an exact string
replacement that must match **exactly once** in the current file; a fault whose pattern
no longer matches (or matches twice) is reported ``stale``, never silently skipped.

How one fault is run
--------------------
1. The repository is copied to a fresh temporary directory (``.git``, ``.cache``,
   bytecode and tool caches excluded; ``../shared`` is linked beside the copy). The
   working tree is never written to.
2. The replacement is applied to the copy.
3. A worker process (``python -c "import audits.mutation as m; m._worker_main(spec)"``,
   ``cwd`` and ``PYTHONPATH`` = the copy, so the copy's packages shadow the editable
   install -- checked in the baseline) runs the fault's *killers*: the registered claims
   whose code paths or theorem module depend on the mutated module
   (claims whose code paths name the mutated module first, then by baseline time;
   ``run_claim`` in quick mode, fresh data cache), then the test files that import it
   (in-process ``pytest.main`` with a derandomized hypothesis profile), stopping at the
   first detection. "Depend" is the transitive closure of the ``topogates`` import graph
   (:func:`dependents`), read with :mod:`ast`.
4. The worker is killed (its process group) after the timeout.

Classification against a baseline run of the *unmutated* copy with every killer:
``killed`` -- some claim's verdict differs from its baseline verdict (PASS → FAIL,
REFUTED → FAIL, ...) or some test that passed in the baseline fails (a crash of the
worker counts as killed); ``timeout``; ``survived``; ``stale``; ``equivalent`` -- a
survivor allow-listed in :data:`EQUIVALENT` with the reason it cannot change behaviour
(an allow-listed fault that is killed is reported, so the list cannot hide a bug).
Killers that FAIL in the baseline, or take longer than ``--max-claim-seconds``, are not
used (and listed).

Kill rate = (killed + timeout) / (killed + timeout + survived), with a Wilson score 95 %
interval (``scipy.stats.binomtest(...).proportion_ci(method="wilson")``).

The CI gate (``--quick``) uses fewer killers: the derived claims and each fault's named
``tests`` only, not every test file importing the module (those re-run most of the suite
in the baseline: about 5 minutes). Fewer killers can only lower the kill rate, so the
gate stays conservative; the full catalogue keeps the derived tests.
"""
from __future__ import annotations

import argparse
import ast
import concurrent.futures as cf
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Sequence

from theorems.claims import REPO_ROOT

__all__ = ["Mutant", "CATALOGUE", "EQUIVALENT", "QUICK", "MutantResult", "RunReport",
           "apply_mutant", "check_patterns", "dependents", "killers_for", "copy_repo",
           "run_mutants", "wilson_interval", "render_markdown", "SUMMARY_PATH", "save_summary", "main"]

#: where every run saves its JSON summary (with date and commit); the report
#: (``verify.py --report``, audits/report.py) embeds the most recent one
SUMMARY_PATH = REPO_ROOT / ".cache" / "mutation" / "latest.json"


# =========================================================================== catalogue

@dataclass(frozen=True)
class Mutant:
    """One semantic fault: replace ``pattern`` (exactly once) by ``replacement`` in ``file``.

    claims / tests: killers added to the derived ones (``derive=False``: only these)
    """
    id: str
    file: str
    pattern: str
    replacement: str
    description: str
    claims: tuple[str, ...] = ()
    tests: tuple[str, ...] = ()
    derive: bool = True


M = Mutant
CATALOGUE: tuple[Mutant, ...] = (
    # ---------------------------------------------------------------- metric.py
    M("M01", "topogates/metric.py", "net += np.abs(a[-1] - a[0])", "net += (a[-1] - a[0])",
      "rectitude: signed net displacement (no |·|): η can be negative"),
    M("M02", "topogates/metric.py", "tv += np.abs(np.diff(a, axis=0)).sum(axis=0)",
      "tv += np.diff(a, axis=0).sum(axis=0)",
      "rectitude: total variation without |·| (= net displacement)"),
    M("M03", "topogates/metric.py", "def transport_weights(eta: np.ndarray, sigma: float = 0.5)",
      "def transport_weights(eta: np.ndarray, sigma: float = 1.0)",
      "softening exponent σ = 1 instead of 1/2"),
    M("M04", "topogates/metric.py",
      "diff = (xa - ya) * w",
      "diff = (xa - ya)",
      "d_η ignores the transport weights (plain Euclidean)"),
    M("M05", "topogates/metric.py", 'return m * np.sqrt(np.einsum("...d,...d->...", q, q))',
      'return m * m * np.einsum("...d,...d->...", q, q)',
      "d_η squared (no square root: the triangle inequality breaks)"),
    M("M06", "topogates/metric.py", 'return m * np.sqrt(np.einsum("...d,...d->...", q, q))',
      "return m * np.abs(q).sum(axis=-1)", "d_η as a weighted L1 norm instead of L2"),
    M("M07", "topogates/metric.py",
      "eta = np.where(tv > ETA_EPS, net / np.maximum(tv, ETA_EPS), 0.0)",
      "eta = np.where(tv > ETA_EPS, net / np.maximum(tv, ETA_EPS), 1.0)",
      "a frozen (zero-variation) dimension gets η = 1 instead of 0"),
    M("M08", "topogates/metric.py", "ETA_EPS = 1e-12", "ETA_EPS = 1e-13",
      "ε guard of the frozen-dimension test 1e-12 → 1e-13"),
    # ---------------------------------------------------------------- carrier.py
    M("C01", "topogates/carrier.py",
      "dist, pred, _ = dijkstra(graph, directed=True, indices=goal, min_only=True,",
      "dist, pred, _ = dijkstra(graph, directed=True, indices=goal[:1], min_only=True,",
      "single-source Dijkstra from the first goal node instead of multi-source"),
    M("C02", "topogates/carrier.py", "    parent[goal] = -1\n", "    pass\n",
      "goal nodes' parent pointers not reset to -1"),
    M("C03", "topogates/carrier.py", "j = idx[:, 1:].reshape(-1).astype(np.int64)",
      "j = idx[:, :-1].reshape(-1).astype(np.int64)",
      "kNN candidates include the node itself (k−1 neighbours + a self-loop)"),
    M("C04", "topogates/carrier.py",
      "graph = sp.coo_matrix((np.concatenate([w, w]), (np.concatenate([a, b]), np.concatenate([b, a]))),",
      "graph = sp.coo_matrix((w, (a, b)),",
      "the graph is not symmetrised (directed kNN edges)"),
    M("C05", "topogates/carrier.py", "    keep = mid_ok & xy_ok\n", "    keep = ~mid_ok | ~xy_ok\n",
      "dual filter keeps exactly the edges it should delete (ratio test inverted)"),
    M("C06", "topogates/carrier.py", "okj[todo] = rz <= th", "okj[todo] = rz >= th",
      "queried probes: ratio test R_k(z) ≤ c·d_end inverted"),
    M("C07", "topogates/carrier.py", "thr = ratio * 0.5 * (rk[a] + rk[b])", "thr = ratio * np.maximum(rk[a], rk[b])",
      "d_end = max of the endpoint radii instead of their mean"),
    M("C08", "topogates/carrier.py", "XY_PROBES = (0.25, 0.5, 0.75)", "XY_PROBES = (0.5,)",
      "one xy probe (the midpoint) instead of three"),
    M("C09", "topogates/carrier.py", "np.minimum(u, blk + g * np.hypot(pp + 1, q + 1), out=u)",
      "np.minimum(u, blk + g * np.hypot(pp, q), out=u)",
      "cell certificate: the cell-to-sample distance bound one cell too short -- unsound"),
    M("C10", "topogates/carrier.py",
      "rk, rk1 = knn_dist[:, k], knn_dist[:, k - 1]",
      "rk, rk1 = knn_dist[:, k], knn_dist[:, k - 2]",
      "triangle-inequality certificate with R_{k−2}: unsound"),
    M("C11", "topogates/carrier.py", "    coords = states * weights\n", "    coords = states.copy()\n",
      "kNN graph built in raw coordinates instead of d_η"),
    M("C12", "topogates/carrier.py", "order = np.lexsort((np.arange(coords.shape[0]), ~terminal))",
      "order = np.lexsort((np.arange(coords.shape[0]), terminal))",
      "quotient merge: a non-terminal state wins over a terminal one"),
    M("C13", "topogates/carrier.py", "sel = np.sort(np.concatenate([term_idx, pick]))",
      "sel = np.sort(rng.choice(n_total, size=max_nodes, replace=False))",
      "subsample drops the guarantee that terminal states are kept"),
    M("C14", "topogates/carrier.py", "terminal[np.cumsum(lengths) - 1] = True",
      "terminal[np.cumsum(lengths) - lengths] = True",
      "goal set = the first state of every trajectory instead of the last"),
    M("C15", "topogates/carrier.py", "if unreachable.any() and not allow_disconnected:",
      "if unreachable.any() and allow_disconnected:",
      "disconnected carrier: the error / +inf behaviour inverted"),
    M("C16", "topogates/carrier.py", "knn_radius=knn_dist[:, k].copy()", "knn_radius=knn_dist[:, k - 1].copy()",
      "stored R_k off by one (R_{k−1})"),
    # ---------------------------------------------------------------- persistence.py
    M("P01", "topogates/persistence.py", "if rank_of[br] < rank_of[bk]:", "if rank_of[br] > rank_of[bk]:",
      "elder rule reversed: the older component dies"),
    M("P02", "topogates/persistence.py", "                if d > b:\n", "                if d >= b:\n",
      "zero-persistence pairs reported as bars"),
    M("P03", "topogates/persistence.py", "gmax = int(np.argmax(v))                    # first occurrence of the maximum",
      "gmax = int(np.argmin(v))", "essential bar dies at the curve minimum (sea-level convention broken)"),
    M("P04", "topogates/persistence.py", "return np.asarray(lifetimes, dtype=np.float64) >= self.tau",
      "return np.asarray(lifetimes, dtype=np.float64) > self.tau",
      "Knee.survivors: exclusive pers > τ instead of inclusive ≥", tests=("tests/test_persistence.py",)),
    M("P05", "topogates/persistence.py", 'side, t = "below", i_star + 1', 'side, t = "below", i_star',
      "kneedle τ at the lower edge of the gap (largest sub-threshold) instead of the upper"),
    M("P06", "topogates/persistence.py", "i_star = int(np.flatnonzero(ad >= ad.max() - KNEE_ATOL)[0])",
      "i_star = int(np.argmin(ad))", "kneedle picks the point nearest to the chord"),
    M("P07", "topogates/persistence.py", "left = cols(v, lambda w, x: w <= x)", "left = cols(v, lambda w, x: w < x)",
      "prominence: ties on the left no longer count as deeper (tie-break differs from the elder rule)"),
    M("P08", "topogates/persistence.py", "            parent[x] = parent[parent[x]]       # path halving\n", "",
      "union-find without path halving"),
    # ---------------------------------------------------------------- shells.py, ellipsoid.py
    M("S01", "topogates/shells.py", 'idx = np.searchsorted(e, r, side="right") - 1',
      'idx = np.searchsorted(e, r, side="left") - 1', "shell binning off by one on bin edges"),
    M("S02", "topogates/shells.py", "detr[mask] = f[mask] - trend[mask]", "detr[mask] = trend[mask] - f[mask]",
      "sign flip in detrending (valleys become peaks)"),
    M("S03", "topogates/shells.py",
      "W = np.where(np.abs(off) <= R, np.exp(-0.5 * (off / sigma) ** 2), 0.0) * mk[None, :]",
      "W = np.where(np.abs(off) <= R, np.exp(-(off / sigma) ** 2), 0.0) * mk[None, :]",
      "detrending kernel width σ/√2 instead of σ"),
    M("S04", "topogates/shells.py", "        if c < min_pts:\n", "        if c <= min_pts:\n",
      "shells with exactly min_pts points dropped"),
    M("S05", "topogates/shells.py",
      "return 0.5 * (d * math.log(2 * math.pi * math.e) + _clipped_cov_logdet(p, ddof=1))",
      "return d * math.log(2 * math.pi * math.e) + _clipped_cov_logdet(p, ddof=1)",
      "Gaussian entropy without the factor 1/2"),
    M("S06", "topogates/shells.py", "return math.log(p.shape[0]) if log else float(p.shape[0])",
      "return math.log(p.shape[0] + 1) if log else float(p.shape[0] + 1)",
      "cardinality measure n + 1 instead of n"),
    M("S07", "topogates/ellipsoid.py", "    logvol = log_unit_ball_volume(d) + 0.5 * logdet_shape\n",
      "    logvol = log_unit_ball_volume(d) + logdet_shape\n",
      "MVEE log-volume uses log det instead of ½ log det"),
    M("S08", "topogates/ellipsoid.py", "    Sz = k * ((dz.T * u) @ dz)  # shape matrix in whitened coordinates (k x k)\n",
      "    Sz = (k + 1) * ((dz.T * u) @ dz)  # shape matrix in whitened coordinates (k x k)\n",
      "MVEE shape matrix scaled by k + 1 instead of k"),
    M("J01", "topogates/compiled.py", "    return LOG_BALL[d] + 0.5 * ls, STATUS_OK\n",
      "    return LOG_BALL[d] + ls, STATUS_OK\n",
      "compiled MVEE log-volume uses log det instead of ½ log det", tests=("tests/test_compiled.py",)),
    # ---------------------------------------------------------------- gates.py
    M("G01", "topogates/gates.py", "survivors = [b for b in candidates if b.persistence >= tau]",
      "survivors = [b for b in candidates if b.persistence > tau]",
      "exclusive survival pers > τ instead of inclusive (the elbow-tied survivor is lost)",
      tests=("tests/test_gates.py",)),
    M("G02", "topogates/gates.py", "goal_bins = set(measured[:zones.goal_bins].tolist())",
      "goal_bins = set(measured[:zones.goal_bins + 1].tolist())",
      "goal trivial zone one shell too wide"),
    M("G03", "topogates/gates.py", "for b in sorted(survivors, key=lambda b: edges[b.birth_index]):",
      "for b in sorted(survivors, key=lambda b: -b.persistence):",
      "gates ordered by persistence instead of by r"),
    M("G04", "topogates/gates.py", 'curve = detrended if domain == "log" else np.exp(detrended)',
      'curve = np.exp(detrended) if domain == "log" else detrended',
      "log / linear domain swapped"),
    M("G05", "topogates/gates.py", "nodes=nodes, marginal=tied[id(b)]))",
      "nodes=nodes, marginal=not tied[id(b)]))", "marginal flag set on the load-bearing gates"),
    # ---------------------------------------------------------------- embedding.py
    M("E01", "topogates/embedding.py", "return torch.linalg.vector_norm(z, dim=-1)", "return (z * z).sum(-1)",
      "latent potential ‖z‖² instead of ‖z‖ (gradient norm ≠ 1)"),
    M("E02", "topogates/embedding.py",
      "d = torch.linalg.vector_norm(psi_x[edge_u] - psi_x[edge_v], dim=-1)",
      "d = ((psi_x[edge_u] - psi_x[edge_v]) ** 2).sum(-1)",
      "isometry loss on squared distances"),
    M("E03", "topogates/embedding.py", "def rectification_loss(psi_x, radial, edge_u, edge_v, edge_w, lam: float = 1.0):",
      "def rectification_loss(psi_x, radial, edge_u, edge_v, edge_w, lam: float = 0.5):",
      "λ = 1/2 instead of 1 (def:embedding: equal weighting)"),
)

#: Survivors that cannot change observable behaviour, with the reason (reviewed by hand).
EQUIVALENT: dict[str, str] = {
    "C02": "scipy's dijkstra(min_only=True) already returns predecessor -9999 at every source, "
           "mapped to -1 on the line before, so resetting parent[goal] is redundant",
    "P08": "path halving only shortens find() paths; the roots, hence every bar, are unchanged",
    "S08": "_finalize rescales the shape matrix so the farthest point lies on the boundary: "
           "a constant factor on Sz cancels exactly (up to rounding)",
    "M08": "every frozen dimension the code sees has total variation exactly 0, so moving the "
           "guard from 1e-12 to 1e-13 changes no η on any input the checks or the paper use",
}

#: the --quick subset (the CI gate): one or two faults per module, cheap to kill, none of them
#: on the equivalent allow-list (an equivalent fault runs every killer to the end: minutes)
QUICK: tuple[str, ...] = ("M03", "M05", "C01", "C05", "C06", "P01", "P04", "S02", "G01", "E01")


def apply_allow_list(r, equivalent: Mapping[str, str]):
    """Status of an allow-listed (equivalent) fault: 'survived' -> 'equivalent' with its
    reason; a timeout is not a detection (a slower equivalent, e.g. no path halving), so it
    is 'equivalent' too, never a kill; a real detection keeps its status with a note that
    the allow-list entry is wrong."""
    if r.id not in equivalent:
        return r
    if r.status == "survived":
        r.status, r.note = "equivalent", equivalent[r.id]
    elif r.status == "timeout":
        r.status, r.note = "equivalent", f"{equivalent[r.id]} (timed out: slower, not detected)"
    else:
        r.note = "allow-listed as equivalent but detected: remove it from EQUIVALENT"
    return r


# =========================================================================== patterns

def _pattern_count(root: Path, m: Mutant) -> int:
    f = Path(root) / m.file
    if not f.is_file():
        return 0
    return f.read_text(encoding="utf-8").count(m.pattern)


def check_patterns(mutants: Iterable[Mutant] = CATALOGUE, root: Path = REPO_ROOT) -> dict[str, int]:
    """How often each fault's pattern occurs in the current tree (1 = applicable)."""
    return {m.id: _pattern_count(root, m) for m in mutants}


def apply_mutant(root: Path, m: Mutant) -> None:
    """Apply ``m`` to the tree at ``root`` (a COPY); ValueError unless the pattern occurs
    exactly once."""
    root = Path(root).resolve()
    if root == REPO_ROOT.resolve():
        raise ValueError("root: refusing to mutate the working tree; apply faults to a copy")
    f = root / m.file
    text = f.read_text(encoding="utf-8")
    n = text.count(m.pattern)
    if n != 1:
        raise ValueError(f"{m.id}: pattern occurs {n} times in {m.file} (must be exactly once)")
    f.write_text(text.replace(m.pattern, m.replacement, 1), encoding="utf-8")


_IGNORE = (".git", ".cache", "__pycache__", ".pytest_cache", ".hypothesis", "*.egg-info", ".venv",
           "report", "mutation-report", "*.pyc")


def copy_repo(dst_parent: Path, root: Path = REPO_ROOT) -> Path:
    """Copy the repository to ``dst_parent/main`` (caches excluded) and link ``../shared``."""
    dst = Path(dst_parent) / "main"
    shutil.copytree(root, dst, ignore=shutil.ignore_patterns(*_IGNORE), symlinks=True)
    shared = Path(root).parent / "shared"
    if shared.is_dir():
        os.symlink(shared, Path(dst_parent) / "shared", target_is_directory=True)
    return dst


# =========================================================================== killers

def _module_of(path: Path, root: Path) -> str:
    rel = path.relative_to(root).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _imports(path: Path, pkg_modules: set[str], init_names: Mapping[str, str]) -> set[str]:
    """topogates modules imported by the file at ``path`` (names imported from the
    ``topogates`` package resolve to the module that defines them)."""
    try:
        tree = ast.parse(path.read_text(encoding="utf-8"))
    except (SyntaxError, OSError):
        return set()
    out: set[str] = set()
    for n in ast.walk(tree):
        if isinstance(n, ast.Import):
            for a in n.names:
                if a.name in pkg_modules:
                    out.add(a.name)
        elif isinstance(n, ast.ImportFrom) and n.module and n.level == 0:
            if n.module == "topogates":
                for a in n.names:
                    sub = f"topogates.{a.name}"
                    if sub in pkg_modules:
                        out.add(sub)
                    elif a.name in init_names:
                        out.add(init_names[a.name])
                    else:
                        out.add("topogates")
            elif n.module in pkg_modules:
                out.add(n.module)
        elif isinstance(n, ast.Call) and n.args and isinstance(n.args[0], ast.Constant) and \
                getattr(n.func, "attr", getattr(n.func, "id", None)) == "import_module" and \
                n.args[0].value in pkg_modules:
            out.add(n.args[0].value)          # importlib.import_module("topogates.x")
    return out


def _package_graph(root: Path) -> tuple[dict[str, set[str]], dict[str, str]]:
    pkg = root / "topogates"
    files = sorted(pkg.rglob("*.py"))
    mods = {_module_of(f, root) for f in files}
    init_names: dict[str, str] = {}
    init = pkg / "__init__.py"
    if init.is_file():
        for n in ast.parse(init.read_text(encoding="utf-8")).body:
            if isinstance(n, ast.ImportFrom) and n.module in mods:
                for a in n.names:
                    init_names[a.asname or a.name] = n.module
    graph = {_module_of(f, root): _imports(f, mods, init_names) for f in files}
    return graph, init_names


def dependents(module: str, root: Path = REPO_ROOT) -> set[str]:
    """``module`` and every topogates module that imports it, transitively."""
    graph, _ = _package_graph(root)
    out = {module}
    changed = True
    while changed:
        changed = False
        for m, deps in graph.items():
            if m not in out and deps & out:
                out.add(m)
                changed = True
    return out


def killers_for(m: Mutant, registry, root: Path = REPO_ROOT, *,
                derive_tests: bool = True) -> tuple[list[str], list[str]]:
    """(claim IDs, test files) that exercise the mutated module (see module docstring).
    ``derive_tests=False`` (the ``--quick`` CI gate): the derived claims and only the
    fault's own ``tests``, not every test file that imports the module."""
    if not m.derive:
        return list(m.claims), list(m.tests)
    module = _module_of(root / m.file, root)
    deps = dependents(module, root)
    graph, init_names = _package_graph(root)
    mods = set(graph)
    claims = []
    theorem_imports: dict[str, set[str]] = {}
    for c in registry:
        mod = getattr(c.func, "__module__", "")
        if mod not in theorem_imports:
            f = root / (mod.replace(".", "/") + ".py")
            theorem_imports[mod] = _imports(f, mods, init_names) if f.is_file() else set()
        code_mods = set()
        for p in c.code:
            parts = p.split(".")
            for i in range(len(parts), 0, -1):
                if ".".join(parts[:i]) in mods:
                    code_mods.add(".".join(parts[:i]))
                    break
        if (code_mods | theorem_imports[mod]) & deps:
            claims.append(c.id)
    tests = []
    for f in sorted((root / "tests").glob("test_*.py")) if derive_tests else ():
        if f.name == "test_audits.py":
            continue            # runs mutations itself
        if _imports(f, mods, init_names) & (deps | {"topogates"}):
            tests.append(f"tests/{f.name}")
    return sorted(set(claims) | set(m.claims)), sorted(set(tests) | set(m.tests))


# =========================================================================== worker

class _Recorder:
    def __init__(self):
        self.outcomes: dict[str, str] = {}
        self.durations: dict[str, float] = {}

    def pytest_runtest_logreport(self, report):  # pytest hook
        self.durations[report.nodeid] = self.durations.get(report.nodeid, 0.0) + report.duration
        if report.failed:
            self.outcomes[report.nodeid] = "failed"
        elif report.when == "call" or (report.skipped and report.nodeid not in self.outcomes):
            self.outcomes.setdefault(report.nodeid, report.outcome)


class _ClaimTimeout(BaseException):
    """Raised by the per-claim alarm; a BaseException so run_claim does not catch it."""


def _worker_main(spec_path: str) -> None:
    """Run inside the copy: claims then tests, results to spec['out'] (JSON).

    Each claim runs under an alarm (``spec['claim_timeout']`` seconds); a claim that
    exceeds it gets the verdict ``TIMEOUT``."""
    spec = json.loads(Path(spec_path).read_text(encoding="utf-8"))
    out_path = Path(spec["out"])
    res: dict[str, Any] = {"claims": {}, "claim_seconds": {}, "tests": {}, "test_seconds": {},
                           "killed_by": None}

    def dump():
        out_path.write_text(json.dumps(res), encoding="utf-8")

    from hypothesis import settings
    settings.register_profile("mutation", derandomize=True, max_examples=30, deadline=None,
                              database=None, print_blob=False)
    os.environ["HYPOTHESIS_PROFILE"] = "mutation"
    import topogates
    res["topogates_file"] = topogates.__file__
    import theorems
    from theorems.claims import Context, run_claim
    reg = theorems.load_claims()
    ctx = Context(seed=0, mode="quick", profile="dev", quiet=True, cache_dir=Path(spec["cache"]),
                  registry_dir=Path.cwd() / "registries")
    base = spec.get("baseline_claims") or {}
    limits = spec.get("claim_timeout") or {}

    def on_alarm(signum, frame):
        raise _ClaimTimeout()

    signal.signal(signal.SIGALRM, on_alarm)
    dump()
    for cid in spec["claims"]:
        t0 = time.perf_counter()
        signal.setitimer(signal.ITIMER_REAL, float(limits.get(cid, spec.get("default_claim_timeout", 600))))
        try:
            verdict = run_claim(reg[cid], ctx).verdict.value
        except _ClaimTimeout:
            verdict = "TIMEOUT"
        finally:
            signal.setitimer(signal.ITIMER_REAL, 0)
        res["claims"][cid] = verdict
        res["claim_seconds"][cid] = time.perf_counter() - t0
        dump()
        if verdict == "TIMEOUT" and not spec["stop_early"]:
            os._exit(3)     # an interrupted check may leave the process unusable: restart
        if spec["stop_early"] and cid in base and verdict != base[cid]:
            res["killed_by"] = f"claim {cid}: {base[cid]} -> {verdict}"
            dump()
            return
    if spec["tests"]:
        import contextlib
        import io

        import pytest
        rec = _Recorder()
        args = [*spec["tests"], "-q", "-p", "no:cacheprovider", "-o", "addopts=", "--no-header",
                "-W", "ignore::DeprecationWarning"]
        if spec["stop_early"]:
            args.append("-x")
        for d in spec.get("deselect", []):
            args += ["--deselect", d]
        with contextlib.redirect_stdout(io.StringIO()):
            pytest.main(args, plugins=[rec])
        res["tests"] = rec.outcomes
        res["test_seconds"] = rec.durations
    dump()


# =========================================================================== runner

@dataclass
class MutantResult:
    id: str
    file: str
    description: str
    status: str                       # killed / survived / timeout / stale / equivalent
    killed_by: str | None = None
    seconds: float = 0.0
    claims: list[str] = field(default_factory=list)
    tests: list[str] = field(default_factory=list)
    note: str = ""


@dataclass
class RunReport:
    results: list[MutantResult]
    baseline: dict
    wall_seconds: float
    unusable_killers: dict
    jobs: int
    timeout: float

    def counts(self) -> dict[str, int]:
        out = {k: 0 for k in ("killed", "timeout", "survived", "equivalent", "stale")}
        for r in self.results:
            out[r.status] += 1
        return out

    def kill_rate(self) -> tuple[float, tuple[float, float], int]:
        c = self.counts()
        n = c["killed"] + c["timeout"] + c["survived"]
        k = c["killed"] + c["timeout"]
        if n == 0:
            return float("nan"), (float("nan"), float("nan")), 0
        return k / n, wilson_interval(k, n), n

    def to_json(self) -> dict:
        rate, (lo, hi), n = self.kill_rate()
        return {"format": "topogates-mutation/1", "counts": self.counts(),
                "kill_rate": rate, "wilson95": [lo, hi], "n_scored": n,
                "wall_seconds": round(self.wall_seconds, 1), "jobs": self.jobs,
                "timeout_seconds": self.timeout, "unusable_killers": self.unusable_killers,
                "baseline": {k: v for k, v in self.baseline.items() if k != "tests"} |
                            {"tests_passed": sum(v == "passed" for v in self.baseline.get("tests", {}).values())},
                "results": [asdict(r) for r in self.results]}


def wilson_interval(k: int, n: int, level: float = 0.95) -> tuple[float, float]:
    """Wilson score interval for k successes in n trials (:func:`theorems.stats.wilson_ci`,
    ``scipy.stats.binomtest(k, n).proportion_ci(method="wilson")``)."""
    from theorems.stats import wilson_ci
    return wilson_ci(k, n, level)


#: threads per worker (BLAS / OpenMP / torch / cKDTree), set by run_mutants from --jobs so
#: that parallel workers do not oversubscribe the cores; the baseline uses the same value
_THREADS = {"n": 1}


def _run_worker(copy: Path, spec: dict, timeout: float) -> tuple[dict | None, bool, float, str]:
    """(results, timed_out, seconds, stderr tail)."""
    spec_path = copy.parent / "spec.json"
    spec = dict(spec, out=str(copy.parent / "out.json"), cache=str(copy.parent / "cache"))
    spec_path.write_text(json.dumps(spec), encoding="utf-8")
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "HYPOTHESIS_PROFILE")}
    env.update(PYTHONPATH=str(copy), PYTHONDONTWRITEBYTECODE="1", HYPOTHESIS_PROFILE="mutation")
    n = str(_THREADS["n"])
    env.update(OMP_NUM_THREADS=n, OPENBLAS_NUM_THREADS=n, MKL_NUM_THREADS=n, NUMEXPR_NUM_THREADS=n)
    code = f"import audits.mutation as m; m._worker_main({str(spec_path)!r})"
    t0 = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-c", code], cwd=copy, env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, start_new_session=True)
    timed_out = False
    try:
        _, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        timed_out = True
        try:
            os.killpg(proc.pid, signal.SIGKILL)   # the worker's own process group only
        except ProcessLookupError:
            pass
        _, err = proc.communicate()
    secs = time.perf_counter() - t0
    out = copy.parent / "out.json"
    res = json.loads(out.read_text(encoding="utf-8")) if out.is_file() else None
    if res is not None:
        res["returncode"] = proc.returncode
    return res, timed_out, secs, (err or b"").decode("utf-8", "replace")[-2000:]


def _run_resuming(copy: Path, spec: dict, timeout: float, attempts: int = 20) -> tuple[dict, str]:
    """Run ``spec``'s claims to completion, restarting the worker after a per-claim
    TIMEOUT or a crash (the claim it was running is recorded as TIMEOUT / CRASH)."""
    total = {"claims": {}, "claim_seconds": {}, "tests": {}, "test_seconds": {}}
    todo = list(spec["claims"])
    errors = []
    tests = list(spec["tests"])
    for _ in range(attempts):
        res, to, secs, err = _run_worker(copy, dict(spec, claims=todo, tests=tests), timeout)
        if res is None or to:
            raise RuntimeError(f"mutation baseline worker did not complete (timeout={to}): {err}")
        total["topogates_file"] = res.get("topogates_file")
        for k in ("claims", "claim_seconds", "tests", "test_seconds"):
            total[k].update(res.get(k, {}))
        todo = [c for c in todo if c not in total["claims"]]
        if tests and res.get("returncode") == 0:
            tests = []
        if res.get("returncode") not in (0, 3):
            errors.append(err.strip().splitlines()[-1] if err.strip() else f"exit {res.get('returncode')}")
            if todo:                                    # the claim that crashed the worker
                total["claims"][todo[0]] = "CRASH"
                todo = todo[1:]
            else:                                       # crashed in the tests: keep what ran
                tests = []
        if not todo and not tests:
            break
        (copy.parent / "out.json").unlink(missing_ok=True)
    return total, "; ".join(errors)


def _classify(m: Mutant, res: dict | None, timed_out: bool, base: dict, err: str) -> tuple[str, str | None]:
    if timed_out:
        return "timeout", None
    if res is None:
        return "killed", f"worker crashed: {err.strip().splitlines()[-1] if err.strip() else 'no output'}"
    if res.get("killed_by"):
        return ("timeout" if res["killed_by"].endswith("-> TIMEOUT") else "killed"), res["killed_by"]
    for cid, v in res["claims"].items():
        if cid in base["claims"] and v != base["claims"][cid]:
            return "killed", f"claim {cid}: {base['claims'][cid]} -> {v}"
    for node, v in res["tests"].items():
        if v == "failed" and base["tests"].get(node) == "passed":
            return "killed", f"test {node}"
    if res.get("returncode", 0) not in (0, None) and not res["tests"] and not res["claims"]:
        return "killed", f"worker exited {res['returncode']}"
    return "survived", None


def run_mutants(mutants: Sequence[Mutant] = CATALOGUE, *, jobs: int = 2, timeout: float | None = None,
                max_claim_seconds: float = 30.0, max_test_seconds: float = 30.0, root: Path = REPO_ROOT,
                registry=None, equivalent: Mapping[str, str] = EQUIVALENT,
                log: Callable[[str], None] | None = None, derive_tests: bool = True) -> RunReport:
    """Run every fault of ``mutants`` (see the module docstring). ``timeout`` None: twice
    the baseline time of the killers plus 60 s. ``derive_tests``: see :func:`killers_for`."""
    log = log or (lambda s: print(s, file=sys.stderr, flush=True))
    t_start = time.perf_counter()
    _THREADS["n"] = max(1, (os.cpu_count() or 1) // max(1, jobs))
    if registry is None:
        import theorems
        registry = theorems.load_claims()
    counts = check_patterns(mutants, root)
    results: dict[str, MutantResult] = {}
    live = []
    plan: dict[str, tuple[list[str], list[str]]] = {}
    for m in mutants:
        if counts[m.id] != 1:
            results[m.id] = MutantResult(m.id, m.file, m.description, "stale",
                                         note=f"pattern occurs {counts[m.id]} times in {m.file}")
            continue
        live.append(m)
        plan[m.id] = killers_for(m, registry, root, derive_tests=derive_tests)
    all_claims = sorted({c for cs, _ in plan.values() for c in cs})
    all_tests = sorted({t for _, ts in plan.values() for t in ts})
    # ---- baseline: the unmutated copy, every killer (split over the workers)
    log(f"mutation: baseline ({len(all_claims)} claims, {len(all_tests)} test files, {jobs} workers) ...")
    n_claim_chunks = max(1, jobs - 1) if all_tests and jobs > 1 else max(1, jobs)
    chunks = [{"claims": all_claims[i::n_claim_chunks], "tests": [], "stop_early": False, "deselect": [],
               "default_claim_timeout": max_claim_seconds} for i in range(n_claim_chunks)]
    if jobs > 1:
        chunks.append({"claims": [], "tests": all_tests, "stop_early": False, "deselect": []})
    else:
        chunks[0]["tests"] = all_tests

    def run_base(spec):
        with tempfile.TemporaryDirectory(prefix="topogates-mut-base-") as td:
            copy = copy_repo(Path(td), root)
            res, errs = _run_resuming(copy, spec, timeout=max(1800.0, 4 * (timeout or 0)))
            if not str(res.get("topogates_file", "")).startswith(str(copy)):
                raise RuntimeError(f"mutation baseline imported topogates from {res.get('topogates_file')} "
                                   f"instead of the copy {copy}: the copy does not shadow the install")
            return res, errs

    t0 = time.perf_counter()
    base = {"claims": {}, "claim_seconds": {}, "tests": {}, "test_seconds": {}}
    base_errors = []
    with cf.ThreadPoolExecutor(max_workers=len(chunks)) as pool:
        for res, errs in pool.map(run_base, [c for c in chunks if c["claims"] or c["tests"]]):
            for k in base:
                base[k].update(res.get(k, {}))
            if errs:
                base_errors.append(errs)
    base["errors"] = base_errors
    secs = time.perf_counter() - t0
    base["seconds"] = secs
    log(f"mutation: baseline done in {secs:.1f}s")
    unusable = {}
    for cid in all_claims:
        v, s = base["claims"].get(cid), base["claim_seconds"].get(cid, 0.0)
        if v in (None, "FAIL", "TIMEOUT", "CRASH"):
            unusable[cid] = f"baseline verdict {v}" + (f" (> {max_claim_seconds}s)" if v == "TIMEOUT" else "")
        elif s > max_claim_seconds:
            unusable[cid] = f"baseline {s:.1f}s > {max_claim_seconds}s"
    slow_tests = [n for n, s in base.get("test_seconds", {}).items() if s > max_test_seconds]
    bad_tests = [n for n, v in base.get("tests", {}).items() if v != "passed"]
    for n in slow_tests:
        unusable[n] = f"baseline {base['test_seconds'][n]:.1f}s > {max_test_seconds}s"
    for n in bad_tests:
        unusable[n] = f"baseline outcome {base['tests'][n]}"
    deselect = sorted(set(slow_tests) | set(bad_tests))

    def budget(cs: Sequence[str], ts: Sequence[str]) -> float:
        if timeout is not None:
            return timeout
        t = sum(base["claim_seconds"].get(c, 0.0) for c in cs)
        t += sum(d for n, d in base["test_seconds"].items()
                 if n not in deselect and any(n.startswith(f + "::") for f in ts))
        return 2.0 * t + 60.0

    def one(m: Mutant) -> MutantResult:
        cs, ts = plan[m.id]
        module = _module_of(root / m.file, root)

        def direct(cid):      # claims whose code paths name the mutated module run first
            c = registry.get(cid)
            return 0 if c is not None and any(p == module or p.startswith(module + ".") for p in c.code) else 1
        cs = sorted((c for c in cs if c not in unusable),
                    key=lambda c: (direct(c), base["claim_seconds"].get(c, 0.0)))
        r = MutantResult(m.id, m.file, m.description, "survived", claims=cs, tests=ts)
        if not cs and not ts:
            r.note = "no usable killer"
            return r
        with tempfile.TemporaryDirectory(prefix=f"topogates-mut-{m.id}-") as td:
            copy = copy_repo(Path(td), root)
            apply_mutant(copy, m)
            limits = {c: max(60.0, 5 * base["claim_seconds"].get(c, 0.0)) for c in cs}
            res, to, secs, err = _run_worker(copy, {"claims": cs, "tests": ts, "stop_early": True,
                                                    "deselect": deselect, "claim_timeout": limits,
                                                    "baseline_claims": base["claims"]}, budget(cs, ts))
        r.seconds = secs
        r.status, r.killed_by = _classify(m, res, to, base, err)
        return apply_allow_list(r, equivalent)

    with cf.ThreadPoolExecutor(max_workers=max(1, jobs)) as pool:
        futs = {pool.submit(one, m): m for m in live}
        for i, fut in enumerate(cf.as_completed(futs), 1):
            r = fut.result()
            results[r.id] = r
            log(f"[{i}/{len(live)}] {r.id} {r.status} {r.seconds:.1f}s {r.killed_by or r.note}")
    ordered = [results[m.id] for m in mutants]
    return RunReport(ordered, base, time.perf_counter() - t_start, unusable, jobs,
                     timeout if timeout is not None else float("nan"))


# =========================================================================== report

def render_markdown(rep: RunReport) -> str:
    c = rep.counts()
    rate, (lo, hi), n = rep.kill_rate()
    out = ["# Fault injection (mutation) report", "",
           f"{len(rep.results)} faults: killed {c['killed']}, timeout {c['timeout']}, survived {c['survived']}, "
           f"equivalent {c['equivalent']}, stale {c['stale']}.", "",
           f"Kill rate (killed + timeout) / (killed + timeout + survived) = **{rate:.3f}** "
           f"(n = {n}; Wilson 95 % [{lo:.3f}, {hi:.3f}]).", "",
           f"Wall time {rep.wall_seconds:.0f} s with {rep.jobs} worker(s) (baseline "
           f"{rep.baseline.get('seconds', 0):.0f} s; per-fault timeout "
           f"{'2 × the baseline time of its killers + 60 s' if rep.timeout != rep.timeout else f'{rep.timeout:.0f} s'}).", "",
           "| fault | file | fault injected | status | detected by | s | note |",
           "|---|---|---|---|---|---|---|"]
    for r in rep.results:
        out.append("| " + " | ".join(str(x).replace("|", "\\|") for x in (
            r.id, r.file, r.description, f"**{r.status}**", r.killed_by or "—", f"{r.seconds:.1f}",
            r.note or "—")) + " |")
    if rep.unusable_killers:
        out += ["", "Killers not used (failing or too slow in the baseline):", ""]
        out += [f"- `{k}`: {v}" for k, v in sorted(rep.unusable_killers.items())]
    return "\n".join(out) + "\n"


def save_summary(rep: RunReport, *, command: str, selection: str, gate: float | None = None,
                 path: Path | None = None) -> Path:
    """Write ``rep.to_json()`` plus a ``run`` block (UTC date, git commit / dirty, command,
    selection, gate) to ``path`` (default :data:`SUMMARY_PATH`) atomically (temp file +
    rename); returns the path."""
    import datetime
    from theorems.store import git_state
    commit, dirty = git_state()
    doc = dict(rep.to_json(), run={
        "date_utc": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "git_commit": commit, "git_dirty": dirty, "command": command, "selection": selection,
        "gate": gate})
    path = Path(SUMMARY_PATH if path is None else path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(doc, indent=1, ensure_ascii=False) + "\n", encoding="utf-8")
    os.replace(tmp, path)
    return path


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m audits.mutation", description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true", help=f"only {', '.join(QUICK)}")
    p.add_argument("--only", action="append", metavar="ID", help="run these faults (repeatable)")
    p.add_argument("--list", action="store_true", help="list the catalogue and pattern status")
    p.add_argument("-j", "--jobs", type=int, default=2, help="parallel workers (default 2)")
    p.add_argument("--timeout", type=float, help="per-fault timeout in s (default: 2 × baseline + 60)")
    p.add_argument("--max-claim-seconds", type=float, default=30.0,
                   help="do not use claims slower than this in the baseline")
    p.add_argument("--claims-and-named-tests", action="store_true",
                   help="killers: the derived claims and each fault's named tests only (implied by --quick)")
    p.add_argument("--gate", type=float, help="exit 1 when the kill rate is below this (e.g. 0.9)")
    p.add_argument("--json", type=Path, help="write the report as JSON")
    p.add_argument("--md", type=Path, help="write the report as Markdown (default: stdout)")
    p.add_argument("--no-save", action="store_true",
                   help="do not save the summary to .cache/mutation/latest.json (read by the report)")
    args = p.parse_args(argv)
    mutants = list(CATALOGUE)
    if args.list:
        counts = check_patterns(mutants)
        for m in mutants:
            state = "ok" if counts[m.id] == 1 else f"STALE ({counts[m.id]} matches)"
            eq = " [equivalent]" if m.id in EQUIVALENT else ""
            print(f"{m.id}  {m.file:<26} {state:<18} {m.description}{eq}")
        return 0
    if args.quick:
        mutants = [m for m in mutants if m.id in QUICK]
    if args.only:
        unknown = sorted(set(args.only) - {m.id for m in CATALOGUE})
        if unknown:
            print(f"--only: unknown fault IDs {unknown}", file=sys.stderr)
            return 2
        mutants = [m for m in CATALOGUE if m.id in args.only]
    try:
        rep = run_mutants(mutants, jobs=args.jobs, timeout=args.timeout,
                          max_claim_seconds=args.max_claim_seconds,
                          derive_tests=not (args.quick or args.claims_and_named_tests))
    except RuntimeError as exc:
        print(f"mutation: {exc}", file=sys.stderr)
        return 2
    if not args.no_save:
        import shlex
        selection = ("--only " + ",".join(args.only)) if args.only else ("--quick" if args.quick else "full catalogue")
        cmd = "python -m audits.mutation" + ("" if argv is None and not sys.argv[1:] else " ") + \
            shlex.join(list(sys.argv[1:] if argv is None else argv))
        saved = save_summary(rep, command=cmd.rstrip(), selection=selection, gate=args.gate)
        print(f"mutation: summary saved to {saved}", file=sys.stderr)
    md = render_markdown(rep)
    if args.md:
        args.md.parent.mkdir(parents=True, exist_ok=True)
        args.md.write_text(md, encoding="utf-8")
    else:
        sys.stdout.write(md)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(rep.to_json(), indent=1, ensure_ascii=False) + "\n", encoding="utf-8")
    rate, _, n = rep.kill_rate()
    if args.gate is not None and (n == 0 or rate < args.gate):
        print(f"mutation: kill rate {rate:.3f} < gate {args.gate}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
