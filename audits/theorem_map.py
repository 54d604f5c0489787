r"""The theorem-to-code map: which claim of the paper is checked where, by which tests,
against which registry, and what the paper's proofs say it rests on.

    python -m audits.theorem_map                          # static audit, Markdown to stdout
    python -m audits.theorem_map --run --md m.md --json m.json   # + run every claim (quick)
    python -m audits.theorem_map --results out.json       # statuses from `verify.py --json`
    python -m audits.theorem_map --check                  # exit 1 on a CI-gate problem

What is audited (:func:`audit_static`)
--------------------------------------
* **Coverage.** Every ID of ``CLAIMS.md`` (``theorems.claims.declared_claims``) is
  *registered*, or *out of scope* (listed in :data:`OUT_OF_SCOPE` with a reason), or
  *TODO* (in scope, not implemented yet -- TODO is not out of scope). Registered IDs not
  in ``CLAIMS.md`` (``.depth`` variants, ``A.arith.*``) are listed as extras.
* **Code references.** Every dotted path in a registered claim's ``code`` resolves
  (import + getattr, :func:`theorems.claims.resolve_code_path`). A path whose import
  fails only because an optional third-party dependency is missing is a warning.
* **Positive and negative tests**, from pytest's collection (:func:`collect_tests`,
  rule below). Markers naming no claim, or malformed, fail the gate.
* **Registries.** Every registry named by a claim exists (``registries/<name>.json`` and
  ``registries/schemas/<name>.schema.json``); every registry file is read by some claim.
* **Dependency graph** (:func:`paper_graph`): one node per result of the paper (its
  LaTeX label). Its claims, and what its statement and its proof use, are declared once,
  on each claim: ``@claim(node="thm:t2", uses=(...), proof_uses=("lem:deta", ...))``
  (the ``\uses{}`` of a Lean blueprint, statement and proof apart), read off Appendix B;
  :data:`PAPER_RESULTS` only titles the nodes and :data:`UNENCODED_USES` holds the uses
  of the results no claim encodes. Edges are the uses plus every ``Claim.depends``;
  cycles come from networkx.

The test rule (exact)
---------------------
A test is associated with a claim only by a marker (:mod:`audits.pytest_claims`)::

    @pytest.mark.claim("T2.label", expect="FAIL")                 # a must-FAIL test
    @pytest.mark.claim(param="cid", expect=("PASS", "REFUTED"))   # the ID is a parameter

``expect="FAIL"`` (FAIL the only alternative) makes the test a **negative** test of the
claim; any other expectation a **positive** one. The index is read from
``pytest --collect-only`` (parametrised tests appear once per parameter, with their node
IDs), nothing is inferred from the test's text. A marker is a fact, not a declaration:
when the test runs, the plugin records every ``run_claim`` result and fails a passing
test that did not see one of the expected verdicts for each marked claim.

Status of a graph node (:func:`build_map`), derived from claim verdicts
-----------------------------------------------------------------------
Counts per node: stated (claim IDs encoding it), implemented (registered), PASS, FAIL,
REFUTED, INCONCLUSIVE, SKIP, TODO, not run. The node's own state is ``unencoded`` (the
paper states it, no claim ID exists), ``failing`` (a FAIL), ``refuted`` (a REFUTED),
``incomplete`` (INCONCLUSIVE / TODO / SKIP / not run), else ``pass``. A node is
**checked** only when its own state is ``pass`` and every node it uses is checked; a ``pass`` node resting on a node that is
not checked is ``blocked``, with the blocking nodes listed and ``rests_on_refuted`` set
when a refuted result lies anywhere below it. Dependency cycles are reported (no node on
a cycle can be checked).
"""
from __future__ import annotations

import argparse
import json
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

from theorems.claims import REPO_ROOT, ClaimRegistry, DeclaredClaim, resolve_code_path, to_jsonable

__all__ = ["OUT_OF_SCOPE", "Node", "PAPER_RESULTS", "UNENCODED_USES", "paper_graph", "TestRef",
           "TestIndex", "collect_tests", "Problem", "audit_static", "build_map", "node_of",
           "find_cycles", "render_markdown", "map_json", "gate_problems", "main", "GATE_KINDS"]

