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
* **Positive and negative tests**, found statically by :func:`scan_tests` (rule below).
* **Registries.** Every registry named by a claim exists (``registries/<name>.json`` and
  ``registries/schemas/<name>.schema.json``); every registry file is read by some claim.
* **Dependency graph** (:data:`PAPER_GRAPH`): one node per result of the paper (its
  LaTeX label) with the claim IDs that encode it and the results its proof uses, read
  off Appendix B (``app:proofs``); edges are the table's ``uses`` plus every
  ``Claim.depends``.

The test-scanning rule (exact)
------------------------------
Every ``tests/*.py`` file is parsed with :mod:`ast` (nothing is imported or run).

1. *Test functions* are module-level ``def test*`` and ``def test*`` methods of
   module-level ``class Test*``; the node ID is ``tests/<file>::[Class::]name``.
2. *Verdict references*: an attribute ``Verdict.PASS|FAIL|REFUTED|INCONCLUSIVE|SKIP`` (``Verdict``
   as a bare name or as the last component of a dotted name).
3. *Helpers*: a module-level non-test function's verdicts are the verdict references in
   its body plus those of the helpers it calls (by bare name; a helper of the same file
   wins over one of another file), to a fixed point. ``_fails(cid, ctx, **broken)`` of
   ``tests/test_t1.py`` therefore carries ``FAIL``.
4. *Claim IDs of an expression*: its string constants that are claim IDs (exact match,
   registered or declared), plus the IDs bound to the names it mentions. Names are
   bound (a) at module level by an assignment whose value holds claim IDs, or whose
   value is a list comprehension ``[c.id for c in CLAIMS if <cond>]`` over the claim
   registry (``CLAIMS``, ``theorems.CLAIMS`` or ``load_claims()``), evaluated against
   the registry (``<cond>`` may only use names, attributes, constants, subscripts,
   comparisons, boolean operators and ``.startswith`` / ``.endswith`` with constant
   arguments); (b) inside a test by ``pytest.mark.parametrize``
   (every arg name gets every claim ID of the argument values), by an assignment, or by
   the target of a ``for`` loop.
5. *Association*: inside a test, every simple statement (an ``if``/``while`` test and a
   ``for`` header count as one) that contains both claim IDs and verdict references
   (directly or through a helper call) associates each of its IDs with each of its
   verdicts. ``FAIL`` makes the test a **negative** (must-FAIL) test of the claim;
   ``PASS`` or ``REFUTED`` makes it a **positive** test.

So ``assert _verdict("T2.label", ctx, graph_fn=bad).verdict is Verdict.FAIL`` is a
negative test of ``T2.label`` and ``r = run_claim(CLAIMS[claim_id], ctx)`` followed by
``assert r.verdict in (Verdict.PASS, Verdict.REFUTED)`` (``tests/test_claims.py``,
parametrised over ``[c.id for c in CLAIMS if "P" in c.kinds]``) a positive test of every
property claim. A test that names a claim only in a statement without a verdict (e.g.
``test_claim_declaration``) counts as neither.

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
import ast
import json
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

from theorems.claims import REPO_ROOT, ClaimRegistry, DeclaredClaim, resolve_code_path, to_jsonable

__all__ = ["OUT_OF_SCOPE", "Node", "PAPER_GRAPH", "TestRef", "TestIndex", "scan_tests",
           "Problem", "audit_static", "build_map", "node_of", "render_markdown",
           "map_json", "gate_problems", "main", "GATE_KINDS"]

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
    """One result of the paper in the dependency graph.

    label:  its LaTeX label (``thm:t2``)
    title:  short name
    claims: claim IDs that encode the result itself (empty: stated but unencoded)
    uses:   labels of the results its proof uses (Appendix B)
    """
    label: str
    title: str
    claims: tuple[str, ...] = ()
    uses: tuple[str, ...] = ()


#: The paper's results and what their proofs use, read off Appendix B (``app:proofs``).
#: Choices: assumptions (asm:*) and definitions are not nodes unless a claim encodes
#: them (def:eta, def:persist); "the same technique as" is not a use; an empirical remark
#: uses the results whose reading it is (rem:statlyap layers (i)-(iii)).
PAPER_GRAPH: tuple[Node, ...] = (
    # T1 (sec:t1)
    Node("def:eta", "rectitude and transport weights", ("T1.eta.range",)),
    Node("lem:deta", "metric properties of d_η", ("T1.deta.metric", "T1.deta.bilipschitz"),
         ("def:eta",)),
    Node("lem:latent", "latent Eikonal identity", ("T1.lem.latent_eikonal",)),
    Node("thm:t1-app", "T1: discrete Eikonal triplet",
         ("T1.a.metric", "T1.b.lipschitz", "T1.c.characteristic"),
         ("lem:deta",)),                             # (a): w_uv = d_η > 0 for u ≠ v
    Node("cor:unique-min", "unique minimality of the goal", ("T1.cor.unique_min",),
         ("thm:t1-app",)),                           # positive definiteness, T1(a)
    Node("cor:compat", "compatibility of the training supervision", ("T1.cor.compat",)),
    Node("rem:statlyap", "statistical Lyapunov property (rollout descent)",
         ("T1.empirical.descent",), ("thm:t1-app", "lem:advance", "lem:martingale")),
    # δ-closure (sec:delta-closure)
    Node("prop:threestate", "three-state increments and δ factorisation",
         ("T5.delta.threestate", "T5.delta.closure"), ("thm:t1-app",)),  # T1(b), T1(c)
    Node("rem:delta-closure", "numerical δ closure, rival models, per-trajectory ratios",
         ("T5.delta.rivals", "T5.delta.per_traj", "T5.delta.wallcross"), ("prop:threestate",)),
    # T2 (sec:t2)
    Node("lem:filter", "two-filter fidelity",
         ("T2.filter.locality", "T2.filter.fidelity", "T2.filter.soundness")),
    Node("thm:t2", "T2: geodesic consistency", ("T2.consistency",),
         ("lem:deta", "lem:filter")),                # proof steps 1 and 3
    Node("cor:label", "consistency of radial labels", ("T2.label",), ("thm:t2",)),
    Node("app:regime", "operating point of the asymptotic bounds",
         ("T2.operating_point", "X.operating_point"), ("lem:filter",)),
    # T3 (sec:t3)
    Node("def:persist", "1D persistence (union-find, elder rule)", ("T3.persistence.exact",)),
    Node("app:detector-control", "persistence = prominence", ("T3.detector.prominence",),
         ("def:persist",)),
    Node("lem:noise-tail", "tail bound on noise valleys", ("T3.lem.noise_tail",)),
    Node("lem:gate-valley", "true gates are deep valleys", ("T3.lem.gate_valley",),
         ("lem:noise-tail",)),                       # "sampling term delegated to noise-tail"
    Node("lem:false-valley", "spurious valleys are shallow", (), ("lem:noise-tail",)),
    Node("lem:elbow", "the elbow falls into the gap", ("T3.lem.elbow",)),
    Node("rem:elbow-robust", "kneedle failure is conservative", ("T3.rem.elbow_conservative",),
         ("lem:elbow",)),
    Node("thm:t3-app", "T3: persistent-homology bottleneck certificate",
         ("T3.b.separation", "T3.c.cheeger", "T3.d.detection", "T3.e.js_channel"),
         ("lem:gate-valley", "lem:false-valley", "lem:noise-tail", "lem:elbow")),
    Node("rem:t3-constants", "calibrated constants of eq:sep; seed axis",
         ("T3.constants", "T3.seed_robustness"), ("lem:gate-valley", "lem:false-valley")),
    Node("lem:coord-stab", "stability under the radial coordinate", ("T3.lem.coord_stab",),
         ("thm:t2",)),                               # ε_r = ε_T2
    Node("rem:cascade", "cascading gates merge", ("T3.rem.cascade",), ("lem:gate-valley",)),
    Node("lem:mech-inv", "mechanism invariance of the certified gate set",
         ("T3.mechinv.e1", "T3.mechinv.swap", "T3.mechinv.live", "T3.mechinv.necessity"),
         ("thm:t3-app",)),                           # (a) = T3(b), (b) via T3(d)
    Node("app:h1", "multiscale persistent H1, winding-number route lock",
         ("T3.h1.annulus", "T3.h1.maze", "T3.h1.winding")),
    Node("sec:method-recursion", "recursive gate hierarchy", ("T3.hierarchy",), ("thm:t3-app",)),
    Node("app:layout", "layout perturbation: the carrier is the sole mediator",
         ("X.layout.N", "X.layout.AB")),
    Node("app:transfer", "frozen gate transfer across embodiments (tab:transfer)",
         ("X.transfer.frozen",), ("lem:mech-inv",)),
    # T4 (sec:t4)
    Node("lem:jac-bound", "Jacobian operator-norm bound", ("T4.lem.jac_bound",)),
    Node("thm:t4-second", "second-moment closure (P_eff)", ("T4.second_moment",),
         ("lem:jac-bound",)),
    Node("thm:t4", "T4: spectral gap ⇔ effective dimension",
         ("T4.a.rank", "T4.b.weyl", "T4.b.recovery"), ("thm:t4-second", "lem:jac-bound")),
    # T6 (sec:t6)
    Node("thm:t6", "T6: interface Wasserstein bound", ("T6.bound",)),
    Node("lem:rules", "transport costs of the frame-selection rules",
         ("T6.rules.ordering", "T6.velocity_block")),
    Node("cor:rollout", "success decreases with interface W1", ("T6.rules.success",),
         ("thm:t6", "lem:rules")),
    # T5 (sec:t5)
    Node("lem:anchor-cover", "covering bound for normal anchoring"),
    Node("lem:advance", "one-step progress", ("T5.lem.advance",),
         ("thm:t1-app", "cor:label")),               # T1(c) and the ε_T2 bridge
    Node("lem:martingale", "path-level martingale concentration", ("T5.lem.martingale",),
         ("thm:t6", "lem:anchor-cover")),            # δ̄ = per-state T6; κ sum
    Node("thm:t5", "T5: cascade convergence and success decomposition", ("T5.success",),
         ("lem:advance", "lem:martingale", "lem:anchor-cover", "thm:t2", "lem:filter")),
    Node("rem:t5-numeric", "measured constants of T5 (its premises p_anchor, π̄ > 0)",
         ("T5.p_anchor", "T5.net_progress")),
)

# --------------------------------------------------------------------------- tests

_VERDICT_ATTRS = ("PASS", "FAIL", "REFUTED", "INCONCLUSIVE", "SKIP")
_POSITIVE = frozenset({"PASS", "REFUTED", "INCONCLUSIVE"})  # a verdict that ran and was judged
_REGISTRY_NAMES = ("CLAIMS",)


@dataclass(frozen=True)
class TestRef:
    """One (test, claim, verdict) association found by :func:`scan_tests`."""
    node: str          # tests/test_t1.py::test_name
    line: int          # line of the associating statement
    verdict: str       # PASS / FAIL / REFUTED / SKIP


@dataclass
class TestIndex:
    """``refs[claim_id]`` = every association of that claim (see the module docstring)."""
    refs: dict[str, list[TestRef]] = field(default_factory=dict)
    files: list[str] = field(default_factory=list)
    tests: int = 0

    def negative(self, cid: str) -> list[str]:
        return sorted({r.node for r in self.refs.get(cid, ()) if r.verdict == "FAIL"})

    def positive(self, cid: str) -> list[str]:
        return sorted({r.node for r in self.refs.get(cid, ()) if r.verdict in _POSITIVE})


def _is_verdict(node: ast.AST) -> str | None:
    if isinstance(node, ast.Attribute) and node.attr in _VERDICT_ATTRS:
        v = node.value
        if (isinstance(v, ast.Name) and v.id == "Verdict") or \
                (isinstance(v, ast.Attribute) and v.attr == "Verdict"):
            return node.attr
    return None


def _direct_verdicts(node: ast.AST) -> set[str]:
    return {v for n in ast.walk(node) if (v := _is_verdict(n))}


def _called_names(node: ast.AST) -> set[str]:
    return {n.func.id for n in ast.walk(node)
            if isinstance(n, ast.Call) and isinstance(n.func, ast.Name)}


_SAFE_COND = (ast.Expression, ast.Compare, ast.BoolOp, ast.UnaryOp, ast.Attribute, ast.Name,
              ast.Constant, ast.Subscript, ast.Load, ast.And, ast.Or, ast.Not, ast.In,
              ast.NotIn, ast.Eq, ast.NotEq, ast.Is, ast.IsNot, ast.Lt, ast.LtE, ast.Gt,
              ast.GtE, ast.Tuple, ast.List, ast.Slice)


def _safe_str_call(node: ast.AST) -> bool:
    """``x.startswith("...")`` / ``x.endswith("...")`` with constant arguments."""
    return (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)
            and node.func.attr in ("startswith", "endswith") and not node.keywords
            and all(isinstance(a, ast.Constant) for a in node.args))


def _is_registry_expr(node: ast.AST) -> bool:
    """``CLAIMS`` / ``theorems.CLAIMS`` / ``load_claims()`` / ``theorems.load_claims()``."""
    if isinstance(node, ast.Name):
        return node.id in _REGISTRY_NAMES
    if isinstance(node, ast.Attribute):
        return node.attr in _REGISTRY_NAMES
    if isinstance(node, ast.Call) and not node.args:
        f = node.func
        return (isinstance(f, ast.Name) and f.id == "load_claims") or \
            (isinstance(f, ast.Attribute) and f.attr == "load_claims")
    return False


def _registry_comprehension(node: ast.AST, registry: ClaimRegistry | None) -> set[str] | None:
    """IDs of ``[c.id for c in CLAIMS if cond]`` evaluated against ``registry``."""
    if registry is None or not isinstance(node, (ast.ListComp, ast.SetComp, ast.GeneratorExp)):
        return None
    if len(node.generators) != 1:
        return None
    gen = node.generators[0]
    if not (isinstance(gen.target, ast.Name) and _is_registry_expr(gen.iter)):
        return None
    elt = node.elt
    if not (isinstance(elt, ast.Attribute) and elt.attr == "id" and isinstance(elt.value, ast.Name)
            and elt.value.id == gen.target.id):
        return None
    conds = []
    for cond in gen.ifs:
        expr = ast.Expression(cond)
        if not all(isinstance(n, _SAFE_COND) or _safe_str_call(n) for n in ast.walk(expr)):
            return None
        conds.append(compile(ast.fix_missing_locations(expr), "<parametrize>", "eval"))
    out = set()
    for c in registry:
        env = {gen.target.id: c}
        try:
            if all(eval(code, {"__builtins__": {}}, env) for code in conds):  # noqa: S307
                out.add(c.id)
        except Exception:  # noqa: BLE001 - an unevaluable filter binds nothing
            return None
    return out


class _Scanner:
    def __init__(self, known: set[str], registry: ClaimRegistry | None):
        self.known = known
        self.registry = registry

    def ids(self, node: ast.AST, bound: Mapping[str, set[str]]) -> set[str]:
        out: set[str] = set()
        for n in ast.walk(node):
            if isinstance(n, ast.Constant) and isinstance(n.value, str) and n.value in self.known:
                out.add(n.value)
            elif isinstance(n, ast.Name) and n.id in bound:
                out |= bound[n.id]
            elif (s := _registry_comprehension(n, self.registry)) is not None:
                out |= s
        return out


def _parametrize_bindings(func: ast.FunctionDef, sc: _Scanner,
                          module_bound: Mapping[str, set[str]]) -> dict[str, set[str]]:
    out: dict[str, set[str]] = {}
    for dec in func.decorator_list:
        if not (isinstance(dec, ast.Call) and isinstance(dec.func, ast.Attribute)
                and dec.func.attr == "parametrize" and len(dec.args) >= 2):
            continue
        names_node, values = dec.args[0], dec.args[1]
        if isinstance(names_node, ast.Constant) and isinstance(names_node.value, str):
            names = [s.strip() for s in names_node.value.split(",") if s.strip()]
        elif isinstance(names_node, (ast.List, ast.Tuple)):
            names = [e.value for e in names_node.elts if isinstance(e, ast.Constant)]
        else:
            continue
        found = sc.ids(values, module_bound)
        if found:
            for nm in names:
                out.setdefault(nm, set()).update(found)
    return out


def _simple_parts(stmt: ast.stmt) -> tuple[list[ast.AST], list[list[ast.stmt]]]:
    """(expressions evaluated by this statement itself, nested statement blocks)."""
    if isinstance(stmt, (ast.If, ast.While)):
        return [stmt.test], [stmt.body, stmt.orelse]
    if isinstance(stmt, (ast.For, ast.AsyncFor)):
        return [stmt.iter], [stmt.body, stmt.orelse]
    if isinstance(stmt, (ast.With, ast.AsyncWith)):
        return [i.context_expr for i in stmt.items], [stmt.body]
    if isinstance(stmt, ast.Try) or type(stmt).__name__ == "TryStar":
        return [], [stmt.body, *[h.body for h in stmt.handlers], stmt.orelse, stmt.finalbody]
    if isinstance(stmt, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
        return [], []          # nested definitions are not executed by the statement
    return [stmt], []


def _targets(t: ast.AST) -> list[str]:
    return [n.id for n in ast.walk(t) if isinstance(n, ast.Name)]


def _scan_function(func, node_id: str, sc: _Scanner, helpers: Mapping[str, set[str]],
                   module_bound: Mapping[str, set[str]], index: TestIndex) -> None:
    bound: dict[str, set[str]] = {k: set(v) for k, v in module_bound.items()}
    for name, ids in _parametrize_bindings(func, sc, module_bound).items():
        bound.setdefault(name, set()).update(ids)

    def visit(block: Sequence[ast.stmt]) -> None:
        for stmt in block:
            exprs, blocks = _simple_parts(stmt)
            if isinstance(stmt, (ast.For, ast.AsyncFor)):
                ids = sc.ids(stmt.iter, bound)
                if ids:
                    for nm in _targets(stmt.target):
                        bound.setdefault(nm, set()).update(ids)
            for e in exprs:
                ids = sc.ids(e, bound)
                verdicts = _direct_verdicts(e)
                for nm in _called_names(e):
                    verdicts |= helpers.get(nm, set())
                if ids and verdicts:
                    for cid in ids:
                        for v in verdicts:
                            index.refs.setdefault(cid, []).append(TestRef(node_id, stmt.lineno, v))
                if isinstance(e, (ast.Assign, ast.AnnAssign)) and e.value is not None and ids:
                    tgts = e.targets if isinstance(e, ast.Assign) else [e.target]
                    for t in tgts:
                        for nm in _targets(t):
                            bound.setdefault(nm, set()).update(ids)
            for b in blocks:
                visit(b)

    visit(func.body)


def scan_tests(tests_dir: Path | str | None = None, *, known: Iterable[str] = (),
               registry: ClaimRegistry | None = None) -> TestIndex:
    """Statically associate tests with claims (rule in the module docstring).

    ``known``: the claim IDs to look for (default: the registry's IDs); ``registry``
    evaluates ``[c.id for c in CLAIMS if ...]`` parametrisations."""
    tests_dir = Path(tests_dir) if tests_dir is not None else REPO_ROOT / "tests"
    known = set(known) or (set(registry.ids()) if registry is not None else set())
    sc = _Scanner(known, registry)
    files = sorted(p for p in tests_dir.glob("*.py") if p.name != "conftest.py")
    parsed = []
    for p in files:
        try:
            parsed.append((p, ast.parse(p.read_text(encoding="utf-8"), filename=str(p))))
        except SyntaxError:
            continue  # a test file that does not parse is pytest's problem, not ours
    # helpers: module-level non-test functions, verdicts to a fixed point
    local: dict[Path, dict[str, ast.FunctionDef]] = {}
    for p, tree in parsed:
        local[p] = {n.name: n for n in tree.body
                    if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef))
                    and not n.name.startswith("test")}
    verd: dict[tuple[Path, str], set[str]] = {(p, nm): _direct_verdicts(fn)
                                              for p, fns in local.items() for nm, fn in fns.items()}

    def resolve(p: Path) -> dict[str, set[str]]:
        out: dict[str, set[str]] = {}
        for (q, nm), v in verd.items():      # other files first, own file wins
            if q != p:
                out.setdefault(nm, set()).update(v)
        for (q, nm), v in verd.items():
            if q == p:
                out[nm] = set(v)
        return out

    changed = True
    while changed:
        changed = False
        for p, fns in local.items():
            table = resolve(p)
            for nm, fn in fns.items():
                extra = set().union(*(table.get(c, set()) for c in _called_names(fn))) \
                    if _called_names(fn) else set()
                if not extra <= verd[(p, nm)]:
                    verd[(p, nm)] |= extra
                    changed = True

    index = TestIndex(files=[str(p.relative_to(tests_dir.parent)) if p.is_relative_to(tests_dir.parent)
                             else str(p) for p, _ in parsed])
    for p, tree in parsed:
        rel = str(p.relative_to(tests_dir.parent)) if p.is_relative_to(tests_dir.parent) else p.name
        helpers = resolve(p)
        module_bound: dict[str, set[str]] = {}
        for n in tree.body:
            if isinstance(n, (ast.Assign, ast.AnnAssign)) and n.value is not None:
                ids = sc.ids(n.value, module_bound)
                if ids:
                    for t in (n.targets if isinstance(n, ast.Assign) else [n.target]):
                        for nm in _targets(t):
                            module_bound.setdefault(nm, set()).update(ids)
        for n in tree.body:
            if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef)) and n.name.startswith("test"):
                index.tests += 1
                _scan_function(n, f"{rel}::{n.name}", sc, helpers, module_bound, index)
            elif isinstance(n, ast.ClassDef) and n.name.startswith("Test"):
                for m in n.body:
                    if isinstance(m, (ast.FunctionDef, ast.AsyncFunctionDef)) and m.name.startswith("test"):
                        index.tests += 1
                        _scan_function(m, f"{rel}::{n.name}::{m.name}", sc, helpers,
                                       module_bound, index)
    return index


# --------------------------------------------------------------------------- static audit

#: problem kinds that fail the CI gate (``--check``, tests/test_audits.py)
GATE_KINDS = ("dangling_code", "no_negative_test")


@dataclass(frozen=True)
class Problem:
    kind: str        # dangling_code, no_negative_test, no_positive_test, missing_registry, ...
    subject: str     # claim ID, registry name, label
    message: str

    @property
    def gate(self) -> bool:
        return self.kind in GATE_KINDS


def _node_index(graph: Sequence[Node]) -> dict[str, str]:
    out = {}
    for n in graph:
        for cid in n.claims:
            out[cid] = n.label
    return out


def node_of(cid: str, graph: Sequence[Node] = PAPER_GRAPH) -> str:
    """The graph node of a claim: from the table, else the node of its longest dotted
    prefix in the table (``T2.filter.soundness.depth`` → ``lem:filter``), else
    ``group:<top>`` (``A.arith.tables`` → ``group:A``)."""
    idx = _node_index(graph)
    parts = cid.split(".")
    for n in range(len(parts), 0, -1):
        hit = idx.get(".".join(parts[:n]))
        if hit:
            return hit
    return f"group:{parts[0]}"


def _paper_labels() -> set[str] | None:
    from theorems.claims import SHARED_CLAIMS_MD
    paper = sorted((SHARED_CLAIMS_MD.parent / "paper").glob("*.txt"))
    if not paper:
        return None
    return set(re.findall(r"\\label\{([^}]+)\}", paper[0].read_text(encoding="utf-8")))


def audit_static(registry: ClaimRegistry, declared: Sequence[DeclaredClaim], *,
                 tests_dir: Path | None = None, registry_dir: Path | None = None,
                 graph: Sequence[Node] = PAPER_GRAPH,
                 out_of_scope: Mapping[str, str] = OUT_OF_SCOPE) -> dict:
    """Everything that can be audited without running a claim. Returns a JSON-able dict
    with ``claims`` (one row per declared or registered ID), ``registries``, ``problems``."""
    registry_dir = Path(registry_dir) if registry_dir is not None else REPO_ROOT / "registries"
    decl = {d.id: d for d in declared}
    from audits.runner import ordered_ids
    ids = ordered_ids(list(decl), registry.ids())
    index = scan_tests(tests_dir, known=set(ids), registry=registry)
    problems: list[Problem] = []
    rows = []
    for cid in ids:
        c = registry.get(cid)
        d = decl.get(cid)
        row: dict[str, Any] = {"id": cid, "declared": d is not None,
                               "kind": c.kind if c else (d.kind if d else ""),
                               "node": node_of(cid, graph)}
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
                                    f"{cid}: no test asserts Verdict.FAIL for it (rule: "
                                    f"audits/theorem_map.py docstring)"))
        if not row["positive_tests"]:
            problems.append(Problem("no_positive_test", cid,
                                    f"{cid}: no test asserts PASS/REFUTED for it (verify.py "
                                    f"runs it; pytest does not)"))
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
    readers: dict[str, list[str]] = {}
    for c in registry:
        if c.registry:
            readers.setdefault(c.registry, []).append(c.id)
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
    seen: dict[str, str] = {}
    for n in graph:
        if labels is not None and n.label not in labels:
            problems.append(Problem("unknown_label", n.label, f"PAPER_GRAPH: {n.label} is no label of the paper"))
        for u in n.uses:
            if u not in graph_labels:
                problems.append(Problem("graph_table", n.label, f"PAPER_GRAPH: {n.label} uses {u}, not a node"))
        for cid in n.claims:
            if cid not in decl and cid not in registry:
                problems.append(Problem("graph_table", n.label,
                                        f"PAPER_GRAPH: {n.label} lists {cid}, neither declared nor registered"))
            if cid in seen:
                problems.append(Problem("graph_table", n.label, f"PAPER_GRAPH: {cid} in {seen[cid]} and {n.label}"))
            seen[cid] = n.label
    for cid in decl:
        if cid not in seen:
            problems.append(Problem("graph_table", cid, f"{cid} (CLAIMS.md) is in no PAPER_GRAPH node"))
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
              graph: Sequence[Node] = PAPER_GRAPH) -> dict:
    """Graph nodes with counts and derived status (rule in the module docstring).

    ``verdicts``: claim ID → "PASS"/"FAIL"/"REFUTED"/"INCONCLUSIVE"/"SKIP"/"TODO" (e.g. from a
    ``verify.py --json`` file); None → every implemented claim counts as not run."""
    verdicts = dict(verdicts or {})
    rows = {r["id"]: r for r in static["claims"]}
    members: dict[str, list[str]] = {n.label: [] for n in graph}
    titles = {n.label: n.title for n in graph}
    uses: dict[str, set[str]] = {n.label: set(n.uses) for n in graph}
    for cid, r in rows.items():
        members.setdefault(r["node"], []).append(cid)
        titles.setdefault(r["node"], f"claims {r['node'][6:]}.* outside the paper's results"
                          if r["node"].startswith("group:") else r["node"])
        uses.setdefault(r["node"], set())
    # claim-level depends add node edges
    for cid, r in rows.items():
        for dep in r.get("depends", []):
            nd = node_of(dep, graph)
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

    cycles = _cycles({label: n["uses"] for label, n in nodes.items()})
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


def _cycles(edges: Mapping[str, Sequence[str]]) -> list[list[str]]:
    """Elementary cycles found by depth-first search (one per back edge); a proof
    dependency cycle means no node on it can ever count as checked."""
    out, state, stack = [], {}, []

    def visit(u):
        state[u] = 1
        stack.append(u)
        for v in edges.get(u, ()):
            if state.get(v) == 1:
                out.append(stack[stack.index(v):] + [v])
            elif v in edges and not state.get(v):
                visit(v)
        stack.pop()
        state[u] = 2

    for u in edges:
        if not state.get(u):
            visit(u)
    return out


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
