"""README.md tells the truth about `verify.py --all` (audits/readme.py).

The counts and the table of non-PASS claims in README.md are the rendering of the
committed snapshot audits/verdicts.json, which `python -m audits.readme --update
RESULTS.json` writes from a full run. These tests need no verify run: they check the
README against the snapshot, the snapshot against the registered claims, and the
machinery on synthetic results (and on results_json of a toy registry, so the results
format it reads is the one the runner writes).
"""
from __future__ import annotations

import copy
import json
from pathlib import Path

import pytest

from audits import readme as RM

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def snap():
    return RM.load_snapshot()


def _results_from(snap: dict, **meta) -> dict:
    """A results document (runner.results_json shape) whose verdicts are the snapshot's."""
    rows = []
    for c in snap["claims"]:
        rows.append({"id": c["id"], "verdict": c["verdict"],
                     "agrees": None if "paper" not in c else c["paper"] == "agrees",
                     "inconclusive": ({"category": c["inconclusive"], "reason": "synthetic"}
                                      if "inconclusive" in c else None),
                     "statement": c.get("statement", f"statement of {c['id']}"),
                     "harness_error": False, "seconds": 1.0, "measured": {"x": 1},
                     "kind": "E" if "control" in c else "P",
                     "control": (None if c.get("control", "missing") == "missing" else
                                 {"what": "synthetic", "result": None,
                                  "discriminates": c["control"] == "discriminates"})})
    doc = {"format": RM.RESULTS_FORMAT, "mode": "all", "seed": snap["run"]["seed"],
           "profile": snap["run"]["profile"], "exit_code": 0, "jobs": 1,
           "command": "python verify.py --all --json /tmp/x.json",
           "registry_check": {"errors": [], "warnings": []},
           "summary": {"verdicts": RM._count(r["verdict"] for r in rows),
                       "paper": snap["summary"]["paper"], "harness_errors": 0},
           "results": rows}
    doc.update(meta)
    return doc


def _toy_snapshot() -> dict:
    rows = [
        {"id": "Z.a.pass", "verdict": "PASS", "agrees": True, "statement": "holds"},
        {"id": "Z.a.differs", "verdict": "PASS", "agrees": False, "statement": "a | number"},
        {"id": "Z.b.refuted", "verdict": "REFUTED", "agrees": None, "statement": "false  claim\nof the paper"},
        {"id": "Z.b.inc", "verdict": "INCONCLUSIVE", "agrees": None, "statement": "a bound",
         "inconclusive": {"category": "vacuous", "reason": "too large"}},
        {"id": "Z.c.todo", "verdict": "TODO", "agrees": None, "statement": "x" * 300},
    ]
    doc = {"format": RM.RESULTS_FORMAT, "mode": "all", "seed": 0, "profile": "ci",
           "exit_code": 0, "registry_check": {"errors": []},
           "summary": {"verdicts": RM._count(r["verdict"] for r in rows), "harness_errors": 0},
           "results": [dict(r, harness_error=False) for r in rows]}
    return RM.snapshot_from_results(doc)


# --------------------------------------------------------------------------- (a) README == snapshot


REGEN = "\n(regenerate: python verify.py --all --json R.json && python -m audits.readme --update R.json)"


def test_readme_block_is_the_rendering_of_the_committed_snapshot(snap):
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    assert RM.readme_block(text) == RM.render_block(snap), RM.check_readme(text, snap)[0] + REGEN


def test_findings_prose_agrees_with_the_committed_snapshot(snap):
    """Every REFUTED claim is explained in the hand-written Findings prose, and every
    bullet there starts with a claim that is REFUTED."""
    problems = RM.prose_problems((ROOT / "README.md").read_text(encoding="utf-8"), snap)
    assert not problems, "\n".join(problems) + "\n(edit the Findings prose of README.md)"


def test_readme_keeps_the_fresh_machine_commands():
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    for cmd in ("python3 -m venv .venv && . .venv/bin/activate && pip install -e '.[test]' && "
                "python verify.py --all",
                "python3 -m venv .venv && . .venv/bin/activate && pip install -e '.[test]' && "
                "HYPOTHESIS_PROFILE=ci python -m pytest"):
        assert f"\n{cmd}\n" in text


def test_counts_appear_only_in_the_block():
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    before, inside, after = RM._split(text)
    assert "currently reports" in inside
    assert "currently reports" not in before + after