# --------------------------------------------------------------------------- scope
#: Claims (CLAIMS.md IDs) or paper results (LaTeX labels, for results that have no
#: claim ID) that this harness cannot check, with the reason. Nothing in CLAIMS.md is
#: out of scope at present: every inventoried row can be run on data this project can
#: generate (live MuJoCo PointMaze, the E1 grid, synthetic domains) and is TODO until
#: its issue lands. The paper results below were never inventoried because they need
#: trained executors or datasets that are not available offline; their *printed
#: arithmetic* is still audited (audits/paper_arithmetic.py).
OUT_OF_SCOPE: dict[str, str] = {
    "tab:transfer": "cross-embodiment transfer to Ant/Humanoid needs the authors' trained "
                    "FQL-xy / HIQL executors and the OGBench Ant/Humanoid datasets",
    "tab:transfer-sigma": "per-seed panels of the Ant/Humanoid transfer (same executors and data)",
    "tab:recursion": "recursive-hierarchy ablation deployed on the Humanoid executor",
    "tab:main": "AntMaze and Kitchen rows need trained HIQL latent-action and diffusion "
                "executors and D4RL FrankaKitchen; the PointMaze rows are T5.success",
    "app:kitchen": "D4RL FrankaKitchen pipeline (dataset and diffusion executor)",
    "app:kitchen-ph": "Kitchen PH necessity / K1 / K2 ablations (D4RL FrankaKitchen)",
    "app:kitchen-recursive": "arm-space sub-necks on D4RL FrankaKitchen",
    "app:cube-detail": "OGBench cube graft with the official GCIQL executor",
    "app:ph-probe": "PH-waypoint probe on the frozen AntMaze-medium HIQL stack",
    "app:executor-closure": "executor pluggability and giant fall audit (trained AntMaze executors)",
    "app:calibers": "gate calibers deployed on the Humanoid executor",
    "tab:e2": "E4 gate-segmented monitoring on the frozen AntMaze-medium stack",
    "tab:perturb": "L1-L3 perturbation protocols on Kitchen and the AntMaze stack",
    "tab:sens-lak": "(l, k) grid scan of AntMaze success with the HIQL executor",
    "app:puzzle": "OGBench puzzle negative control (trained planner/executor stack)",
}

# --------------------------------------------------------------------------- graph


@dataclass(frozen=True)
class Node:
    """One result of the paper in the dependency graph (built by :func:`paper_graph`).

    label:      its LaTeX label (``thm:t2``)
    title:      short name (:data:`PAPER_RESULTS`)
    claims:     claim IDs whose ``@claim(node=...)`` is this label (empty: unencoded)
    uses:       labels its statement uses (union of its claims' ``uses``)
    proof_uses: labels its proof uses (union of its claims' ``proof_uses``; for an
                unencoded result, :data:`UNENCODED_USES`)
    """
    label: str
    title: str
    claims: tuple[str, ...] = ()
    uses: tuple[str, ...] = ()
    proof_uses: tuple[str, ...] = ()

    @property
    def edges(self) -> tuple[str, ...]:
        """Everything the node rests on: statement- and proof-uses."""
        return tuple(sorted(set(self.uses) | set(self.proof_uses)))


#: Titles of the paper's results that appear in the graph. Which claim encodes which
#: result, and what each result's statement and proof use, are declared once, on the
#: claim (``@claim(node=..., uses=..., proof_uses=...)``, read off Appendix B); this
#: table only names the nodes. Choices: assumptions (asm:*) and definitions are not
#: nodes unless a claim encodes them (def:eta, def:persist); "the same technique as" is
#: not a use; an empirical remark uses the results whose reading it is (rem:statlyap).
PAPER_RESULTS: dict[str, str] = {
    "def:eta": "rectitude and transport weights",
    "lem:deta": "metric properties of d_η",
    "lem:latent": "latent Eikonal identity",
    "thm:t1-app": "T1: discrete Eikonal triplet",
    "cor:unique-min": "unique minimality of the goal",
    "cor:compat": "compatibility of the training supervision",
    "rem:statlyap": "statistical Lyapunov property (rollout descent)",
    "prop:threestate": "three-state increments and δ factorisation",
    "rem:delta-closure": "numerical δ closure, rival models, per-trajectory ratios",
    "lem:filter": "two-filter fidelity",
    "thm:t2": "T2: geodesic consistency",
    "cor:label": "consistency of radial labels",
    "app:regime": "operating point of the asymptotic bounds",
    "def:persist": "1D persistence (union-find, elder rule)",
    "app:detector-control": "persistence = prominence",
    "lem:noise-tail": "tail bound on noise valleys",
    "lem:gate-valley": "true gates are deep valleys",
    "lem:false-valley": "spurious valleys are shallow",
    "lem:elbow": "the elbow falls into the gap",
    "rem:elbow-robust": "kneedle failure is conservative",
    "thm:t3-app": "T3: persistent-homology bottleneck certificate",
    "rem:t3-constants": "calibrated constants of eq:sep; seed axis",
    "lem:coord-stab": "stability under the radial coordinate",
    "rem:cascade": "cascading gates merge",
    "lem:mech-inv": "mechanism invariance of the certified gate set",
    "app:h1": "multiscale persistent H1, winding-number route lock",
    "sec:method-recursion": "recursive gate hierarchy",
    "app:layout": "layout perturbation: the carrier is the sole mediator",
    "app:transfer": "frozen gate transfer across embodiments (tab:transfer)",
    "lem:jac-bound": "Jacobian operator-norm bound",
    "thm:t4-second": "second-moment closure (P_eff)",
    "thm:t4": "T4: spectral gap ⇔ effective dimension",
    "thm:t6": "T6: interface Wasserstein bound",
    "lem:rules": "transport costs of the frame-selection rules",
    "cor:rollout": "success decreases with interface W1",
    "lem:anchor-cover": "covering bound for normal anchoring",
    "lem:advance": "one-step progress",
    "lem:martingale": "path-level martingale concentration",
    "thm:t5": "T5: cascade convergence and success decomposition",
    "rem:t5-numeric": "measured constants of T5 (its premises p_anchor, π̄ > 0)",
}

