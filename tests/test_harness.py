"""The verification harness itself: verdicts, properties, registries, the CLI.

Every toy claim lives in an isolated ``ClaimRegistry`` (the global ``theorems.CLAIMS``
is never touched) and every file is written under ``tmp_path``.
"""
from __future__ import annotations

import json
import shutil
import subprocess
import sys
import textwrap
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from hypothesis import strategies as st

import verify
from audits import runner
from theorems import store
from theorems.claims import (REGISTRY, ClaimDeclarationError, ClaimRegistry, Context,
                             DeclaredClaim, Evidence, SkipClaim, Verdict, derive_verdict,
                             parse_claims_md, printed_tolerance, run_claim, select_ids,
                             to_jsonable, within)
from theorems.properties import run_property

from conftest import toy_registry_dir  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
ENVELOPE = ROOT / "registries" / "schemas" / store.ENVELOPE_SCHEMA_NAME



# --------------------------------------------------------------------------- fixtures


def _toy_values(x: float = 0.1 + 0.2) -> dict:
    return {"x": x, "shares": [0.378, 0.545, 0.077], "label": "toy"}


@pytest.fixture
def regdir(tmp_path) -> Path:
    """A registries directory with the real envelope schema and a 'toy' schema."""
    return toy_registry_dir(tmp_path)


@pytest.fixture
def ctx(tmp_path, regdir) -> Context:
    return Context(seed=0, mode="quick", registry_dir=regdir, cache_dir=tmp_path / "cache",
                   quiet=True)


def _write_toy(regdir: Path, values: dict | None = None) -> Path:
    prov = store.make_provenance(config={"n": 3}, seeds=[0, 1], data_sha256=None)
    return store.write_registry("toy", values or _toy_values(), prov,
                                {"shares[*]": {"atol": 1e-3, "rtol": 0.0}},
                                registry_dir=regdir)


def _square(x):
    return x * x


def _broken_square(x):
    return x * x + (x == 3)


def make_toy_registry() -> ClaimRegistry:
    reg = ClaimRegistry()

    @reg.claim("Z.toy.pass", kind="P", paper="thm:toy (a)", statement="squares are >= 0",
               code=("numpy.square",))
    def _pass(ctx, *, square=_square):
        out = run_property(st.integers(-100, 100), lambda x: (square(x) >= 0, {}), ctx=ctx,
                           max_examples=20)
        return Evidence(passed=out.passed, measured={"n": out.n_examples}, tried=out.tried,
                        counterexample=out.counterexample)

    @reg.claim("Z.toy.exact", kind="P", paper="thm:toy (b)", statement="square(x) == x*x")
    def _exact(ctx, *, square=_square):
        out = run_property(st.integers(-10, 10), lambda x: square(x) == x * x, ctx=ctx,
                           max_examples=50)
        return Evidence(passed=out.passed, measured=None, tried=out.tried,
                        counterexample=out.counterexample)

    @reg.claim("Z.toy.fail", kind="E", paper="thm:toy (c)", statement="always fails")
    def _fail(ctx):
        return Evidence(passed=False, measured=1.5, tried="1 trial", explanation="1.5 > 1")

    @reg.claim("Z.toy.refuted", kind="P", paper="thm:toy (d)", statement="all primes are odd",
               reference=0.0511, tolerance=printed_tolerance("0.0511"))
    def _refuted(ctx):
        return Evidence(passed=False, measured=0.0512, tried="pinned", refuted=True,
                        counterexample={"p": 2}, reference=0.0511,
                        tolerance=printed_tolerance("0.0511"),
                        agrees=within(0.0512, 0.0511, printed_tolerance("0.0511")))

    @reg.claim("Z.toy.skip", kind="E", paper="thm:toy (e)", statement="needs a GPU")
    def _skip(ctx):
        return Evidence.skip("no GPU here")

    @reg.claim("Z.toy.skip2", kind="E", paper="thm:toy (f)", statement="needs a module")
    def _skip2(ctx):
        ctx.require("no_such_module_xyz")
        return Evidence(passed=True, measured=None, tried="never")

    @reg.claim("Z.toy.raises", kind="E", paper="thm:toy (g)", statement="crashes")
    def _raises(ctx):
        raise ZeroDivisionError("toy crash")

    @reg.claim("Z.toy.agree", kind="A", paper="eq:toy", statement="0.0772*0.662 = 0.0511",
               reference=0.0511, tolerance=printed_tolerance("0.0511"),
               depends=("Z.toy.exact",))
    def _agree(ctx):
        v = 0.0772 * 0.662
        return Evidence(passed=True, measured=v, tried="1 product", reference=0.0511,
                        tolerance=printed_tolerance("0.0511"),
                        agrees=within(v, 0.0511, printed_tolerance("0.0511")))

    return reg


PASSING_IDS = ("Z.toy.pass", "Z.toy.exact", "Z.toy.refuted", "Z.toy.skip", "Z.toy.agree")


def _declared(reg: ClaimRegistry, extra: tuple[str, ...] = ("Z.toy.todo",)) -> list[DeclaredClaim]:
    return [DeclaredClaim(c.id, c.kind, c.statement) for c in reg] + \
        [DeclaredClaim(i, "E", "not written yet") for i in extra]


# --------------------------------------------------------------------------- verdicts


def test_verdict_derivation_on_toy_claims(ctx):
    reg = make_toy_registry()
    got = {c.id: run_claim(c, ctx) for c in reg}
    assert got["Z.toy.pass"].verdict is Verdict.PASS
    assert got["Z.toy.pass"].evidence.tried == "20 hypothesis examples"
    assert got["Z.toy.fail"].verdict is Verdict.FAIL
    assert got["Z.toy.refuted"].verdict is Verdict.REFUTED
    assert got["Z.toy.skip"].verdict is Verdict.SKIP
    assert got["Z.toy.skip2"].verdict is Verdict.SKIP
    assert "no_such_module_xyz" in got["Z.toy.skip2"].evidence.skip_reason
    assert got["Z.toy.agree"].agrees is True
    assert got["Z.toy.refuted"].agrees is False  # 0.0512 vs printed 0.0511
    # an exception is FAIL, with the traceback summary kept (never swallowed)
    r = got["Z.toy.raises"]
    assert r.verdict is Verdict.FAIL and not r.harness_error
    assert r.error == "ZeroDivisionError: toy crash"
    assert r.evidence.details["exception"] == "ZeroDivisionError"
    assert any("toy crash" in f or "_raises" in f for f in r.evidence.details["frames"])
    assert "ZeroDivisionError" in r.evidence.details["traceback"]