def _tmp_readme(tmp_path: Path, snap: dict) -> Path:
    """A README whose block renders ``snap`` and whose Findings prose agrees with it."""
    refuted = [c["id"] for c in snap["claims"] if c["verdict"] == "REFUTED"]
    label = {v: k for k, v in RM._CATEGORY_LABELS.items()}
    inconclusive = [(c["id"], c["inconclusive"]) for c in snap["claims"] if c["verdict"] == "INCONCLUSIVE"]
    prose = "The REFUTED statements:\n\n" + "".join(f"- `{cid}`: why.\n" for cid in refuted)
    if inconclusive:
        prose += "\nINCONCLUSIVE, with the reason:\n\n" + "".join(
            f"- {label[cat]}: `{cid}` (why).\n" for cid, cat in inconclusive)
    path = tmp_path / "README.md"
    path.write_text(RM.replace_block(f"# t\n\n## Findings\n\n{RM.BEGIN}\n{RM.END}\n\n{prose}\n## Next\n",
                                     RM.render_block(snap)), encoding="utf-8")
    return path


def test_cli_check_passes_on_the_committed_snapshot(snap, tmp_path, capsys):
    assert RM.main(["--check", "--readme", str(_tmp_readme(tmp_path, snap))]) == 0
    assert "agrees with audits/verdicts.json" in capsys.readouterr().out


# --------------------------------------------------------------------------- (b) snapshot == claims


def test_snapshot_covers_exactly_the_claims_verify_all_runs(snap):
    import theorems
    from audits import runner
    from theorems.claims import declared_claims
    registry = theorems.load_claims()
    ids = [c["id"] for c in snap["claims"]]
    assert set(registry.ids()) <= set(ids)
    assert ids == [r.id for r in runner.plan(registry, declared_claims())], \
        "audits/verdicts.json is stale: claims were added, removed or reordered"
    assert sorted(ids) == RM.expected_claim_ids()


def test_snapshot_file_is_canonical(snap):
    raw = RM.SNAPSHOT_PATH.read_text(encoding="utf-8")
    assert raw == RM.dump_snapshot(snap)
    assert snap["run"]["mode"] == "all"
    assert snap["summary"] == RM._summary(snap["claims"])
    assert set(snap["summary"]["verdicts"]) == set(RM.VERDICTS)


def test_snapshot_round_trips_through_a_results_document(snap):
    assert RM.snapshot_from_results(_results_from(snap)) == snap
    assert RM.compare_with_snapshot(_results_from(snap), snap) == []


# --------------------------------------------------------------------------- (c) must fail


def _changed(snap: dict) -> tuple[dict, str]:
    """A copy of ``snap`` with the first PASS claim turned REFUTED."""
    bad = copy.deepcopy(snap)
    c = next(c for c in bad["claims"] if c["verdict"] == "PASS")
    c["verdict"], c["statement"] = "REFUTED", "changed by the test"
    bad["summary"] = RM._summary(bad["claims"])
    return bad, c["id"]


def test_check_fails_naming_the_claim_when_a_verdict_changes(snap):
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    bad, cid = _changed(snap)
    problems = RM.check_readme(text, bad)
    assert problems and "differs from the rendering" in problems[0]
    assert cid in "\n".join(problems)
    assert any(p.startswith(f"{cid}: REFUTED, but the Findings prose") for p in problems)


def test_check_fails_on_a_hand_edited_count(snap):
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    p = snap["summary"]["verdicts"]["PASS"]
    edited = text.replace(f"reports PASS {p},", f"reports PASS {p + 1},")
    assert edited != text
    assert RM.check_readme(edited, snap)


def test_compare_names_every_changed_claim(snap):
    bad, cid = _changed(snap)
    msgs = RM.compare_with_snapshot(_results_from(bad), snap)
    assert len(msgs) == 1 and msgs[0].startswith(f"{cid}: this run REFUTED") and "snapshot PASS" in msgs[0]
    # a paper agreement change and an INCONCLUSIVE category change count too
    doc = _results_from(snap)
    row = next(r for r in doc["results"] if r["agrees"] is not None)
    row["agrees"] = not row["agrees"]
    assert [m.split(":")[0] for m in RM.compare_with_snapshot(doc, snap)] == [row["id"]]
    # a claim missing from the run, and a new one
    doc = _results_from(snap)
    gone = doc["results"].pop(0)
    doc["results"].append({"id": "Z.new", "verdict": "PASS", "agrees": None, "harness_error": False})
    doc["summary"]["verdicts"] = RM._count(r["verdict"] for r in doc["results"])
    msgs = RM.compare_with_snapshot(doc, snap)
    assert f"{gone['id']}: not in this run" in msgs[1] and msgs[0].startswith("Z.new: this run PASS")