#: What the proofs of results *without* a claim use (a claim-encoded result takes its
#: uses from its claims; a test keeps the two apart).
UNENCODED_USES: dict[str, tuple[str, ...]] = {
    "lem:false-valley": ("lem:noise-tail",),
    "lem:anchor-cover": (),
}


def node_of(cid: str, registry: ClaimRegistry | None = None) -> str:
    """The graph node of a claim: its ``@claim(node=...)``; for an ID that is not
    registered or declares no node, the node of its longest registered dotted prefix
    (``T2.filter.soundness.depth`` → ``lem:filter``), else ``group:<top>``
    (``A.arith.tables`` → ``group:A``)."""
    if registry is None:
        import theorems
        registry = theorems.load_claims()
    parts = cid.split(".")
    for n in range(len(parts), 0, -1):
        c = registry.get(".".join(parts[:n]))
        if c is not None and c.node:
            return c.node
    return f"group:{parts[0]}"


def paper_graph(registry: ClaimRegistry, titles: Mapping[str, str] = PAPER_RESULTS,
                unencoded: Mapping[str, Sequence[str]] = UNENCODED_USES) -> tuple[Node, ...]:
    """The dependency graph from the claims' declarations: one node per label that a
    claim encodes, that a claim or node uses, or that has a title; in title order."""
    members: dict[str, list[str]] = {}
    uses: dict[str, set[str]] = {}
    puses: dict[str, set[str]] = {}
    for c in registry:
        nd = node_of(c.id, registry)
        if nd.startswith("group:"):
            continue
        members.setdefault(nd, []).append(c.id)
        uses.setdefault(nd, set()).update(c.uses)
        puses.setdefault(nd, set()).update(c.proof_uses)
    for label, u in unencoded.items():
        if label not in members:
            puses.setdefault(label, set()).update(u)
    labels = list(titles) + sorted((set(members) | set(puses) | set(uses)
                                    | {u for s in (*uses.values(), *puses.values()) for u in s}) - set(titles))
    return tuple(Node(lab, titles.get(lab, lab), tuple(members.get(lab, ())),
                      tuple(sorted(uses.get(lab, ()))), tuple(sorted(puses.get(lab, ()))))
                 for lab in labels)


# --------------------------------------------------------------------------- tests


@dataclass(frozen=True)
class TestRef:
    """One (test, claim, expectation) from a ``@pytest.mark.claim`` marker."""
    node: str                      # pytest node ID, e.g. tests/test_t1.py::test_name[param]
    expect: tuple[str, ...]        # the verdicts the test must see (FAIL alone: must-FAIL)

    @property
    def negative(self) -> bool:
        return self.expect == ("FAIL",)


@dataclass
class TestIndex:
    """``refs[claim_id]`` = every marker expectation of that claim (module docstring).

    ``errors``: (node, message) of malformed markers; ``available`` is False when the
    tests could not be collected (``reason`` says why)."""
    refs: dict[str, list[TestRef]] = field(default_factory=dict)
    files: list[str] = field(default_factory=list)
    tests: int = 0
    errors: list[tuple[str, str]] = field(default_factory=list)
    available: bool = True
    reason: str = ""

    def negative(self, cid: str) -> list[str]:
        return sorted({r.node for r in self.refs.get(cid, ()) if r.negative})

    def positive(self, cid: str) -> list[str]:
        return sorted({r.node for r in self.refs.get(cid, ()) if not r.negative})