def test_derive_verdict_order():
    base = dict(measured=None, tried="x")
    assert derive_verdict(Evidence(passed=True, skip_reason="r", **base)) is Verdict.SKIP
    assert derive_verdict(Evidence(passed=False, refuted=True, **base)) is Verdict.REFUTED
    assert derive_verdict(Evidence(passed=True, **base)) is Verdict.PASS
    assert derive_verdict(Evidence(passed=False, **base)) is Verdict.FAIL
    assert str(Verdict.PASS) == "PASS" and Verdict("TODO") is Verdict.TODO


def test_malformed_evidence_is_fail(ctx):
    reg = ClaimRegistry()

    @reg.claim("Z.bad.nocex", kind="P", paper="x", statement="refuted without counterexample")
    def _a(ctx):
        return Evidence(passed=False, measured=None, tried="1", refuted=True)

    @reg.claim("Z.bad.type", kind="P", paper="x", statement="returns a bool")
    def _b(ctx):
        return True

    @reg.claim("Z.bad.both", kind="P", paper="x", statement="passed and refuted")
    def _c(ctx):
        return Evidence(passed=True, measured=None, tried="1", refuted=True, counterexample=1)

    for c in reg:
        r = run_claim(c, ctx)
        assert r.verdict is Verdict.FAIL, c.id
        assert r.error
    assert "counterexample" in run_claim(reg["Z.bad.nocex"], ctx).error


def test_override_injects_broken_implementation(ctx):
    reg = make_toy_registry()
    assert run_claim("Z.toy.exact", ctx, registry=reg).verdict is Verdict.PASS
    broken = run_claim("Z.toy.exact", ctx, registry=reg, square=_broken_square)
    assert broken.verdict is Verdict.FAIL
    assert broken.evidence.counterexample == 3
    with pytest.raises(TypeError, match="unknown override"):
        run_claim("Z.toy.exact", ctx, registry=reg, sqaure=_broken_square)  # misspelt


def test_unresolvable_code_path_is_fail(ctx):
    reg = ClaimRegistry()

    @reg.claim("Z.code.bad", kind="P", paper="x", statement="s",
               code=("numpy.linalg.no_such_function",))
    def _a(ctx):
        return Evidence(passed=True, measured=None, tried="1")

    r = run_claim(reg["Z.code.bad"], ctx)
    assert r.verdict is Verdict.FAIL and "no_such_function" in r.error


def test_registry_error_inside_check_is_harness_error(ctx):
    reg = ClaimRegistry()

    @reg.claim("Z.reg.missing", kind="R", paper="x", statement="s", registry="toy")
    def _a(ctx):
        ctx.read_registry("toy")
        return Evidence(passed=True, measured=None, tried="1")

    r = run_claim(reg["Z.reg.missing"], ctx)
    assert r.verdict is Verdict.FAIL and r.harness_error
    assert "python verify.py --regenerate toy" in r.error


def test_declaration_errors():
    reg = ClaimRegistry()

    @reg.claim("Z.dup.a", kind="P", paper="x", statement="s")
    def first(ctx):
        return None

    with pytest.raises(ClaimDeclarationError, match="duplicate claim ID"):
        @reg.claim("Z.dup.a", kind="P", paper="x", statement="s")
        def second(ctx):
            return None

    with pytest.raises(ClaimDeclarationError, match="kind"):
        reg.claim("Z.k.a", kind="Q", paper="x", statement="s")
    with pytest.raises(ClaimDeclarationError, match="not of the form"):
        reg.claim("lower case", kind="P", paper="x", statement="s")
    with pytest.raises(ClaimDeclarationError, match="one non-empty line"):
        reg.claim("Z.k.b", kind="P", paper="x", statement="two\nlines")
    with pytest.raises(ClaimDeclarationError, match="tolerance"):
        reg.claim("Z.k.c", kind="A", paper="x", statement="s", reference=1.0)
    with pytest.raises(ClaimDeclarationError, match="keyword-only"):
        @reg.claim("Z.k.d", kind="P", paper="x", statement="s")
        def positional_override(ctx, impl=None):
            return None
    with pytest.raises(ClaimDeclarationError, match="sequences"):
        reg.claim("Z.k.e", kind="P", paper="x", statement="s", code="topogates.metric")
    assert reg.ids() == ["Z.dup.a"]
    assert reg.problems() == []
    reg2 = make_toy_registry()
    assert reg2.problems() == []

    @reg2.claim("Z.dep.bad", kind="P", paper="x", statement="s", depends=("Z.nowhere.x",))
    def dep(ctx):
        return None

    assert reg2.problems() == ["Z.dep.bad: depends on unknown claim 'Z.nowhere.x'"]


def test_toy_registries_do_not_touch_the_global_one():
    make_toy_registry()
    assert not any(i.startswith("Z.") for i in REGISTRY.ids())


def test_context_rng_is_deterministic_and_tagged():
    state = np.random.get_state()[1].copy()
    a = Context(seed=3).rng("T1.data").random(4)
    b = Context(seed=3).rng("T1.data").random(4)
    c = Context(seed=4).rng("T1.data").random(4)
    d = Context(seed=3).rng("T1.other").random(4)
    assert np.array_equal(a, b) and not np.array_equal(a, c) and not np.array_equal(a, d)
    assert np.array_equal(state, np.random.get_state()[1])  # global RNG untouched
    assert Context(seed=3).seed_for("x") == Context(seed=3).seed_for("x") != Context(seed=3).seed_for("y")
    with pytest.raises(ValueError, match="mode"):
        Context(mode="fast")
    with pytest.raises(ValueError, match="seed"):
        Context(seed=-1)


def test_selection_patterns():
    ids = ["T1.b.lipschitz", "T1.cor.unique_min", "T10.x.y", "T3.lem.elbow",
           "T3.lem.noise_tail", "T3.rem.cascade", "T2.filter.fidelity", "T2.filter.fidelity.strict"]
    assert select_ids(ids, ["T1"]) == ["T1.b.lipschitz", "T1.cor.unique_min"]
    assert select_ids(ids, ["T3.lem.*"]) == ["T3.lem.elbow", "T3.lem.noise_tail"]
    assert select_ids(ids, ["T2.filter.fidelity"]) == ["T2.filter.fidelity", "T2.filter.fidelity.strict"]
    assert select_ids(ids, ["T1.b.lipschitz,T3.rem.cascade"]) == ["T1.b.lipschitz", "T3.rem.cascade"]
    assert select_ids(ids, ["t1"]) == []


def test_extra_ids_are_placed_next_to_their_parent():
    declared = ["T2.filter.locality", "T2.filter.fidelity", "T2.consistency", "T3.x.y"]
    got = runner.ordered_ids(declared, ["T2.filter.fidelity.strict", "T2.new.thing", "Q.z.z"])
    assert got == ["T2.filter.locality", "T2.filter.fidelity", "T2.filter.fidelity.strict",
                   "T2.consistency", "T2.new.thing", "T3.x.y", "Q.z.z"]