def test_cli_check_with_results_exits_1_naming_the_claim(snap, tmp_path, capsys):
    bad, cid = _changed(snap)
    f, readme = tmp_path / "r.json", ["--readme", str(_tmp_readme(tmp_path, snap))]
    f.write_text(json.dumps(_results_from(bad)), encoding="utf-8")
    assert RM.main(["--check", str(f)] + readme) == 1
    out = capsys.readouterr().out
    assert f"{cid}: this run REFUTED" in out and "disagrees with audits/verdicts.json on 1 claims" in out
    f.write_text(json.dumps(_results_from(snap)), encoding="utf-8")
    assert RM.main(["--check", str(f)] + readme) == 0


@pytest.mark.parametrize("meta, why", [
    ({"mode": "quick"}, "mode 'quick'"),
    ({"mode": None}, "mode None"),
    ({"format": "something/else"}, "format"),
    ({"exit_code": 2}, "exit code 2"),
    ({"registry_check": {"errors": ["bad.json: schema"]}}, "registry-check errors"),
    ({"command": "python verify.py --all --only 'A.arith*' --json r.json"}, "partial run"),
    ({"command": "python verify.py --only=T1 --json r.json"}, "partial run"),
])
def test_results_that_are_not_a_clean_full_run_are_refused(snap, tmp_path, capsys, meta, why):
    doc = _results_from(snap, **meta)
    with pytest.raises(RM.ResultsRefused, match=why.replace("(", r"\(")):
        RM.snapshot_from_results(doc)
    assert RM.compare_with_snapshot(doc, snap)[0].startswith("not comparable")
    f = tmp_path / "r.json"
    f.write_text(json.dumps(doc), encoding="utf-8")
    snap_path, readme = tmp_path / "v.json", tmp_path / "README.md"
    readme.write_text(f"x\n{RM.BEGIN}\nold\n{RM.END}\n", encoding="utf-8")
    for argv in (["--update", str(f)], ["--check", str(f)]):
        assert RM.main(argv + ["--snapshot", str(RM.SNAPSHOT_PATH if argv[0] == "--check" else snap_path),
                               "--readme", str(readme if argv[0] == "--update" else ROOT / "README.md")]) == 2
        assert "refused" in capsys.readouterr().err
    assert not snap_path.exists() and "old" in readme.read_text(encoding="utf-8")


def test_harness_errors_and_partial_runs_are_refused(snap):
    doc = _results_from(snap)
    doc["results"][3]["harness_error"] = True
    with pytest.raises(RM.ResultsRefused, match=doc["results"][3]["id"]):
        RM.snapshot_from_results(doc)
    doc = _results_from(snap)
    del doc["results"][5:]
    doc["summary"]["verdicts"] = RM._count(r["verdict"] for r in doc["results"])
    RM.snapshot_from_results(doc)  # consistent on its own ...
    with pytest.raises(RM.ResultsRefused, match="do not cover"):  # ... but not all claims
        RM.snapshot_from_results(doc, [c["id"] for c in snap["claims"]])
    doc = _results_from(snap)
    doc["summary"]["verdicts"]["PASS"] += 1
    with pytest.raises(RM.ResultsRefused, match="summary counts disagree"):
        RM.snapshot_from_results(doc)


def test_prose_must_match_the_snapshot(snap):
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    bad = copy.deepcopy(snap)
    c = next(c for c in bad["claims"] if c["verdict"] == "REFUTED")
    c["verdict"] = "INCONCLUSIVE"
    c["inconclusive"] = "premise"
    msgs = RM.prose_problems(text, bad)
    assert any(m.startswith(f"{c['id']}: the Findings prose lists it among the REFUTED") for m in msgs)


def test_readme_without_markers_is_an_error(tmp_path, capsys):
    readme = tmp_path / "README.md"
    readme.write_text("# no markers\n", encoding="utf-8")
    assert RM.main(["--check", "--readme", str(readme)]) == 2
    assert "exactly one" in capsys.readouterr().err
    with pytest.raises(ValueError):
        RM.replace_block(f"{RM.BEGIN}\n{RM.BEGIN}\n{RM.END}", "x")