_INDEX_MEMO: dict[tuple, TestIndex] = {}


def _tests_signature(tests_dir: Path) -> tuple:
    return tuple((p.name, p.stat().st_mtime_ns, p.stat().st_size) for p in sorted(tests_dir.glob("*.py")))


def collect_tests(tests_dir: Path | str | None = None) -> TestIndex:
    """The claim ↔ test index from pytest's own collection of ``tests_dir``.

    Runs ``pytest --collect-only`` with :mod:`audits.pytest_claims` in a subprocess (a
    collection imports every test module; in-process it would share this process's
    modules and plugins) and reads the expectations it writes (``--claims-index``).
    Memoised per process on the test files' names, sizes and mtimes. If pytest is not
    installed or the collection fails, the index is ``available=False`` with the reason
    (the audit reports it as a gate problem)."""
    tests_dir = Path(tests_dir) if tests_dir is not None else REPO_ROOT / "tests"
    key = (str(tests_dir.resolve()), _tests_signature(tests_dir))
    if key in _INDEX_MEMO:
        return _INDEX_MEMO[key]
    import importlib.util
    import os
    import subprocess
    import tempfile
    if importlib.util.find_spec("pytest") is None:
        return TestIndex(available=False, reason="pytest is not installed (pip install -e '.[test]')")
    with tempfile.TemporaryDirectory(prefix="topogates-index-") as tmp:
        out = Path(tmp) / "index.json"
        env = dict(os.environ, PYTHONPATH=os.pathsep.join(
            [str(REPO_ROOT)] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]))
        env.pop("PYTEST_ADDOPTS", None)
        env.pop("PYTEST_XDIST_WORKER", None)
        cmd = [sys.executable, "-m", "pytest", "--collect-only", "-q", "-o", "addopts=", "-p", "no:xdist",
               "-p", "no:cacheprovider", "-p", "no:randomly", "--claims-index", str(out), str(tests_dir)]
        if not (tests_dir / "conftest.py").is_file():
            cmd[3:3] = ["-p", "audits.pytest_claims"]
        proc = subprocess.run(cmd, cwd=str(tests_dir.parent), env=env, capture_output=True, text=True)
        if proc.returncode not in (0, 5) or not out.is_file():
            tail = (proc.stdout + proc.stderr).strip().splitlines()[-12:]
            return TestIndex(available=False, reason=f"pytest --collect-only exited {proc.returncode}: "
                                                     + " | ".join(tail))
        doc = json.loads(out.read_text(encoding="utf-8"))
    index = TestIndex()
    files = set()
    for t in doc["tests"]:
        index.tests += 1
        files.add(t["node"].split("::")[0])
        if t.get("error"):
            index.errors.append((t["node"], t["error"]))
        for c in t["claims"]:
            index.refs.setdefault(c["id"], []).append(TestRef(t["node"], tuple(c["expect"])))
    index.files = sorted(files)
    _INDEX_MEMO[key] = index
    return index


# --------------------------------------------------------------------------- static audit

#: problem kinds that fail the CI gate (``--check``, tests/test_audits.py)
GATE_KINDS = ("dangling_code", "no_negative_test", "dangling_test_ref", "bad_test_marker", "no_test_index")


@dataclass(frozen=True)
class Problem:
    kind: str        # dangling_code, no_negative_test, no_positive_test, missing_registry, ...
    subject: str     # claim ID, registry name, label
    message: str

    @property
    def gate(self) -> bool:
        return self.kind in GATE_KINDS


def _paper_labels() -> set[str] | None:
    from theorems.claims import SHARED_CLAIMS_MD
    paper = sorted((SHARED_CLAIMS_MD.parent / "paper").glob("*.txt"))
    if not paper:
        return None
    return set(re.findall(r"\\label\{([^}]+)\}", paper[0].read_text(encoding="utf-8")))


