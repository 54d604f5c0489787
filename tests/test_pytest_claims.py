"""The claim plugin (audits/pytest_claims.py): markers are checked facts, --claims selects,
the shared fixtures work, and a marker naming no claim fails."""
from __future__ import annotations

import textwrap


pytest_plugins = ("pytester",)

TOY = textwrap.dedent('''
    import pytest
    from theorems.claims import run_claim

    @pytest.mark.claim("A.arith.clopper_pearson", expect="PASS")
    def test_met(ctx):
        run_claim("A.arith.clopper_pearson", ctx)

    @pytest.mark.claim("A.arith.clopper_pearson", expect="FAIL")
    def test_wrong_expectation(ctx):
        run_claim("A.arith.clopper_pearson", ctx)          # PASS, but the marker says FAIL

    @pytest.mark.claim("T6.bound", expect="PASS")
    def test_never_runs_its_claim():
        assert True                              # runs nothing: the marker is not met

    @pytest.mark.claim("T9.no.such_claim", expect="FAIL")
    def test_dangling():
        assert True                              # fails at setup: no such claim

    @pytest.mark.claim(param="cid", expect=("PASS", "REFUTED"))
    @pytest.mark.parametrize("cid", ["A.arith.clopper_pearson"])
    def test_param(cid, ctx):
        run_claim(cid, ctx)

    def test_unmarked():
        pass
''')


def _run(pytester, *args):
    pytester.makepyfile(test_toy=TOY)
    return pytester.runpytest_subprocess("-p", "audits.pytest_claims", "-o", "addopts=", "-p", "no:xdist",
                                         "-p", "no:cacheprovider", *args)


def test_markers_are_checked_against_what_the_test_ran(pytester):
    res = _run(pytester, "-rA")
    res.assert_outcomes(passed=3, failed=2, errors=1)
    out = res.stdout.str()
    assert "A.arith.clopper_pearson: expected FAIL, ran PASS" in out
    assert "T6.bound: expected PASS, ran never" in out
    assert "unregistered claim(s) ['T9.no.such_claim']" in out


def test_claims_option_selects_by_claim_prefix(pytester):
    res = _run(pytester, "--claims", "T6")
    res.assert_outcomes(failed=1, deselected=5)          # only the T6.bound test; unmarked ones go too


def test_must_fail_fixture(pytester):
    pytester.makepyfile(test_mf=textwrap.dedent('''
        import pytest

        def broken(*a, **k):
            raise ValueError("broken on purpose")

        @pytest.mark.claim("A.arith.clopper_pearson", expect="FAIL")
        def test_broken_fails(must_fail):
            must_fail("A.arith.clopper_pearson", cp_upper=broken)

        @pytest.mark.claim("A.arith.clopper_pearson", expect="FAIL")
        def test_correct_does_not(must_fail):
            must_fail("A.arith.clopper_pearson")
    '''))
    res = pytester.runpytest_subprocess("-p", "audits.pytest_claims", "-o", "addopts=", "-p", "no:xdist",
                                        "-p", "no:cacheprovider", "-rA")
    res.assert_outcomes(passed=1, failed=1)
    assert "A.arith.clopper_pearson with []: expected FAIL, got PASS" in res.stdout.str()
