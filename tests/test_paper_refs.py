"""theorems/paper_refs.py: every paper number a claim uses is a named reference anchored
in the paper source.

(a) every scanned constant (``PAPER_*``, ``*_PAPER``, ``REFERENCE`` and ``paper_refs.NAMED``
    of every ``theorems/*.py`` module, and the ``paper_*`` fields of
    ``topogates.envs.pointmaze.UNITS``; read live, dicts and tuples descended to their
    leaves) is covered by exactly one table entry (or listed in ``NOT_PRINTED``), and no
    entry is dangling;
(b) each anchor occurs on exactly one line of its .tex file, and the printed number on
    that line or within ``WINDOW`` = 2 lines of it (the paper source breaks long lines);
(c) the printed string equals the constant's live value under its scale (value, or
    value x 100 for percent), rounded to the printed digits.
"""

from decimal import Decimal

import pytest

from theorems import paper_arithmetic as pa
from theorems import paper_refs as pr

NUMS = [q for q, e in pr.TABLE.items() if isinstance(e, pr.Num)]
ANCHORED = [q for q, e in pr.TABLE.items() if isinstance(e, (pr.Num, pr.Text))]


def _leaves() -> dict:
    return pr.scan()


def _paper():
    # the paper source is found the way tests/test_audits.py finds it (paper_arithmetic)
    if pa.paper_source() is None or not pr.paper_files():
        pytest.skip("paper source (../shared/paper) not present")


def _ref(qual: str) -> pr.PaperRef:
    return next(r for r in pr.references() if r.qualname == qual)


# =========================================================================== (a) coverage
def test_every_paper_constant_has_exactly_one_entry():
    leaves = _leaves()
    assert len(leaves) > 90                                   # the scan sees the modules
    bad = {leaf: pr.covering(leaf) for leaf in leaves
           if len(pr.covering(leaf)) + (leaf in pr.NOT_PRINTED) != 1}
    assert not bad, f"scanned leaves not covered by exactly one entry of paper_refs.TABLE: {bad}"


def test_the_scan_covers_every_kind_of_name():
    leaves = _leaves()
    kinds = {"REFERENCE": 't3_constants.REFERENCE["plus4"]', "seed REFERENCE": 't3_seed.REFERENCE["5"][1]',
             "*_PAPER": 't3_gates.AB_PAPER["2.5"]', "NAMED": 't3_gates.AB_RADII[1]',
             "NAMED (tuple assignment)": 't3_h1.GEO_MARGIN', "UNITS": 'pointmaze.UNITS.paper_omega'}
    for kind, leaf in kinds.items():
        assert leaf in leaves and pr.covering(leaf) == [leaf], kind
    # only the paper_ fields of UNITS, not its other settings; no private _PAPER cache
    assert set(pr.units_leaves()) == {q for q in leaves if q.startswith("pointmaze.")}
    assert all(q.split(".")[2].startswith("paper_") for q in pr.units_leaves())
    assert not any(q.startswith("paper_arithmetic.") for q in leaves)
    # this module's own paper directory (SOURCE_DIR) and tables are not scanned
    assert pr.paper_leaves("paper_refs") == {} and pr.SOURCE_DIR.name == "paper"
    assert not pr.is_scanned("paper_refs", "SOURCE_DIR") and not pr.is_scanned("paper_arithmetic", "_PAPER")
    # settings the paper does not print stay out (t5_cascade.CLOSURE_BAND is reported only)
    assert not any(q.startswith("t5_cascade.CLOSURE_BAND") for q in leaves)


def test_not_printed_leaves_are_scanned_and_not_anchored():
    leaves = _leaves()
    for qual, reason in pr.NOT_PRINTED.items():
        assert qual in leaves and not pr.covering(qual) and reason, qual


def test_an_unlisted_reference_is_caught(monkeypatch):
    from theorems import t3_seed
    monkeypatch.setitem(t3_seed.REFERENCE, "7", [0.1, 0.2])
    uncovered = [leaf for leaf in _leaves() if not pr.covering(leaf) and leaf not in pr.NOT_PRINTED]
    assert uncovered == ['t3_seed.REFERENCE["7"][0]', 't3_seed.REFERENCE["7"][1]']


def test_no_entry_is_dangling():
    leaves = _leaves()
    for qual, e in pr.TABLE.items():
        assert any(leaf == qual or leaf.startswith(qual + "[") for leaf in leaves), \
            f"{qual}: no PAPER_* constant defined under that name"
        v = pr.resolve(qual)
        if isinstance(e, pr.Num):
            assert qual in leaves and isinstance(v, (int, float)) and not isinstance(v, bool), qual
            assert e.scale in pr.SCALES, qual
        elif isinstance(e, pr.Text):
            texts = v if isinstance(v, tuple) else (v,)
            assert texts and all(isinstance(t, str) for t in texts), qual
        else:
            assert isinstance(e, pr.Tol) and e.of in NUMS, qual
            assert set(v) == {"atol", "rtol"}, qual


def test_references_are_read_live(monkeypatch):
    from theorems import t5_cascade
    monkeypatch.setitem(t5_cascade.PAPER_SHARES, "plateau", 0.5)
    assert _ref('t5_cascade.PAPER_SHARES["plateau"]').value == 0.5