def audit_static(registry: ClaimRegistry, declared: Sequence[DeclaredClaim], *,
                 tests_dir: Path | None = None, registry_dir: Path | None = None,
                 graph: Sequence[Node] | None = None,
                 out_of_scope: Mapping[str, str] = OUT_OF_SCOPE) -> dict:
    """Everything that can be audited without running a claim. Returns a JSON-able dict
    with ``claims`` (one row per declared or registered ID), ``registries``, ``problems``.

    ``graph``: default :func:`paper_graph` of ``registry``; ``()`` audits no graph."""
    graph = paper_graph(registry) if graph is None else tuple(graph)
    registry_dir = Path(registry_dir) if registry_dir is not None else REPO_ROOT / "registries"
    decl = {d.id: d for d in declared}
    from audits.runner import ordered_ids
    ids = ordered_ids(list(decl), registry.ids())
    index = collect_tests(tests_dir)
    problems: list[Problem] = []
    if not index.available:
        problems.append(Problem("no_test_index", "tests", f"no test index: {index.reason}"))
    for node, msg in index.errors:
        problems.append(Problem("bad_test_marker", node, f"{node}: {msg}"))
    for cid in sorted(set(index.refs) - set(ids)):
        for r in index.refs[cid]:
            problems.append(Problem("dangling_test_ref", cid,
                                    f"{r.node}: @pytest.mark.claim names {cid!r}, no such claim"))
    rows = []
    for cid in ids:
        c = registry.get(cid)
        d = decl.get(cid)
        row: dict[str, Any] = {"id": cid, "declared": d is not None,
                               "kind": c.kind if c else (d.kind if d else ""),
                               "node": node_of(cid, registry)}
        if c is None:
            row["status"] = "out of scope" if cid in out_of_scope else "TODO"
            row["reason"] = out_of_scope.get(cid)
            rows.append(row)
            continue
        row["status"] = "registered"
        row["paper"] = c.paper
        code = []
        for path in c.code:
            _, err = resolve_code_path(path)
            state = "ok"
            if err:
                optional = "importing" in err and not err.split()[1].startswith(("topogates", "theorems", "audits"))
                state = "missing dependency" if optional else "dangling"
                problems.append(Problem("missing_dependency" if optional else "dangling_code", cid,
                                        f"{cid}: code path {path}: {err}"))
            code.append({"path": path, "state": state, "error": err})
        row["code"] = code
        row["positive_tests"] = index.positive(cid)
        row["negative_tests"] = index.negative(cid)
        if not row["negative_tests"]:
            problems.append(Problem("no_negative_test", cid,
                                    f"{cid}: no test is marked @pytest.mark.claim({cid!r}, "
                                    f"expect=\"FAIL\") (audits/pytest_claims.py)"))
        if not row["positive_tests"]:
            problems.append(Problem("no_positive_test", cid,
                                    f"{cid}: no test is marked with a non-FAIL expectation for it "
                                    f"(verify.py runs it; pytest does not)"))
        row["registry"] = c.registry
        if c.registry:
            f = registry_dir / f"{c.registry}.json"
            s = registry_dir / "schemas" / f"{c.registry}.schema.json"
            for path, what in ((f, "registry file"), (s, "schema")):
                if not path.is_file():
                    problems.append(Problem("missing_registry", cid,
                                            f"{cid}: reads registry {c.registry!r} but its {what} "
                                            f"{path.name} does not exist"))
        row["depends"] = list(c.depends)
        for dep in c.depends:
            if dep not in decl and dep not in registry:
                problems.append(Problem("unknown_dependency", cid, f"{cid}: depends on unknown {dep!r}"))
        if cid in out_of_scope:
            problems.append(Problem("scope_contradiction", cid,
                                    f"{cid} is registered but listed in OUT_OF_SCOPE"))
        rows.append(row)
    # registries: every file read by some claim
    from theorems.backends import claim_registries
    readers: dict[str, list[str]] = {}
    for c in registry:
        for name in claim_registries(c):         # a claim on both backends reads each one's registry
            readers.setdefault(name, []).append(c.id)
    reg_rows = []
    files = sorted(p.stem for p in registry_dir.glob("*.json")) if registry_dir.is_dir() else []
    for name in sorted(set(files) | set(readers) | set(registry.writers)):
        r = {"name": name, "file": name in files, "read_by": sorted(readers.get(name, [])),
             "writer": name in registry.writers}
        reg_rows.append(r)
        if r["file"] and not r["read_by"]:
            problems.append(Problem("unread_registry", name,
                                    f"registries/{name}.json is read by no claim"))
        if r["writer"] and not r["file"]:
            problems.append(Problem("unwritten_registry", name,
                                    f"registry writer {name!r} has no file yet "
                                    f"(python verify.py --regenerate {name})"))
    # scope table and graph table
    labels = _paper_labels()
    graph_labels = {n.label for n in graph}
    for key in out_of_scope:
        if ":" in key:
            if labels is not None and key not in labels:
                problems.append(Problem("unknown_label", key, f"OUT_OF_SCOPE: {key} is no label of the paper"))
        elif key not in decl:
            problems.append(Problem("unknown_scope_id", key, f"OUT_OF_SCOPE: {key} is not in CLAIMS.md"))
    known_labels = graph_labels | set(PAPER_RESULTS)
    for n in graph:
        if labels is not None and n.label not in labels:
            problems.append(Problem("unknown_label", n.label, f"graph: {n.label} is no label of the paper"))
        for u in n.edges:
            if u not in known_labels:
                problems.append(Problem("graph_table", n.label, f"graph: {n.label} uses {u}, not a node"))
        if n.claims and n.label in UNENCODED_USES:
            problems.append(Problem("graph_table", n.label, f"UNENCODED_USES lists {n.label}, but "
                                    f"{', '.join(n.claims)} encode it (their uses= decide)"))
    if graph:
        for cid in decl:
            c = registry.get(cid)
            if c is not None and not c.node:
                problems.append(Problem("graph_table", cid, f"{cid} (CLAIMS.md) declares no @claim(node=...)"))
    return {"claims": rows, "registries": reg_rows, "tests": {"files": index.files, "functions": index.tests},
            "problems": [dict(kind=p.kind, subject=p.subject, message=p.message, gate=p.gate)
                         for p in problems],
            "out_of_scope": dict(out_of_scope)}