def test_parse_claims_md_handles_escaped_pipes():
    md = textwrap.dedent("""\
        ## T1 — x (`thm:t1-app`)
        | ID | kind | statement |
        |---|---|---|
        | T1.b.lipschitz | P | \\|r(u)−r(v)\\| ≤ d_G(u,v) |
        | T1.cor.compat | P/E | two |
        not a row | T9.x.y | P |
        """)
    rows = parse_claims_md(md)
    assert [r.id for r in rows] == ["T1.b.lipschitz", "T1.cor.compat"]
    assert rows[0].statement == "|r(u)−r(v)| ≤ d_G(u,v)" and rows[1].kind == "P/E"
    assert "thm:t1-app" in rows[0].section


def test_within_and_printed_tolerance():
    assert printed_tolerance("0.0511") == {"atol": pytest.approx(5e-5), "rtol": 0.0}
    assert printed_tolerance("7.1e-6")["atol"] == pytest.approx(5e-8)
    assert printed_tolerance("95.1%")["atol"] == pytest.approx(0.05)
    assert printed_tolerance("178")["atol"] == pytest.approx(0.5)
    assert within(0.0772 * 0.662, 0.0511, printed_tolerance("0.0511"))
    assert not within(0.0483, 0.0511, printed_tolerance("0.0511"))
    assert within([1.0, 2.0], [1.0, 2.05], {"atol": 0.1})
    assert not within([1.0], [1.0, 2.0], 1.0)
    assert within({"a": 1.0, "b": 5.0}, {"a": 1.01}, {"a": 0.02})
    assert within(105.0, 100.0, {"atol": 0, "rtol": 0.05})


# --------------------------------------------------------------------------- properties


def test_run_property_finds_and_shrinks_counterexample(ctx):
    out = run_property(st.integers(), lambda x: (x < 1000, {"x": x}), ctx=ctx, max_examples=200)
    assert not out.passed
    assert out.counterexample == 1000          # shrunk to the boundary
    assert out.info == {"x": 1000}
    assert out.n_examples > 1 and "falsified" in out.tried

    out = run_property(st.lists(st.integers(0, 100)), lambda xs: sum(xs) < 150, ctx=ctx,
                       max_examples=200)
    assert not out.passed and sum(out.counterexample) == 150 and len(out.counterexample) <= 2


def test_run_property_counts_examples_of_a_true_property(ctx):
    out = run_property(st.integers(), lambda x: (x * x >= 0, {}), ctx=ctx, max_examples=73)
    assert out.passed and out.n_examples == 73 and out.counterexample is None
    assert out.tried == "73 hypothesis examples"


def test_run_property_assertion_and_crash_styles(ctx):
    def asserting(x):
        assert x != 7, f"x={x}"

    out = run_property(st.integers(0, 20), asserting, ctx=ctx, max_examples=200)
    assert not out.passed and out.counterexample == 7 and "AssertionError" in out.message

    def crashing(x):
        if x > 10:
            raise ValueError(f"boom {x}")
        return True

    out = run_property(st.integers(), crashing, ctx=ctx, max_examples=200)
    assert not out.passed and out.counterexample == 11 and out.message.startswith("ValueError")

    out = run_property(st.integers().filter(lambda x: False), lambda x: True, ctx=ctx)
    assert not out.passed and "unsatisfiable" in out.message


def test_run_property_pinned_examples_run_first(ctx):
    seen = []

    def prop(x):
        seen.append(x)
        return x != -12345

    out = run_property(st.integers(0, 10), prop, ctx=ctx, max_examples=10, examples=(-12345,))
    assert seen[0] == -12345 and not out.passed and out.counterexample == -12345
    seen.clear()
    out = run_property(st.integers(0, 10), prop, ctx=ctx, max_examples=10, examples=(-1, -2))
    assert seen[:2] == [-1, -2] and out.passed and out.n_pinned == 2


def test_run_property_numpy_counterexample_is_jsonable(ctx):
    from hypothesis.extra import numpy as hnp
    strat = hnp.arrays(np.float64, 3, elements=st.floats(-10, 10))
    out = run_property(strat, lambda a: (bool(a.sum() < 5), {"sum": a.sum()}), ctx=ctx,
                       max_examples=200)
    assert not out.passed
    assert isinstance(out.counterexample, list) and len(out.counterexample) == 3
    assert isinstance(out.raw_counterexample, np.ndarray)
    json.dumps(out.counterexample), json.dumps(out.info)


def _record(strategy, ctx, n=25):
    seen = []
    run_property(strategy, lambda x: seen.append(x) is None, ctx=ctx, max_examples=n,
                 tag="seed-test")
    return seen


def test_run_property_is_deterministic_and_seed_dependent(tmp_path):
    strat = st.integers(0, 10**9)
    c0, c1 = Context(seed=0, quiet=True), Context(seed=1, quiet=True)
    a, b, c = _record(strat, c0), _record(strat, c0), _record(strat, c1)
    assert a == b                      # same seed: the same examples, in order
    assert a != c                      # --seed changes the draws
    assert len(set(a) - set(c)) > 5


def test_run_property_example_budget_resolution(ctx):
    def count(c, arg=None):
        n = [0]
        run_property(st.integers(), lambda x: n.__setitem__(0, n[0] + 1) is None, ctx=c,
                     max_examples=arg)
        return n[0]

    assert count(Context(profile="dev", quiet=True)) == 30        # profile
    assert count(Context(profile="dev", quiet=True), arg=12) == 12  # claim's own budget
    assert count(Context(profile="dev", max_examples=7, quiet=True), arg=12) == 7  # CLI override


def test_to_jsonable():
    @dataclass(frozen=True)
    class P:
        a: np.ndarray
        b: float

    got = to_jsonable({"arr": np.arange(3, dtype=np.int32), "f32": np.float32(0.1),
                       "nan": float("nan"), "inf": -np.inf, "t": (1, 2), "s": {3, 1},
                       "dc": P(np.eye(2), 0.5), 3: np.bool_(True), "p": Path("/x")})
    assert got == {"arr": [0, 1, 2], "f32": float(np.float32(0.1)), "nan": "nan", "inf": "-inf",
                   "t": [1, 2], "s": [1, 3], "dc": {"a": [[1.0, 0.0], [0.0, 1.0]], "b": 0.5},
                   "3": True, "p": "/x"}
    assert json.loads(json.dumps(got)) == got
    x = 0.1 + 0.2
    assert json.loads(json.dumps(to_jsonable(x))) == x  # floats round-trip exactly


# --------------------------------------------------------------------------- registries


