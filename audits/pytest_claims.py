"""pytest plugin for claim tests: the ``claim`` marker, the ``ctx`` / ``must_fail``
fixtures, ``--claims`` selection, and the test index the theorem map is built from.

Registered by ``tests/conftest.py`` (``pytest_plugins``), not as a ``pytest11`` entry
point: an entry point would load into every pytest run of the environment.

The marker
----------
::

    @pytest.mark.claim("T1.b.lipschitz", expect="FAIL")
    def test_lipschitz_fails_on_a_wrong_radial(must_fail):
        must_fail("T1.b.lipschitz", radial_fn=broken)

    @pytest.mark.claim(param="cid", expect=("PASS", "REFUTED"))
    @pytest.mark.parametrize("cid", PROPERTY_CLAIMS)
    def test_property_claim(cid, ctx): ...

``expect`` is one verdict or a tuple of alternatives; ``param`` names a parametrize
argument that holds the claim ID. A test may carry several markers (one per
expectation). A test marked ``expect="FAIL"`` (FAIL as the only alternative) is a
**must-FAIL** (negative) test of its claims; any other expectation makes it a positive
test.

A marker is checked, not trusted: while a marked test runs, and while the fixtures it
uses are set up, every :func:`theorems.claims.run_claim` result is recorded
(:func:`theorems.claims.observe_runs`); a test that passes without having run each
marked claim (itself or through a fixture) to one of its expected verdicts fails with
the verdicts it did see. So the theorem map's "negative test of T1.b" means a
test that ran T1.b and saw FAIL, not a test that mentions both.

Options
-------
``--claims T3[,T5.delta]`` runs only tests marked with a claim equal to or below one of
the prefixes (dotted or fnmatch, as ``verify.py --claim``). ``--claims-index FILE``
writes every collected test's expectations to ``FILE`` (JSON; read by
:func:`audits.theorem_map.collect_tests`); with it, marker IDs are recorded as written
and checked by the theorem map's audit instead of here.
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

__all__ = ["VERDICTS", "MARKER", "expectations", "is_negative"]

VERDICTS = ("PASS", "FAIL", "REFUTED", "INCONCLUSIVE", "SKIP")
MARKER = "claim"
_BAD = pytest.StashKey[str]()
_EXPECT = pytest.StashKey[list]()


def pytest_addoption(parser):
    g = parser.getgroup("topogates claims")
    g.addoption("--claims", action="append", default=[], metavar="PREFIX",
                help="run only the tests of these claims (comma-separated or repeated; "
                     "dotted prefix or fnmatch, e.g. T3 or 'T5.delta.*')")
    g.addoption("--claims-index", metavar="FILE", default=None,
                help="write the claim expectations of the collected tests to FILE (JSON)")


def pytest_configure(config):
    config.addinivalue_line(
        "markers", "claim(*ids, expect=VERDICT|(VERDICT, ...), param=None): the test runs these "
                   "claims and sees one of the expected verdicts (expect='FAIL': a must-FAIL test)")
    config.addinivalue_line(
        "markers", "ctx(**context_kwargs, registries='repo'|'tmp'): settings of the ctx fixture")


def _alternatives(expect: Any) -> tuple[str, ...]:
    alts = (expect,) if isinstance(expect, str) else tuple(expect or ())
    if not alts or any(a not in VERDICTS for a in alts):
        raise ValueError(f"expect={expect!r}: one of {VERDICTS} or a tuple of them")
    return alts


def expectations(item) -> list[tuple[str, tuple[str, ...]]]:
    """``[(claim ID, expected verdicts), ...]`` of a collected test (ValueError on a
    malformed marker, naming it)."""
    out = []
    for m in item.iter_markers(MARKER):
        unknown = set(m.kwargs) - {"expect", "param"}
        if unknown:
            raise ValueError(f"@pytest.mark.claim: unknown argument(s) {sorted(unknown)}")
        ids = list(m.args)
        param = m.kwargs.get("param")
        if param is not None:
            spec = getattr(item, "callspec", None)
            if spec is None or param not in spec.params:
                raise ValueError(f"@pytest.mark.claim(param={param!r}): the test has no such "
                                 f"parametrize argument")
            ids.append(spec.params[param])
        if not ids or not all(isinstance(i, str) for i in ids):
            raise ValueError(f"@pytest.mark.claim{m.args}: needs claim ID strings")
        alts = _alternatives(m.kwargs.get("expect"))
        out += [(i, alts) for i in ids]
    return out


def is_negative(alts: tuple[str, ...]) -> bool:
    return tuple(alts) == ("FAIL",)


def _matches(cid: str, patterns: list[str]) -> bool:
    from theorems.claims import select_ids
    return bool(select_ids([cid], patterns))


def pytest_collection_modifyitems(session, config, items):
    index_mode = config.getoption("claims_index") is not None
    for it in items:
        try:
            it.stash[_EXPECT] = expectations(it)
        except ValueError as exc:
            it.stash[_BAD] = str(exc)
            it.stash[_EXPECT] = []
    marked = [it for it in items if it.stash[_EXPECT]]
    if marked and not index_mode:          # the registry is loaded only when a marker names it
        import theorems
        known = set(theorems.load_claims().ids())
        for it in marked:
            bad = sorted({cid for cid, _ in it.stash[_EXPECT] if cid not in known})
            if bad:
                it.stash[_BAD] = f"@pytest.mark.claim names unregistered claim(s) {bad}"
    patterns = [p for opt in config.getoption("claims") for p in opt.split(",") if p.strip()]
    if patterns:
        keep, drop = [], []
        for it in items:
            (keep if any(_matches(cid, patterns) for cid, _ in it.stash[_EXPECT]) else drop).append(it)
        if drop:
            config.hook.pytest_deselected(items=drop)
        items[:] = keep


def pytest_collection_finish(session):
    path = session.config.getoption("claims_index")
    if path is None:
        return
    rows = []
    for it in session.items:
        rows.append({"node": it.nodeid, "function": it.originalname if hasattr(it, "originalname") else it.name,
                     "error": it.stash.get(_BAD, None),
                     "claims": [{"id": cid, "expect": list(alts)} for cid, alts in it.stash.get(_EXPECT, [])]})
    Path(path).write_text(json.dumps({"format": "topogates-test-index/1", "tests": rows}, indent=1) + "\n",
                          encoding="utf-8")


def pytest_runtest_setup(item):
    bad = item.stash.get(_BAD, None)
    if bad:
        pytest.fail(f"{item.nodeid}: {bad}", pytrace=False)


#: results of the claims run while a fixture was set up, by fixture definition: a test
#: that receives a module fixture holding a claim's Result ran that claim too
_FIXTURE_RUNS: dict[int, list] = {}


@pytest.hookimpl(wrapper=True)
def pytest_fixture_setup(fixturedef, request):
    from theorems.claims import observe_runs
    with observe_runs() as seen:
        out = yield
    if fixturedef.scope == "function":     # set up anew for each test: only this setup's runs
        _FIXTURE_RUNS[id(fixturedef)] = list(seen)
    elif seen:
        _FIXTURE_RUNS.setdefault(id(fixturedef), []).extend(seen)
    return out


def _fixture_runs(item) -> list:
    info = getattr(item, "_fixtureinfo", None)
    if info is None:
        return []
    return [r for defs in info.name2fixturedefs.values() for fd in defs
            for r in _FIXTURE_RUNS.get(id(fd), ())]


@pytest.hookimpl(wrapper=True)
def pytest_runtest_call(item):
    exp = item.stash.get(_EXPECT, [])
    if not exp:
        return (yield)
    from theorems.claims import observe_runs
    with observe_runs() as seen:
        out = yield             # a failing test fails as itself; no second message
    ran: dict[str, list[str]] = {}
    for r in [*_fixture_runs(item), *seen]:
        ran.setdefault(r.id, []).append(r.verdict.value)
    unmet = [(cid, alts) for cid, alts in exp if not set(ran.get(cid, ())) & set(alts)]
    if unmet:
        lines = [f"{cid}: expected {' or '.join(alts)}, ran "
                 f"{', '.join(sorted(set(ran[cid]))) if cid in ran else 'never'}" for cid, alts in unmet]
        pytest.fail("@pytest.mark.claim not met (the marker must say what the test ran):\n  "
                    + "\n  ".join(lines), pytrace=False)
    return out


# --------------------------------------------------------------------------- fixtures

@pytest.fixture
def ctx(request, tmp_path):
    """A quiet quick-mode Context, seed 0, on the repository's registries (read only),
    with its data cache under ``tmp_path`` (nothing a test does reaches ``.cache/``).

    A module or test adjusts it with a marker: ``pytestmark = pytest.mark.ctx(max_examples=60)``;
    ``registries="tmp"`` gives it an empty registry directory under ``tmp_path`` instead."""
    from theorems.claims import REPO_ROOT, Context
    m = request.node.get_closest_marker("ctx")
    kw = dict(m.kwargs) if m is not None else {}
    regs = kw.pop("registries", "repo")
    if regs not in ("repo", "tmp"):
        raise ValueError(f"pytest.mark.ctx(registries={regs!r}): 'repo' or 'tmp'")
    return Context(**{"seed": 0, "mode": "quick", "quiet": True, "cache_dir": tmp_path,
                      "registry_dir": REPO_ROOT / "registries" if regs == "repo" else tmp_path, **kw})


@pytest.fixture
def must_fail(request):
    """``must_fail(claim_id, ctx=None, **overrides)``: run the claim with the broken
    overrides and assert FAIL (for a property or arithmetic claim, with its
    counterexample or error); returns the Result. ``ctx`` defaults to the ``ctx``
    fixture. Mark the test ``@pytest.mark.claim(claim_id, expect="FAIL")``."""
    from theorems.claims import Verdict, run_claim

    def run(claim_id: str, ctx=None, **overrides):
        c = ctx if ctx is not None else request.getfixturevalue("ctx")
        r = run_claim(claim_id, c, **overrides)
        ev = r.evidence
        assert r.verdict is Verdict.FAIL, (
            f"{claim_id} with {sorted(overrides)}: expected FAIL, got {r.verdict.value} "
            f"(measured {ev.measured if ev else None!r}; {r.error or (ev.explanation if ev else '')})")
        if set(r.claim.kinds) <= {"P", "A"}:      # a property or an arithmetic item fails on an example
            assert r.error or (ev is not None and ev.counterexample is not None), (
                f"{claim_id}: FAIL without a counterexample or an error")
        return r

    return run