def gate_problems(static: Mapping) -> list[dict]:
    """The problems that fail CI: dangling code references and registered claims without
    a negative test (registered claims only; TODO rows never fail the gate)."""
    return [p for p in static["problems"] if p["gate"]]


# --------------------------------------------------------------------------- graph status

_OWN_ORDER = ("failing", "refuted", "incomplete", "pass")
#: the verdicts a registered claim's run can have (anything else counts as "not run")
_RUN_VERDICTS = ("PASS", "FAIL", "REFUTED", "INCONCLUSIVE", "SKIP")


def build_map(static: Mapping, verdicts: Mapping[str, str] | None = None, *,
              registry: ClaimRegistry | None = None,
              graph: Sequence[Node] | None = None) -> dict:
    """Graph nodes with counts and derived status (rule in the module docstring).

    ``verdicts``: claim ID → "PASS"/"FAIL"/"REFUTED"/"INCONCLUSIVE"/"SKIP"/"TODO" (e.g. from a
    ``verify.py --json`` file); None → every implemented claim counts as not run."""
    verdicts = dict(verdicts or {})
    if graph is None:
        if registry is None:
            import theorems
            registry = theorems.load_claims()
        graph = paper_graph(registry)
    rows = {r["id"]: r for r in static["claims"]}
    members: dict[str, list[str]] = {n.label: [] for n in graph}
    titles = {n.label: n.title for n in graph}
    uses: dict[str, set[str]] = {n.label: set(n.edges) for n in graph}
    for cid, r in rows.items():
        members.setdefault(r["node"], []).append(cid)
        titles.setdefault(r["node"], f"claims {r['node'][6:]}.* outside the paper's results"
                          if r["node"].startswith("group:") else r["node"])
        uses.setdefault(r["node"], set())
    # claim-level depends add node edges
    for cid, r in rows.items():
        for dep in r.get("depends", []):
            nd = node_of(dep, registry) if registry is not None else next(
                (rows[d]["node"] for d in (dep,) if d in rows), f"group:{dep.split('.')[0]}")
            if nd != r["node"]:
                uses[r["node"]].add(nd)
    nodes: dict[str, dict] = {}
    for label, cids in members.items():
        counts = {"stated": len(cids), "implemented": 0, "PASS": 0, "FAIL": 0, "REFUTED": 0,
                  "INCONCLUSIVE": 0, "SKIP": 0, "TODO": 0, "not run": 0, "out of scope": 0}
        for cid in cids:
            r = rows[cid]
            if r["status"] == "out of scope":
                counts["out of scope"] += 1
                continue
            if r["status"] != "registered":
                counts["TODO"] += 1
                continue
            counts["implemented"] += 1
            v = verdicts.get(cid)
            counts[v if v in _RUN_VERDICTS else "not run"] += 1
        if counts["stated"] == 0:
            own = "unencoded"
        elif counts["FAIL"]:
            own = "failing"
        elif counts["REFUTED"]:
            own = "refuted"
        elif (counts["INCONCLUSIVE"] or counts["TODO"] or counts["SKIP"] or counts["not run"]
              or counts["out of scope"]):
            own = "incomplete"
        else:
            own = "pass"
        nodes[label] = {"label": label, "title": titles.get(label, label),
                        "claims": cids, "uses": sorted(uses.get(label, ())), "counts": counts,
                        "own": own}
    memo: dict[str, tuple[bool, bool]] = {}

    def checked(label: str, stack: tuple = ()) -> tuple[bool, bool]:
        """(checked, rests on a refuted result anywhere at or below label)."""
        if label in memo:
            return memo[label]
        if label in stack or label not in nodes:      # a cycle or an unknown label
            return False, False
        n = nodes[label]
        ok, refuted = n["own"] == "pass", n["own"] == "refuted"
        for u in n["uses"]:
            c, r = checked(u, stack + (label,))
            ok &= c
            refuted |= r
        memo[label] = (ok, refuted)
        return memo[label]

    cycles = find_cycles({label: n["uses"] for label, n in nodes.items()})
    for label, n in nodes.items():
        ok, refuted = checked(label)
        n["checked"] = ok
        n["blocked_by"] = [u for u in n["uses"] if not checked(u)[0]]
        n["rests_on_refuted"] = any(checked(u)[1] for u in n["uses"])
        n["status"] = "checked" if ok else ("blocked" if n["own"] == "pass" else n["own"])
    claims = {}
    for cid, r in rows.items():
        claims[cid] = {"verdict": verdicts.get(cid, "TODO" if r["status"] != "registered" else "not run"),
                       "node": r["node"]}
    totals = {k: sum(n["counts"][k] for n in nodes.values())
              for k in ("stated", "implemented", *_RUN_VERDICTS, "TODO", "not run")}
    totals["nodes"] = len(nodes)
    totals["nodes checked"] = sum(n["checked"] for n in nodes.values())
    totals["nodes unencoded"] = sum(n["own"] == "unencoded" for n in nodes.values())
    return {"nodes": list(nodes.values()), "claims": claims, "totals": totals, "cycles": cycles}