def test_write_read_roundtrip_and_manifest(regdir):
    path = _write_toy(regdir)
    text = path.read_text()
    assert text.endswith("\n") and text.isascii()
    doc = json.loads(text)
    assert store.canonical_dumps(doc) == text
    assert list(doc) == sorted(doc)
    assert "timestamp" not in text and "date" not in doc["provenance"]
    assert doc["values"]["x"] == 0.1 + 0.2            # exact float round-trip
    assert doc["provenance"]["packages"]["numpy"] == np.__version__
    reg = store.read_registry("toy", registry_dir=regdir)
    assert reg.values == _toy_values() and reg.tolerances["shares[*]"]["atol"] == 1e-3
    manifest = (regdir / store.MANIFEST_NAME).read_text()
    assert manifest == "".join(f"{store.file_sha256(regdir / rel)}  {rel}\n" for rel in
                               ("schemas/_envelope.schema.json", "schemas/toy.schema.json", "toy.json"))
    if shutil.which("sha256sum"):
        ok = subprocess.run(["sha256sum", "-c", store.MANIFEST_NAME], cwd=regdir,
                            capture_output=True, text=True)
        assert ok.returncode == 0, ok.stdout + ok.stderr


def test_two_regenerations_give_identical_bytes(ctx):
    reg = ClaimRegistry()

    @reg.registry_writer("toy")
    def toy_writer(ctx):
        data = ctx.cached("toy-data", {"n": 50, "seed": 11},
                          lambda: {"x": np.random.default_rng(11).normal(size=50)})
        return store.RegistryPayload(
            values={"x": float(data.arrays["x"].mean()), "shares": data.arrays["x"][:3],
                    "label": "toy"},
            config={"n": 50}, seeds=[11], data_sha256={"toy-data": data.sha256},
            tolerances={"x": {"atol": 1e-12, "rtol": 0.0}})

    first = store.regenerate(None, ctx, registry=reg)
    b1 = (ctx.registry_dir / "toy.json").read_bytes()
    m1 = (ctx.registry_dir / store.MANIFEST_NAME).read_bytes()
    shutil.rmtree(ctx.cache_dir)                   # regenerate the data too
    second = store.regenerate(["toy"], ctx, registry=reg)
    assert (ctx.registry_dir / "toy.json").read_bytes() == b1
    assert (ctx.registry_dir / store.MANIFEST_NAME).read_bytes() == m1
    assert first == second
    # the R-claim pattern: recompute and compare with the frozen values
    cmp = store.check_against_registry("toy", ctx, registry=reg)
    assert cmp.diff.ok and cmp.config_matches and cmp.data_matches
    assert verify.main(["--check", "--registry-dir", str(ctx.registry_dir)], registry=reg,
                       declared=[]) == 0


def test_write_rejects_schema_violation_without_touching_files(regdir):
    path = _write_toy(regdir)
    before = path.read_bytes(), (regdir / store.MANIFEST_NAME).read_bytes()
    bad = {**_toy_values(), "shares": ["a lot"]}
    with pytest.raises(store.RegistryError) as ei:
        _write_toy(regdir, bad)
    assert ei.value.json_path == "$.values.shares[0]" and ei.value.path == path
    assert "toy.json" in str(ei.value) and "$.values.shares[0]" in str(ei.value)
    with pytest.raises(store.RegistryError, match=r"non-finite"):
        _write_toy(regdir, {**_toy_values(), "x": float("nan")})
    with pytest.raises(store.RegistryError, match=r"provenance"):
        store.write_registry("toy", _toy_values(), {"config": {}}, registry_dir=regdir)
    with pytest.raises(store.RegistryError, match="missing schema"):
        store.write_registry("other", _toy_values(),
                             store.make_provenance(config={}, seeds=[]), registry_dir=regdir)
    assert (path.read_bytes(), (regdir / store.MANIFEST_NAME).read_bytes()) == before
    assert not (regdir / "other.json").exists()
    assert not [p for p in regdir.iterdir() if p.name.endswith(".tmp")]