# =========================================================================== (b) anchors
@pytest.mark.parametrize("qual", ANCHORED)
def test_anchor_is_on_one_line_and_holds_the_printed_number(qual):
    _paper()
    assert pr.WINDOW == 2
    ref = _ref(qual)
    line = pr.locate(ref)                                      # exactly one line, or LookupError
    assert ref.anchor in line.text
    problems = [p for p in pr.check(ref) if "round" not in p]
    assert not problems, problems


def test_check_catches_a_missing_an_ambiguous_anchor_and_a_misplaced_number():
    _paper()
    ref = _ref('t5_cascade.PAPER_SHARES["plateau"]')
    assert pr.check(ref) == []
    assert any("on 0 lines" in p for p in pr.check(ref._replace(anchor="no such anchor in the paper")))
    assert any("lines of" in p for p in pr.check(ref._replace(anchor=r"$1.06\times$")))   # 3 lines of the file
    assert any("not at" in p for p in pr.check(ref._replace(printed="38.7", value=0.387)))
    with pytest.raises(LookupError):
        pr.locate(ref._replace(file="sections/nowhere.tex"))
    row = _ref('x_operating_point.PAPER_ROWS["T2 filter budget"]')
    assert pr.check(row) == []
    assert any("'1.19' of the text" in p for p in pr.check(row._replace(value=("c_k=1.19; 2.8×10⁴", ""))))
    # the window: 420292 is printed one line below the 6x10^4 anchor, not on it
    p = pr.locate(_ref('t2_filter.PAPER_T2["P"]'))
    assert "420292" not in p.text and "420292" in "\n".join(pr.window(p))


# =========================================================================== (c) digits
@pytest.mark.parametrize("qual", NUMS)
def test_printed_string_is_the_value_rounded_to_the_printed_digits(qual):
    ref = _ref(qual)
    assert pr.rounds_to(ref.value, ref.printed, ref.scale), \
        f"{qual}: {ref.value!r} ({ref.scale}) is not {ref.printed!r} to the printed digits"


def test_tolerances_are_half_a_unit_of_the_printed_digits():
    for qual, tol, ref in pr.tolerances():
        _, half = pr.printed_value(ref.printed)
        assert tol["rtol"] == 0, qual
        assert tol["atol"] == pytest.approx(float(half) / pr.SCALES[ref.scale], rel=1e-12), qual


def test_rounding_check_catches_a_wrong_value():
    assert pr.rounds_to(0.378, "37.8", "percent") and pr.rounds_to(0.3784, "37.8", "percent")
    assert not pr.rounds_to(0.3786, "37.8", "percent") and not pr.rounds_to(0.378, "37.8")
    assert pr.rounds_to(6.24e-5, r"6.2\times10^{-5}") and not pr.rounds_to(6.3e-5, r"6.2\times10^{-5}")
    assert pr.rounds_to(50, "50") and not pr.rounds_to(51, "50")
    ref = _ref('t5_cascade.PAPER_SHARES["plateau"]')
    if pr.paper_files():
        assert any("does not round" in p for p in pr.check(ref._replace(value=0.3786)))


def test_a_wrong_value_of_each_new_kind_is_caught(monkeypatch):
    """REFERENCE, *_PAPER, NAMED and UNITS.paper_* values are read live and checked."""
    import dataclasses
    from theorems import t3_constants, t3_gates, t3_h1, t3_seed
    from topogates.envs import pointmaze
    monkeypatch.setitem(t3_constants.REFERENCE, "plus2", 1.068)
    monkeypatch.setitem(t3_seed.REFERENCE, "5", [0.21, 0.39])
    monkeypatch.setitem(t3_gates.AB_PAPER, "2.5", 2 / 4)
    monkeypatch.setattr(t3_h1, "GEO_MARGIN", 1.0)
    monkeypatch.setattr(pointmaze, "UNITS", dataclasses.replace(pointmaze.UNITS, paper_omega=1.1))
    wrong = ['t3_constants.REFERENCE["plus2"]', 't3_seed.REFERENCE["5"][1]', 't3_gates.AB_PAPER["2.5"]',
             't3_h1.GEO_MARGIN', 'pointmaze.UNITS.paper_omega']
    for qual in wrong:
        ref = _ref(qual)
        assert not pr.rounds_to(ref.value, ref.printed, ref.scale), qual
        if pr.paper_files():
            assert any("does not round" in p for p in pr.check(ref)), qual
    assert all(pr.rounds_to(r.value, r.printed, r.scale) for r in pr.references() if r.qualname not in wrong
               and r.printed is not None)


def test_printed_value_parses_the_paper_forms():
    assert pr.printed_value("37.8") == (Decimal("37.8"), Decimal("0.05"))
    assert pr.printed_value(r"7.1\times10^{-6}") == (Decimal("7.1E-6"), Decimal("5E-8"))
    assert pr.printed_value(r"6\times10^4") == (Decimal("6E+4"), Decimal("5E+3"))
    assert pr.printed_value("48{,}029") == (Decimal("48029"), Decimal("0.5"))
    assert pr.printed_value("0") == (Decimal("0"), Decimal("0.5"))
    assert pr.printed_value("3/4") == (Decimal("0.75"), Decimal("0.125"))
    assert pr.rounds_to(0.75, "3/4") and not pr.rounds_to(0.5, "3/4") and pr.number_on("2/4", "($2/4$ bit")
    assert pr.number_on("1.06", r"ratio $1.06\times$") and not pr.number_on("1.06", "11.06") \
        and not pr.number_on("1.06", "1.065") and not pr.number_on("0", "10")