def find_cycles(edges: Mapping[str, Sequence[str]]) -> list[list[str]]:
    """Every elementary cycle of the use graph (``networkx.simple_cycles``), each
    rotated to start at its smallest label and closed (``[a, b, c, a]``), sorted; a proof
    dependency cycle means no node on it can ever count as checked."""
    import networkx as nx
    g = nx.DiGraph()
    g.add_nodes_from(edges)
    g.add_edges_from((u, v) for u, vs in edges.items() for v in vs if v in edges)
    out = []
    for cyc in nx.simple_cycles(g):
        i = cyc.index(min(cyc))
        cyc = cyc[i:] + cyc[:i]
        out.append(cyc + [cyc[0]])
    return sorted(out)


# --------------------------------------------------------------------------- output


def map_json(static: Mapping, graph_map: Mapping, meta: Mapping | None = None) -> dict:
    return to_jsonable({"format": "topogates-theorem-map/1", **(meta or {}),
                        "static": static, "graph": graph_map})


def _md(s: Any) -> str:
    return str(s).replace("|", "\\|").replace("\n", " ")


def _mermaid_id(label: str) -> str:
    return re.sub(r"[^A-Za-z0-9]", "_", label)


def render_markdown(static: Mapping, graph_map: Mapping, meta: Mapping | None = None) -> str:
    meta = dict(meta or {})
    out = ["# Theorem-to-code map", ""]
    if meta.get("results"):
        out += [f"Verdicts from: {meta['results']}", ""]
    t = graph_map["totals"]
    out += ["## Summary", "",
            f"{t['stated']} claims stated, {t['implemented']} implemented: PASS {t['PASS']}, "
            f"FAIL {t['FAIL']}, REFUTED {t['REFUTED']}, INCONCLUSIVE {t['INCONCLUSIVE']}, SKIP {t['SKIP']}, "
            f"not run {t['not run']}, TODO {t['TODO']}. Graph: {t['nodes']} nodes, {t['nodes checked']} checked, "
            f"{t['nodes unencoded']} stated in the paper with no claim ID.", ""]
    if graph_map.get("cycles"):
        out += ["Dependency cycles (no node on them can be checked): " +
                "; ".join(" → ".join(c) for c in graph_map["cycles"]), ""]
    gates = gate_problems(static)
    out += [f"CI gate (dangling code references, registered claims without a negative test): "
            f"**{'FAIL' if gates else 'ok'}** ({len(gates)} problems).", ""]
    out += ["## Dependency graph (from the proofs, Appendix B)", "",
            "| node | result | uses | stated | impl. | PASS | FAIL | REFUTED | INCONCLUSIVE | TODO | status "
            "| blocked by |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for n in graph_map["nodes"]:
        c = n["counts"]
        status = n["status"] + (" (rests on refuted)" if n["rests_on_refuted"] else "")
        out.append("| " + " | ".join(_md(x) for x in (
            f"`{n['label']}`", n["title"], ", ".join(n["uses"]) or "—", c["stated"], c["implemented"],
            c["PASS"], c["FAIL"], c["REFUTED"], c["INCONCLUSIVE"], c["TODO"], f"**{status}**",
            ", ".join(n["blocked_by"]) or "—")) + " |")
    out += ["", "```mermaid", "graph BT"]
    for n in graph_map["nodes"]:
        out.append(f"  {_mermaid_id(n['label'])}[\"{n['label']} ({n['status']})\"]")
    for n in graph_map["nodes"]:
        for u in n["uses"]:
            out.append(f"  {_mermaid_id(u)} --> {_mermaid_id(n['label'])}")
    out += ["```", ""]
    out += ["## Claims", "",
            "| ID | kind | status | verdict | node | code | positive tests | negative tests | registry |",
            "|---|---|---|---|---|---|---|---|---|"]
    verdict = graph_map["claims"]
    for r in static["claims"]:
        code = ", ".join(f"`{c['path']}`" + ("" if c["state"] == "ok" else f" ({c['state']})")
                         for c in r.get("code", []))
        out.append("| " + " | ".join(_md(x) for x in (
            f"`{r['id']}`" + ("" if r["declared"] else " (extra)"), r["kind"], r["status"],
            verdict.get(r["id"], {}).get("verdict", ""), r["node"], code or "—",
            len(r.get("positive_tests", [])) if r["status"] == "registered" else "",
            len(r.get("negative_tests", [])) if r["status"] == "registered" else "",
            r.get("registry") or "")) + " |")
    out += ["", "## Registries", "", "| registry | file | writer | read by |", "|---|---|---|---|"]
    for r in static["registries"]:
        out.append(f"| `{r['name']}` | {'yes' if r['file'] else 'no'} | {'yes' if r['writer'] else 'no'} | "
                   f"{', '.join(r['read_by']) or '—'} |")
    out += ["", "## Out of scope", ""]
    for k, v in static["out_of_scope"].items():
        out.append(f"- `{k}`: {v}")
    probs = static["problems"]
    out += ["", "## Problems", ""]
    if not probs:
        out.append("None.")
    for p in probs:
        out.append(f"- {'**gate** ' if p['gate'] else ''}`{p['kind']}` {_md(p['message'])}")
    return "\n".join(out).rstrip() + "\n"


def _verdicts_from_results(path: Path) -> dict[str, str]:
    doc = json.loads(Path(path).read_text(encoding="utf-8"))
    rows = doc.get("results", doc) if isinstance(doc, dict) else doc
    return {r["id"]: r["verdict"] for r in rows}


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m audits.theorem_map", description=__doc__.split("\n\n")[0])
    p.add_argument("--results", type=Path, help="verdicts from a `verify.py --json` file")
    p.add_argument("--run", action="store_true", help="run every registered claim (quick mode)")
    p.add_argument("--md", type=Path, help="write the Markdown map here (default: stdout)")
    p.add_argument("--json", type=Path, help="write the JSON map here")
    p.add_argument("--check", action="store_true", help="exit 1 on a CI-gate problem")
    args = p.parse_args(argv)
    import theorems
    from theorems.claims import Context, declared_claims, run_claim
    registry = theorems.load_claims()
    declared = declared_claims()
    static = audit_static(registry, declared)
    verdicts: dict[str, str] = {}
    meta: dict[str, Any] = {}
    if args.results:
        verdicts = _verdicts_from_results(args.results)
        meta["results"] = str(args.results)
    elif args.run:
        ctx = Context(mode="quick", quiet=True)
        for c in registry:
            verdicts[c.id] = run_claim(c, ctx).verdict.value
            print(f"{c.id} {verdicts[c.id]}", file=sys.stderr, flush=True)
        meta["results"] = "run here (quick mode)"
    gmap = build_map(static, verdicts, registry=registry)
    md = render_markdown(static, gmap, meta)
    if args.md:
        args.md.parent.mkdir(parents=True, exist_ok=True)
        args.md.write_text(md, encoding="utf-8")
    elif not args.json:
        sys.stdout.write(md)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(map_json(static, gmap, meta), indent=1, ensure_ascii=False) + "\n",
                             encoding="utf-8")
    gates = gate_problems(static)
    for g in gates:
        print(f"gate: {g['message']}", file=sys.stderr)
    return 1 if (args.check and gates) else 0


if __name__ == "__main__":
    sys.exit(main())