# --------------------------------------------------------------------------- (d) deterministic


def test_rendering_and_snapshot_bytes_are_deterministic(snap):
    assert RM.render_block(snap) == RM.render_block(copy.deepcopy(snap))
    doc = _results_from(snap)
    shuffled = json.loads(json.dumps(doc, sort_keys=True))
    shuffled = {k: shuffled[k] for k in reversed(list(shuffled))}
    for r in shuffled["results"]:
        r["seconds"], r["measured"] = 99.0, {"y": 2}  # run-to-run noise is not recorded
    assert RM.dump_snapshot(RM.snapshot_from_results(shuffled)) == \
        RM.dump_snapshot(RM.snapshot_from_results(doc))


def test_update_writes_snapshot_and_block_and_is_idempotent(tmp_path, monkeypatch, capsys):
    toy = _toy_snapshot()
    doc = _results_from(toy)
    monkeypatch.setattr(RM, "expected_claim_ids", lambda: sorted(c["id"] for c in toy["claims"]))
    f, snap_path, readme = tmp_path / "r.json", tmp_path / "v.json", tmp_path / "README.md"
    f.write_text(json.dumps(doc), encoding="utf-8")
    readme.write_text(f"# t\n\n## Findings\n\n{RM.BEGIN}\n{RM.END}\n\nThe REFUTED statements:\n\n"
                      f"- `Z.b.refuted`: why.\n\nINCONCLUSIVE, with the reason:\n\n"
                      f"- vacuous at our sizes: `Z.b.inc`.\n\n## Next\n", encoding="utf-8")
    argv = ["--update", str(f), "--snapshot", str(snap_path), "--readme", str(readme)]
    assert RM.main(argv) == 0
    first = (snap_path.read_bytes(), readme.read_bytes())
    assert RM.main(argv) == 0
    assert (snap_path.read_bytes(), readme.read_bytes()) == first
    text = readme.read_text(encoding="utf-8")
    assert text.startswith("# t\n\n## Findings\n\n") and text.endswith("- vacuous at our sizes: `Z.b.inc`.\n\n## Next\n")
    assert RM.main(["--check", str(f), "--snapshot", str(snap_path), "--readme", str(readme)]) == 0
    block = RM.readme_block(text)
    assert ("\n`python verify.py --all` currently reports PASS 2, FAIL 0, REFUTED 1, INCONCLUSIVE 1, "
            "SKIP 0, TODO 1\n(5 claims") in block
    assert "1 claims carry a paper number that our measurement does not reproduce" in block
    assert "| `Z.b.refuted` | REFUTED |  | false claim of the paper |" in block
    assert "| `Z.b.inc` | INCONCLUSIVE |  | *the stated bound is vacuous at our sizes*: a bound |" in block
    assert "`Z.a.pass`" not in block and "Claims whose paper number differs (1): `Z.a.differs`." in block
    assert "a \\| number" not in block  # PASS rows are not tabulated
    todo = next(line for line in block.splitlines() if "Z.c.todo" in line)
    assert len(todo) < 160 and todo.endswith("… |")


def test_reads_what_the_runner_writes(tmp_path):
    """results_json of a toy registry run by the runner is accepted and snapshotted."""
    from audits import runner
    from theorems.claims import ClaimRegistry, Context, Evidence
    reg = ClaimRegistry()

    @reg.claim("Z.r.pass", kind="P", paper="lem:toy", statement="toy holds", reference=1.0, tolerance=0.1)
    def _p(ctx):
        return Evidence(passed=True, measured=1.0, tried="1", reference=1.0, tolerance=0.1, agrees=False)

    @reg.claim("Z.r.refuted", kind="P", paper="lem:toy2", statement="toy is false")
    def _r(ctx):
        return Evidence(passed=False, refuted=True, measured=0, tried="1", counterexample={"x": 0})

    ctx = Context(seed=0, mode="all", registry_dir=tmp_path / "reg", cache_dir=tmp_path / "c", quiet=True)
    import io
    results = runner.run_rows(runner.plan(reg, []), ctx, registry=reg, progress=io.StringIO())
    meta = {"command": "python verify.py --all", "mode": "all", "seed": 0, "profile": "ci",
            "exit_code": 0, "registry_check": {"errors": [], "warnings": []}}
    live = runner.results_json(results, meta)  # what verify.py would hand to agreement_lines
    doc = json.loads(json.dumps(live))
    snap = RM.snapshot_from_results(doc, ["Z.r.pass", "Z.r.refuted"])
    assert RM.agreement_lines(live, snap) == ["README.md/audits/verdicts.json agree with this run"]
    assert snap["claims"] == [{"id": "Z.r.pass", "verdict": "PASS", "paper": "differs"},
                              {"id": "Z.r.refuted", "verdict": "REFUTED", "statement": "toy is false"}]
    assert RM.compare_with_snapshot(doc, snap) == []