def test_read_registry_errors_name_file_and_field(regdir):
    with pytest.raises(store.RegistryError, match=r"python verify.py --regenerate toy"):
        store.read_registry("toy", registry_dir=regdir)
    path = _write_toy(regdir)
    good = path.read_bytes()

    path.write_bytes(good[: len(good) // 2])                       # truncated
    with pytest.raises(store.RegistryError) as ei:
        store.read_registry("toy", registry_dir=regdir)
    assert ei.value.path == path and ei.value.json_path == "$" and "invalid JSON" in ei.value.message

    doc = json.loads(good)
    doc["values"]["x"] = "oops"                                     # schema violation
    path.write_text(store.canonical_dumps(doc))
    with pytest.raises(store.RegistryError) as ei:
        store.read_registry("toy", registry_dir=regdir)
    assert ei.value.json_path == "$.values.x"

    edited = good.replace(b'"label": "toy"', b'"label": "toz"')                 # label edit, still valid
    assert edited != good and len(edited) == len(good)
    path.write_bytes(edited)
    with pytest.raises(store.RegistryError, match="does not match") as ei:
        store.read_registry("toy", registry_dir=regdir)
    assert ei.value.path == path


def test_compare_reports_counts_errors_and_paths():
    expected = {"a": 1.0, "b": [1.0, 2.0, 3.0], "c": {"d": "x", "e": 0}, "gone": 1}
    actual = {"a": 1.05, "b": [1.0, 2.5, 3.0001], "c": {"d": "y", "e": 0}, "new": 2}
    tol = {"b[*]": {"atol": 1e-3, "rtol": 0.0}, "a": {"atol": 0.0, "rtol": 0.1}}
    d = store.compare(expected, actual, tol)
    paths = [m.path for m in d.mismatches]
    assert paths == ["$.b[1]", "$.c.d", "$.gone", "$.new"]
    assert d.n_differ == 4 and d.n_compared == 8
    assert d.max_abs == pytest.approx(0.5) and d.max_rel == pytest.approx(0.25)
    assert not d.ok and "$.b[1]" in d.summary()
    assert store.compare(expected, expected).ok
    assert store.compare({"x": [1, 2]}, {"x": [1]}).mismatches[0].reason == "length differs"
    assert store.compare({"x": float("nan")}, {"x": float("nan")}).ok
    assert not store.compare({"x": True}, {"x": 1}).ok
    assert store.compare({"x": 1.0}, {"x": 1.0 + 1e-9}, {"*": {"atol": 1e-6, "rtol": 0}}).ok
    assert len(store.compare({f"k{i}": i for i in range(30)}, {}, limit=5).mismatches) == 5


def test_check_all_reports_unread_and_missing(regdir):
    _write_toy(regdir)
    reg = ClaimRegistry()

    @reg.claim("Z.r.reads", kind="R", paper="x", statement="s", registry="absent")
    def _a(ctx):
        return None

    rep = store.check_all(regdir, claims=reg, writers=reg.writers)
    assert any("absent.json" in str(e) and "Z.r.reads" in str(e) for e in rep.errors)
    assert any("toy.json" in w and "no claim reads it" in w for w in rep.warnings)
    clean = store.check_all(regdir, claims=[], writers={})
    assert clean.ok and clean.registries == ["toy"]
    (regdir / "stray.json").write_text("{}\n")
    rep = store.check_all(regdir, claims=[], writers={})
    assert any("stray.json" in str(e) for e in rep.errors)


def test_committed_data_files_are_in_the_manifest(regdir):
    _write_toy(regdir)
    p = store.write_data_file("toy/edges.npy", b"\x00\x01", registry_dir=regdir)
    assert store.read_manifest(regdir)["data/toy/edges.npy"] == store.file_sha256(p)
    assert store.check_all(regdir, claims=[], writers={}).ok
    p.write_bytes(b"\x00\x02")
    rep = store.check_all(regdir, claims=[], writers={})
    assert any("edges.npy" in str(e) for e in rep.errors)


def test_cached_arrays(tmp_path):
    calls = []

    def compute():
        calls.append(1)
        return {"a": np.arange(5.0), "b": np.ones((2, 2), dtype=np.int8)}

    one = store.cached_arrays("d", {"n": 5}, compute, cache_dir=tmp_path)
    two = store.cached_arrays("d", {"n": 5}, compute, cache_dir=tmp_path)
    other = store.cached_arrays("d", {"n": 6}, compute, cache_dir=tmp_path)
    assert (one.hit, two.hit, other.hit) == (False, True, False) and len(calls) == 2
    assert one.sha256 == two.sha256 == store.arrays_sha256(compute())
    assert np.array_equal(two.arrays["b"], np.ones((2, 2)))
    one.path.write_bytes(b"corrupt")
    again = store.cached_arrays("d", {"n": 5}, compute, cache_dir=tmp_path)
    assert not again.hit and again.sha256 == one.sha256


# --------------------------------------------------------------------------- the CLI


def _main(capsys, argv, reg=None, declared=None):
    reg = reg if reg is not None else make_toy_registry()
    declared = declared if declared is not None else _declared(reg)
    code = verify.main(argv, registry=reg, declared=declared)
    out, err = capsys.readouterr()
    return code, out, err


def _good_registry_dir(regdir):
    _write_toy(regdir)
    reg = ClaimRegistry()

    @reg.claim("Z.r.toy", kind="R", paper="x", statement="reads toy", registry="toy")
    def _a(ctx):
        doc = ctx.read_registry("toy")
        return Evidence(passed=True, measured=doc.values["x"], tried="1 registry")

    return reg


def test_cli_check_detects_one_byte_edit(capsys, regdir):
    reg = _good_registry_dir(regdir)
    code, out, err = _main(capsys, ["--check", "--registry-dir", str(regdir)], reg)
    assert code == 0 and "0 errors" in out
    path = regdir / "toy.json"
    data = bytearray(path.read_bytes())
    i = data.index(b"0.378")
    data[i + 4] = ord("9")                                  # 0.378 -> 0.379
    path.write_bytes(bytes(data))
    code, out, err = _main(capsys, ["--check", "--registry-dir", str(regdir)], reg)
    assert code == 2
    assert "toy.json" in err and "does not match" in err and "MANIFEST.sha256" in err
    # running the claims against the tampered registry is also exit 2
    code, out, err = _main(capsys, ["--all", "--registry-dir", str(regdir)], reg)
    assert code == 2 and "toy.json" in err


@pytest.mark.parametrize("damage", ["truncate", "schema"])
def test_cli_check_truncated_or_invalid_names_file_and_path(capsys, regdir, damage):
    reg = _good_registry_dir(regdir)
    path = regdir / "toy.json"
    if damage == "truncate":
        path.write_bytes(path.read_bytes()[:-40])
        want = "$: invalid JSON"
    else:
        doc = json.loads(path.read_text())
        doc["values"]["shares"] = []                         # minItems 1
        path.write_text(store.canonical_dumps(doc))
        want = "$.values.shares"
    before = path.read_bytes(), (regdir / store.MANIFEST_NAME).read_bytes()
    code, out, err = _main(capsys, ["--check", "--registry-dir", str(regdir)], reg)
    assert code == 2 and "toy.json" in err and want in err
    code, out, err = _main(capsys, ["--quick", "--registry-dir", str(regdir)], reg)
    assert code == 2 and want in err
    assert (path.read_bytes(), (regdir / store.MANIFEST_NAME).read_bytes()) == before


def test_cli_run_exit_codes_table_and_summary(capsys, ctx):
    reg = make_toy_registry()
    base = ["--registry-dir", str(ctx.registry_dir), "--cache-dir", str(ctx.cache_dir)]
    code, out, err = _main(capsys, ["--all", *base], reg)
    assert code == 1                                        # Z.toy.fail and Z.toy.raises
    assert "PASS 3  FAIL 2  REFUTED 1  INCONCLUSIVE 0  SKIP 2  TODO 1" in out
    assert "paper numbers: agrees 1, differs 1" in out
    assert "Z.toy.todo" in out and "TODO" in out
    assert "[1/8] Z.toy.pass PASS" in err and "20 hypothesis examples" in err
    assert "ZeroDivisionError: toy crash" in err
    # only non-failing claims: REFUTED, SKIP, TODO and 'differs' do not fail
    code, out, err = _main(capsys, ["--quick", *base, *sum((["--only", i] for i in PASSING_IDS), []),
                                    "--only", "Z.toy.todo"], reg)
    assert code == 0 and "PASS 3  FAIL 0  REFUTED 1  INCONCLUSIVE 0  SKIP 1  TODO 1" in out
    assert "differs" in out and "agrees" in out
    code, out, err = _main(capsys, ["--only", "Z.toy.fail", *base], reg)
    assert code == 1 and "FAIL 1" in out and "Z.toy.pass" not in out


def test_cli_all_with_no_claims_is_all_todo(capsys, ctx):
    declared = [DeclaredClaim("T1.a.b", "P"), DeclaredClaim("T2.c.d", "E")]
    code, out, err = _main(capsys, ["--all", "--registry-dir", str(ctx.registry_dir)],
                           ClaimRegistry(), declared)
    assert code == 0 and "PASS 0  FAIL 0  REFUTED 0  INCONCLUSIVE 0  SKIP 0  TODO 2" in out


def test_cli_list_only_and_unknown_pattern(capsys, ctx):
    reg = make_toy_registry()
    code, out, err = _main(capsys, ["--list"], reg)
    assert code == 0
    for c in reg:
        assert c.id in out
    assert "Z.toy.todo" in out and "TODO" in out and "implemented" in out
    code, out, err = _main(capsys, ["--list", "--json"], reg)
    items = json.loads(out)
    assert code == 0 and {i["id"] for i in items} == set(reg.ids()) | {"Z.toy.todo"}
    assert {i["status"] for i in items} == {"implemented", "TODO"}
    code, out, err = _main(capsys, ["--list", "--only", "Z.toy.s*"], reg)
    assert code == 0 and "Z.toy.skip2" in out and "Z.toy.pass" not in out
    code, out, err = _main(capsys, ["--only", "Z.nope", "--registry-dir", str(ctx.registry_dir)], reg)
    assert code == 2 and "Z.nope" in err and "matches no claim ID" in err
    code, out, err = _main(capsys, ["--list", "--only", "T9"], reg)
    assert code == 2
    code, out, err = _main(capsys, [], reg)
    assert code == 2 and "nothing to do" in err
    code, out, err = _main(capsys, ["--all", "--profile", "nope"], reg)
    assert code == 2 and "nope" in err


def test_cli_json_and_report(capsys, ctx, tmp_path):
    reg = make_toy_registry()
    jpath, rdir = tmp_path / "out" / "results.json", tmp_path / "report"
    code, out, err = _main(capsys, ["--quick", "--registry-dir", str(ctx.registry_dir),
                                    "--json", str(jpath), "--report", str(rdir), "--seed", "5"], reg)
    assert code == 1
    doc = json.loads(jpath.read_text())
    assert doc["seed"] == 5 and doc["exit_code"] == 1 and doc["mode"] == "quick"
    assert doc["summary"]["verdicts"]["FAIL"] == 2
    by_id = {r["id"]: r for r in doc["results"]}
    assert by_id["Z.toy.refuted"]["counterexample"] == {"p": 2}
    assert by_id["Z.toy.raises"]["error"] == "ZeroDivisionError: toy crash"
    assert by_id["Z.toy.todo"]["verdict"] == "TODO"
    md = (rdir / "report.md").read_text()
    assert "| `Z.toy.pass` |" in md and "## Details" in md and "toy crash" in md
    assert "PASS | FAIL | REFUTED | INCONCLUSIVE | SKIP | TODO" in md
    assert json.loads((rdir / "results.json").read_text())["summary"] == doc["summary"]


def test_cli_regenerate(capsys, ctx):
    reg = ClaimRegistry()

    @reg.registry_writer("toy")
    def toy_writer(ctx):
        return {"values": _toy_values(), "config": {"n": 1}, "seeds": [0]}

    @reg.claim("Z.r.toy", kind="R", paper="x", statement="frozen toy agrees", registry="toy")
    def _r(ctx):
        cmp = store.check_against_registry("toy", ctx, registry=reg)
        return Evidence(passed=cmp.diff.ok, measured=cmp.diff.to_json(), tried="1 recompute",
                        control={"what": "an edited copy", "result": "rejected", "discriminates": True})

    base = ["--registry-dir", str(ctx.registry_dir), "--cache-dir", str(ctx.cache_dir)]
    code, out, err = _main(capsys, ["--check", *base], reg, [])
    assert code == 2 and "python verify.py --regenerate toy" in err   # missing registry
    code, out, err = _main(capsys, ["--regenerate", *base], reg, [])
    assert code == 0 and "toy.json" in out
    code, out, err = _main(capsys, ["--check", *base], reg, [])
    assert code == 0
    code, out, err = _main(capsys, ["--all", *base], reg, [])
    assert code == 0 and "PASS 1" in out
    code, out, err = _main(capsys, ["--regenerate", "nope", *base], reg, [])
    assert code == 2 and "nope" in err


def test_cli_parallel_jobs(capsys, tmp_path, ctx, monkeypatch):
    mod = tmp_path / "toy_claims_mod.py"
    mod.write_text(textwrap.dedent("""\
        from theorems.claims import ClaimRegistry, Evidence
        REG = ClaimRegistry(source="toy_claims_mod:REG")

        @REG.claim("Z.par.a", kind="E", paper="x", statement="a")
        def a(ctx):
            return Evidence(passed=True, measured=ctx.rng("a").integers(100), tried="1",
                            control={"what": "w", "result": "r", "discriminates": True})

        @REG.claim("Z.par.b", kind="E", paper="x", statement="b")
        def b(ctx):
            return Evidence(passed=False, measured=ctx.seed, tried="1")
        """))
    monkeypatch.syspath_prepend(str(tmp_path))
    import importlib
    m = importlib.import_module("toy_claims_mod")
    jpath = tmp_path / "par.json"
    code, out, err = _main(capsys, ["--all", "-j", "2", "--seed", "4", "--json", str(jpath),
                                    "--registry-dir", str(ctx.registry_dir)], m.REG, [])
    assert code == 1 and "PASS 1  FAIL 1" in out
    res = {r["id"]: r for r in json.loads(jpath.read_text())["results"]}
    assert res["Z.par.b"]["measured"] == 4
    assert res["Z.par.a"]["measured"] == int(Context(seed=4).rng("a").integers(100))


def test_verify_script_lists_every_declared_claim():
    """The real CLI, as a script: every ID of the inventory is listed."""
    from theorems.claims import declared_claim_ids
    proc = subprocess.run([sys.executable, str(ROOT / "verify.py"), "--list", "--json"],
                          capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert proc.returncode == 0, proc.stderr
    listed = {i["id"] for i in json.loads(proc.stdout)}
    assert set(declared_claim_ids()) <= listed


def test_missing_dependency_inside_a_check_is_exit_2(capsys, ctx):
    reg = ClaimRegistry()

    @reg.claim("Z.dep.torch", kind="P", paper="x", statement="needs an absent module")
    def _a(ctx):
        import no_such_module_abc  # noqa: F401
        return Evidence(passed=True, measured=None, tried="1")

    code, out, err = _main(capsys, ["--all", "--registry-dir", str(ctx.registry_dir)], reg, [])
    assert code == 2 and "no_such_module_abc" in err


def test_theorem_module_import_error_is_raised_not_skipped(capsys, tmp_path, monkeypatch):
    import theorems
    (tmp_path / "broken_theorem_mod.py").write_text("raise RuntimeError('broken on import')\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr(theorems, "THEOREM_MODULES",
                        ("theorems.t_not_written_yet", "broken_theorem_mod"))
    monkeypatch.setitem(theorems._state, "loaded", None)
    with pytest.raises(RuntimeError, match="broken on import"):
        theorems.load_claims()
    code = verify.main(["--list"])
    out, err = capsys.readouterr()
    assert code == 2 and "broken_theorem_mod.py" in err and "broken on import" in err
    monkeypatch.setattr(theorems, "THEOREM_MODULES", ("theorems.t_not_written_yet",))
    assert theorems.load_claims() is REGISTRY and theorems.loaded_modules() == ()


def test_cli_regenerate_a_keyerror_inside_a_writer_is_a_crash(capsys, ctx):
    """A KeyError raised by a writer's own code is a bug (exit 1 with its traceback), not
    the 'no such registry' usage error (exit 2) it was once reported as."""
    reg = ClaimRegistry()

    @reg.registry_writer("toy")
    def toy_writer(ctx):
        return {}["missing-key"]

    base = ["--registry-dir", str(ctx.registry_dir), "--cache-dir", str(ctx.cache_dir)]
    code, out, err = _main(capsys, ["--regenerate", *base], reg, [])
    assert code == 1 and "writer failed: KeyError" in err and "Traceback" in err
    code, out, err = _main(capsys, ["--regenerate", "nope", *base], reg, [])
    assert code == 2 and "no registry writer named" in err


# --------------------------------------------------------------------------- controls (issue 14)


def _control_registry() -> ClaimRegistry:
    reg = ClaimRegistry()
    ok = {"what": "the same check on shuffled labels", "result": {"passed": False}, "discriminates": True}
    blind = {"what": "the same check on shuffled labels", "result": {"passed": True}, "discriminates": False}

    def make(cid, kind, **ev):
        @reg.claim(cid, kind=kind, paper="thm:toy", statement=cid)
        def _check(ctx):
            return Evidence(measured=1.0, tried="1 trial", **ev)
        return _check

    make("Z.c.none", "E", passed=True)
    make("Z.c.blind", "E", passed=True, control=blind)
    make("Z.c.ok", "E", passed=True, control=ok)
    make("Z.c.prop", "P", passed=True)
    make("Z.c.regarith", "R/A", passed=True)
    make("Z.c.propemp", "P/E", passed=True, control=blind)
    make("Z.c.fail", "E", passed=False)
    make("Z.c.refuted", "E", passed=False, refuted=True, counterexample={"x": 1})
    make("Z.c.inc", "E", passed=True, inconclusive={"category": "premise", "reason": "gap too small"})
    return reg


def test_empirical_pass_needs_a_discriminating_control(ctx):
    """A PASS of an E/R claim must have been able to fail here: no control, or a control
    that does not discriminate, is INCONCLUSIVE (cannot discriminate), never PASS."""
    from theorems.claims import enforce_control, needs_control
    reg = _control_registry()
    got = {c.id: run_claim(c, ctx) for c in reg}
    v = {k: r.verdict for k, r in got.items()}
    assert v["Z.c.ok"] is Verdict.PASS and v["Z.c.prop"] is Verdict.PASS
    for cid in ("Z.c.none", "Z.c.blind", "Z.c.regarith", "Z.c.propemp"):
        assert v[cid] is Verdict.INCONCLUSIVE, cid
        inc = got[cid].evidence.inconclusive
        assert inc["category"] == "cannot_discriminate" and inc["enforced"] == "harness"
    assert "no control ran" in got["Z.c.none"].evidence.inconclusive["reason"]
    assert "shuffled labels" in got["Z.c.blind"].evidence.inconclusive["reason"]
    # never an upgrade, never a change of an accusation or of another middle verdict
    assert v["Z.c.fail"] is Verdict.FAIL and v["Z.c.refuted"] is Verdict.REFUTED
    assert got["Z.c.inc"].evidence.inconclusive == {"category": "premise", "reason": "gap too small"}
    assert [needs_control(k) for k in ("P", "A", "E", "R", "P/E", "R/A", "E/A")] == \
        [False, False, True, True, True, True, True]
    ev = Evidence(passed=True, measured=None, tried="x")
    assert enforce_control("P", ev) is ev
    # the JSON shows the enforced reason and the control
    js = got["Z.c.blind"].to_json()
    assert js["verdict"] == "INCONCLUSIVE" and js["control"]["discriminates"] is False


def test_revised_after_data_is_first_class(ctx):
    reg = ClaimRegistry()
    rev = {"what": "band 1.25 -> 1.5", "reason": "first run showed the node spacing"}

    @reg.claim("Z.r.field", kind="P", paper="thm:toy", statement="s")
    def _a(ctx):
        return Evidence(passed=True, measured=1, tried="1", revised_after_data=rev)

    @reg.claim("Z.r.details", kind="P", paper="thm:toy", statement="s")
    def _b(ctx):
        return Evidence(passed=True, measured=1, tried="1", details={"revised_after_data": [rev]})

    @reg.claim("Z.r.bad", kind="P", paper="thm:toy", statement="s")
    def _c(ctx):
        return Evidence(passed=True, measured=1, tried="1", revised_after_data={"what": "band"})

    a, b, c = (run_claim(reg[i], ctx) for i in ("Z.r.field", "Z.r.details", "Z.r.bad"))
    assert a.verdict is Verdict.PASS and a.to_json()["revised_after_data"] == rev
    assert b.evidence.revised_after_data == [rev]          # lifted from details
    assert c.verdict is Verdict.FAIL and "revised_after_data" in c.error


def test_run_property_ignores_constants_of_imported_modules(ctx, monkeypatch):
    """hypothesis mixes literal constants of the imported local modules into its draws,
    so a search depended on what else was imported (the t3_elbow pin differed in an xdist
    worker). run_property switches that off: a module constant that hypothesis would
    otherwise draw (simulated by its own hook) is never produced; without the switch it is."""
    import contextlib
    from hypothesis.internal.conjecture import providers as P
    from hypothesis.internal.constants_ast import Constants
    from theorems import properties as props
    magic = 0.7071067811865476
    monkeypatch.setattr(P, "_get_local_constants", lambda: Constants(floats={magic}))
    P.CONSTANTS_CACHE.cache.clear()

    def run():
        return run_property(st.floats(0.0, 1.0), lambda x: x != magic, ctx=ctx, max_examples=400)
    assert run().passed                                     # the module constant is not drawn
    monkeypatch.setattr(props, "without_local_constants", contextlib.nullcontext)
    P.CONSTANTS_CACHE.cache.clear()
    out = run()
    assert not out.passed and out.counterexample == magic   # hypothesis's default draws it
    P.CONSTANTS_CACHE.cache.clear()


# ------------------------------------------------------------------ dispatch order (issue 17)
def test_dispatch_order_is_longest_first_and_never_drops_a_claim(tmp_path):
    from audits import runner as R
    from theorems.claims import Result, Verdict
    @dataclass
    class _K:
        depends: tuple = ()
    rows = [R.Row(i, _K(), None) for i in ("a", "b", "c", "d")]
    assert [r.id for r in R.dispatch_order(rows, None)] == ["a", "b", "c", "d"]
    got = [r.id for r in R.dispatch_order(rows, {"c": 30.0, "a": 5.0, "x": 99.0})]
    assert got == ["c", "a", "b", "d"]               # timed longest first, untimed in row order
    # a chain's head inherits the chain's length: d (1 s) waits on b (2 s) -> b ranks 3 s
    rows = [R.Row("a", _K(), None), R.Row("b", _K(), None), R.Row("d", _K(("b",)), None)]
    pr = R.priorities(rows, {"a": 2.5, "b": 2.0, "d": 1.0})
    assert pr == {"a": 2.5, "b": 3.0, "d": 1.0}
    assert [r.id for r in R.dispatch_order(rows, {"a": 2.5, "b": 2.0, "d": 1.0})] == ["b", "a", "d"]
    cyc = [R.Row("p", _K(("q",)), None), R.Row("q", _K(("p",)), None)]
    assert set(R.priorities(cyc, {"p": 1.0, "q": 1.0})) == {"p", "q"}   # a cycle terminates
    assert R.read_timings(tmp_path) == {}
    (tmp_path / R.TIMINGS_NAME).write_text("not json")
    assert R.read_timings(tmp_path) == {}            # unreadable: ignored, never an error

    @dataclass
    class _C:
        id: str
    res = [Result(_C("a"), Verdict.PASS, None, 1.25), Result(_C("b"), Verdict.FAIL, None, 7.0)]
    R.write_timings(tmp_path, res, mode="all")
    assert R.read_timings(tmp_path) == {"a": 1.25, "b": 7.0}
    R.write_timings(tmp_path, [Result(_C("a"), Verdict.PASS, None, 2.0)], mode="quick")
    assert R.read_timings(tmp_path) == {"a": 1.25, "b": 7.0}   # quick seconds kept apart
    assert R.read_timings(tmp_path, "quick") == {"a": 2.0}


def test_default_jobs_is_one_per_core_for_a_long_run_and_one_for_a_short_one(monkeypatch):
    import verify as V
    monkeypatch.setattr(V.os, "cpu_count", lambda: 2)
    assert V.auto_jobs(71) == 2 and V.auto_jobs(V.AUTO_JOBS_MIN_CLAIMS - 1) == 1
    monkeypatch.setattr(V.os, "cpu_count", lambda: 64)
    assert V.auto_jobs(71) == V.AUTO_JOBS_MAX
    monkeypatch.setattr(V.os, "cpu_count", lambda: None)
    assert V.auto_jobs(71) == 1


def test_pool_hands_a_claim_the_results_of_its_depends(capsys, tmp_path, ctx, monkeypatch):
    """-j 2: a claim that composes another's result (result_of) starts after it and reads the
    result the other worker computed; the composed claim's check runs once in the whole run
    (each run of it appends a line to a file)."""
    mod = tmp_path / "toy_dep_mod.py"
    log = tmp_path / "runs.txt"
    mod.write_text(textwrap.dedent(f"""\
        from theorems.claims import ClaimRegistry, Evidence, result_of
        REG = ClaimRegistry(source="toy_dep_mod:REG")

        @REG.claim("Z.dep.base", kind="E", paper="x", statement="base")
        def base(ctx):
            import os
            with open({str(log)!r}, "a") as f:
                f.write("base %d\\n" % os.getpid())
            return Evidence(passed=True, measured=41, tried="1",
                            control={{"what": "w", "result": "r", "discriminates": True}})

        @REG.claim("Z.dep.top", kind="E", paper="x", statement="top", depends=("Z.dep.base",))
        def top(ctx):
            import os
            with open({str(log)!r}, "a") as f:
                f.write("top %d\\n" % os.getpid())
            return Evidence(passed=True, measured=result_of("Z.dep.base", ctx).evidence.measured + 1,
                            tried="1", control={{"what": "w", "result": "r", "discriminates": True}})

        def _slow(ctx):
            import os, time
            with open({str(log)!r}, "a") as f:
                f.write("slow %d\\n" % os.getpid())
            time.sleep(3.0)
            return Evidence(passed=True, measured=0, tried="1",
                            control={{"what": "w", "result": "r", "discriminates": True}})
        REG.claim("Z.dep.slow1", kind="E", paper="x", statement="slow 1")(_slow)
        REG.claim("Z.dep.slow2", kind="E", paper="x", statement="slow 2")(_slow)
        """))
    # the queue (priorities from these timings): base and slow1 start; base ends at once and
    # its worker takes slow2, so top (ready now) runs in the *other* worker once slow1 ends:
    # it can only read base's result if the runner hands it over
    (tmp_path / "c").mkdir()
    (tmp_path / "c" / "claim_seconds.json").write_text(json.dumps(
        {"Z.dep.base": 9.0, "Z.dep.slow1": 8.0, "Z.dep.slow2": 7.0, "Z.dep.top": 0.1}))
    monkeypatch.syspath_prepend(str(tmp_path))
    import importlib
    m = importlib.import_module("toy_dep_mod")
    jpath = tmp_path / "dep.json"
    code, out, err = _main(capsys, ["--all", "-j", "2", "--json", str(jpath), "--cache-dir", str(tmp_path / "c"),
                                    "--registry-dir", str(ctx.registry_dir)], m.REG, [])
    assert code == 0, err
    res = {r["id"]: r for r in json.loads(jpath.read_text())["results"]}
    assert res["Z.dep.top"]["measured"] == 42
    runs = [line.split() for line in log.read_text().splitlines()]
    assert [r[0] for r in runs].count("base") == 1
    assert [r[0] for r in runs].index("top") > [r[0] for r in runs].index("base")   # started after it
    # the hand-over itself, in a process that never ran base: the worker remembers the
    # result it is given (a fabricated 100) and top composes it instead of running base
    from audits import runner as R
    from theorems import claims as C
    from theorems.claims import Evidence, Verdict
    monkeypatch.setattr(C, "_RESULT_MEMO", {})
    log.write_text("")
    wctx = Context(seed=0, mode="all", registry_dir=ctx.registry_dir, cache_dir=tmp_path / "c", quiet=True)
    given = ("Z.dep.base", Verdict.PASS, Evidence(passed=True, measured=100, tried="1",
                                                  control={"what": "w", "result": "r", "discriminates": True}),
             0.0, None, False, None)
    cid, verdict, ev, *_ = R._worker("toy_dep_mod:REG", "Z.dep.top", wctx, [given])
    assert (cid, verdict, ev.measured) == ("Z.dep.top", Verdict.PASS, 101)
    assert [line.split()[0] for line in log.read_text().splitlines()] == ["top"]
    monkeypatch.setattr(C, "_RESULT_MEMO", {})
    _, verdict, ev, *_ = R._worker("toy_dep_mod:REG", "Z.dep.top", wctx, [])
    assert verdict is Verdict.FAIL and ev.measured is None   # without it, this process has no base result