def test_agreement_lines_for_verify_py(snap, tmp_path):
    assert RM.agreement_lines(_results_from(snap)) == ["README.md/audits/verdicts.json agree with this run"]
    bad, cid = _changed(snap)
    lines = RM.agreement_lines(_results_from(bad), snap)
    assert lines[0].startswith("README.md/audits/verdicts.json disagree with this run on 1 claims")
    assert lines[1].startswith(f"  {cid}: this run REFUTED")
    assert RM.agreement_lines(_results_from(snap, mode="quick"))[1].startswith("  not comparable")
    assert "cannot compare" in RM.agreement_lines(_results_from(snap), tmp_path / "missing.json")[0]


def test_prose_inconclusive_list_must_name_the_right_category(snap, tmp_path):
    inc = [c for c in snap["claims"] if c["verdict"] == "INCONCLUSIVE"]
    if not inc:
        pytest.skip("no INCONCLUSIVE claim in the snapshot")
    text = _tmp_readme(tmp_path, snap).read_text(encoding="utf-8")
    assert RM.prose_problems(text, snap) == []
    cid, cat = inc[0]["id"], inc[0]["inconclusive"]
    other = next(lab for lab, c in RM._CATEGORY_LABELS.items() if c != cat)
    own = next(lab for lab, c in RM._CATEGORY_LABELS.items() if c == cat)
    bad = text.replace(f"- {own}: `{cid}`", f"- {other}: `{cid}`", 1)
    assert any(cid in m and "category" in m for m in RM.prose_problems(bad, snap))
    dropped = text.replace(f"- {own}: `{cid}` (why).\n", "", 1)
    assert any(cid in m and "does not explain" in m for m in RM.prose_problems(dropped, snap))


def test_every_empirical_result_in_the_snapshot_has_a_control(snap):
    """Issue 14: every E/R claim that ran in the committed ``--all`` snapshot carries a
    control (``discriminates`` set); a PASS among them has one that discriminates."""
    from theorems import load_claims
    from theorems.claims import needs_control
    kinds = {c.id: c.kind for c in load_claims()}
    missing, blind_pass = [], []
    for c in snap["claims"]:
        if c["verdict"] in ("SKIP", "TODO") or not needs_control(kinds.get(c["id"], "")):
            continue
        if c.get("control") not in ("discriminates", "blind"):
            missing.append(c["id"])
        elif c["verdict"] == "PASS" and c["control"] != "discriminates":
            blind_pass.append(c["id"])
    assert not missing, f"E/R results without a control: {missing}"
    assert not blind_pass, f"PASS with a blind control (the harness should have made them INCONCLUSIVE): {blind_pass}"


def test_snapshot_records_the_control_word():
    doc = {"format": RM.RESULTS_FORMAT, "mode": "all", "seed": 0, "profile": "ci", "exit_code": 0,
           "jobs": 1, "command": "x", "registry_check": {"errors": [], "warnings": []},
           "summary": {}, "results": []}
    rows = [{"id": "A", "kind": "E", "verdict": "PASS",
             "control": {"what": "w", "result": 1, "discriminates": True}},
            {"id": "B", "kind": "R/A", "verdict": "INCONCLUSIVE", "control": None,
             "inconclusive": {"category": "premise", "reason": "r"}},
            {"id": "C", "kind": "P/E", "verdict": "REFUTED",
             "control": {"what": "w", "result": 1, "discriminates": False}},
            {"id": "D", "kind": "P", "verdict": "PASS", "control": None},
            {"id": "E", "kind": "E", "verdict": "SKIP", "control": None}]
    words = [RM._control_word(r) for r in rows]
    assert words == ["discriminates", "missing", "blind", None, None]
