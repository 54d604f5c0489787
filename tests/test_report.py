"""The verification report (audits/report.py, audits/figures.py): written, complete,
self-contained, deterministic, robust to missing data, and unable to hide a FAIL.

The report is built from a small synthetic results list (toy claims run here) and the
committed registries, so the module takes seconds, not a verify run. The headless-browser
test opens report.html in Debian's chromium; it skips when chromium is absent unless
TOPOGATES_REQUIRE_BROWSER=1 (CI), in which case it fails.
"""
from __future__ import annotations

import io
import json
import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from audits import figures as F
from audits import report as R
from theorems.claims import ClaimRegistry, Context, DeclaredClaim, Evidence, Result, Verdict, run_claim

ROOT = Path(__file__).resolve().parents[1]
PNG_SIG = b"\x89PNG\r\n\x1a\n"
CHROMIUM = Path("/usr/bin/chromium")


TOY_CONTROL = {"what": "the toy check on shuffled labels", "result": "failed", "discriminates": True}


def _toy_registry() -> ClaimRegistry:
    reg = ClaimRegistry()

    @reg.claim("Z.rep.pass", kind="E", paper="thm:toy (a)", statement="toy statement that holds",
               reference=1.0, tolerance=0.1)
    def _pass(ctx):
        return Evidence(passed=True, measured={"x": 1.02}, tried="3 toy cases", reference=1.0,
                        tolerance=0.1, agrees=True, control=TOY_CONTROL)

    @reg.claim("Z.rep.fail", kind="P", paper="lem:toy", statement="toy statement that should hold")
    def _fail(ctx):
        return Evidence(passed=False, measured={"violations": 2}, tried="10 toy cases",
                        counterexample={"case": 7}, explanation="two toy cases violate the bound")

    @reg.claim("Z.rep.refuted", kind="P", paper="rem:toy", statement="the paper's toy claim (false)")
    def _refuted(ctx):
        return Evidence(passed=False, refuted=True, measured="refuted", tried="search of 50 cases",
                        counterexample={"p": [0.0, 1.0]}, explanation="a pinned toy counterexample")

    @reg.claim("Z.rep.skip", kind="E", paper="app:toy", statement="needs data not here")
    def _skip(ctx):
        return Evidence.skip("toy data absent")

    @reg.claim("Z.rep.differs", kind="E", paper="tab:toy", statement="a number that does not reproduce",
               reference=2.0, tolerance=0.01)
    def _differs(ctx):
        return Evidence(passed=True, measured=2.5, tried="1 run", reference=2.0, tolerance=0.01, agrees=False,
                        control=TOY_CONTROL)

    @reg.claim("Z.rep.inconclusive", kind="E", paper="prop:toy", statement="holds above a toy gap")
    def _inconclusive(ctx):
        return Evidence(passed=False, measured={"gap": 0.1}, tried="4 toy seeds",
                        inconclusive={"category": "premise", "reason": "gap 0.1 below the toy premise 0.2"},
                        control={"what": "the toy check on shuffled labels", "result": {"rejected": 4},
                                 "discriminates": True})

    @reg.claim("Z.rep.weak_control", kind="E", paper="cor:toy", statement="a pass whose control is blind")
    def _weak_control(ctx):
        return Evidence(passed=True, measured=0.5, tried="2 toy seeds",
                        control={"what": "the toy check on pure noise", "result": "passed too",
                                 "discriminates": False})

    return reg


def _results(ids=None, seconds: float = 0.25) -> list[Result]:
    reg = _toy_registry()
    ctx = Context(mode="quick", quiet=True)
    out = []
    for c in reg:
        if ids is None or c.id in ids:
            r = run_claim(c, ctx)
            r.seconds = seconds           # fixed, so that two writes of one list are comparable
            out.append(r)
    if ids is None or "Z.rep.todo" in ids:
        out.append(Result(None, Verdict.TODO, None, 0.0, declared=DeclaredClaim("Z.rep.todo", "E", "not yet")))
    return out


META = {"command": "python verify.py --quick --report DIR", "seed": 0, "mode": "quick", "profile": "dev",
        "jobs": 1, "exit_code": 1, "registry_check": {"errors": [], "warnings": []}}


def _verdicts(results):
    return {r.id: r.verdict for r in results}


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """Two reports of the same results on the committed registries (and the repo cache)."""
    results = _results()
    assert _verdicts(results)["Z.rep.fail"] is Verdict.FAIL
    ctx = Context(mode="quick", quiet=True, registry_dir=ROOT / "registries", cache_dir=ROOT / ".cache")
    mut = tmp_path_factory.mktemp("mut") / "absent.json"
    dirs = []
    for name in ("a", "b"):
        d = tmp_path_factory.mktemp(name)
        R.write_report(d, results, META, ctx=ctx, mutation_path=mut)
        dirs.append(d)
    return results, dirs


def _valid_png(data: bytes) -> tuple[int, int]:
    from PIL import Image
    assert data[:8] == PNG_SIG
    im = Image.open(io.BytesIO(data))
    im.verify()
    return Image.open(io.BytesIO(data)).size


# --------------------------------------------------------------------------- contents


def test_report_written_with_every_claim_and_figure(built):
    results, (d, _) = built
    md = (d / "report.md").read_text(encoding="utf-8")
    page = (d / "report.html").read_text(encoding="utf-8")
    for r in results:
        assert f"`{r.id}`" in md, r.id
        assert f'id="{R._anchor(r.id)}"' in page, r.id
    for section in ("## Summary", "## Claims", "## Details", "## Figures", "## Theorem-to-code map",
                    "## Paper arithmetic", "## Fault injection (mutation)"):
        assert section in md
    assert "| PASS | FAIL | REFUTED | INCONCLUSIVE | SKIP | TODO |" in md
    assert "premise: gap 0.1 below the toy premise 0.2" in md               # INCONCLUSIVE reason
    assert '"p": [' in md and "a pinned toy counterexample" in md          # REFUTED details
    assert "toy data absent" in md                                           # SKIP reason
    assert "differs" in md and "agrees" in md
    # every figure: a valid PNG in figures/, referenced relatively by the Markdown, embedded in the HTML
    for fd in F.FIGURES:
        png = d / "figures" / f"{fd.name}.png"
        w, h = _valid_png(png.read_bytes())
        assert w > 300 and h > 150
        assert f"](figures/{fd.name}.png)" in md
        assert f'id="fig-{fd.name}"' in page
        for cid in fd.claims:
            assert cid in md
        assert fd.command in md
    assert page.count('src="data:image/png;base64,') == len(F.FIGURES)
    # the theorem map and the arithmetic audit come from their modules
    assert "T3.d.detection" in md and "A.arith.filter_budget" in md
    assert "Numbers that do not agree" in md
    assert json.loads((d / "results.json").read_text())["summary"]["verdicts"]["FAIL"] == 1


def test_html_is_self_contained(built):
    _, (d, _) = built
    page = (d / "report.html").read_text(encoding="utf-8")
    assert "<style>" in page and "<link" not in page.lower()
    assert not re.search(r"""(src|href)\s*=\s*["'](?!data:|#)""", page), "an external resource"
    assert not re.search(r"<script[^>]+src", page)
    assert not re.search(r"url\(\s*['\"]?(?!data:)", page)
    assert "@import" not in page


def test_report_bytes_identical_across_runs(built):
    _, (a, b) = built
    for rel in ["report.md", "report.html", "results.json"] + [f"figures/{f.name}.png" for f in F.FIGURES]:
        assert (a / rel).read_bytes() == (b / rel).read_bytes(), rel


#: the registries each figure reads (a figure is a placeholder only if one is unreadable)
FIGURE_REGISTRIES = {"shell_profile": (), "persistence_spectrum": ("t3_gates",), "maze_gates": ("t3_gates",),
                     "h1_barcode": (), "jacobian_spectrum": ("jacobian_spectrum",),
                     "delta_closure": ("delta_closure",), "t6_w1_success": ("t6_interface", "t6_success")}


def test_figures_from_committed_registries_are_real(built):
    """Every figure whose registries read cleanly is drawn, not a placeholder (the cached
    PointMaze data of shell_profile may be absent on a fresh clone: then it is a placeholder)."""
    from theorems.store import RegistryError, read_registry
    _, (d, _) = built
    md = (d / "report.md").read_text(encoding="utf-8")
    assert set(FIGURE_REGISTRIES) == {f.name for f in F.FIGURES}
    for i, fd in enumerate(F.FIGURES, 1):
        try:
            for name in FIGURE_REGISTRIES[fd.name]:
                read_registry(name, registry_dir=ROOT / "registries")
        except RegistryError:
            continue
        cached = fd.name != "shell_profile" or (ROOT / ".cache" / "pointmaze_carrier").is_dir()
        if cached:
            assert f"**Figure {i}. {fd.title}.** Placeholder:" not in md, fd.name


# --------------------------------------------------------------------------- templates


SCRIPT = "<script>alert('x')</script>"


def _hostile_results() -> tuple[ClaimRegistry, list[Result]]:
    """A claim whose statement, paper label, explanation, measured value and control hold
    markup (and Markdown-significant characters): all of it must come out as text."""
    reg = ClaimRegistry()

    @reg.claim("Z.rep.hostile", kind="E", paper=f"thm:{SCRIPT}", statement=f"x < y & {SCRIPT} *a* [b](#c) `d`")
    def _hostile(ctx):
        return Evidence(passed=False, measured={"html": SCRIPT}, tried=SCRIPT, explanation=f"why: {SCRIPT}",
                        control={"what": f"noise {SCRIPT}", "result": SCRIPT, "discriminates": True})

    results = [run_claim(c, Context(quiet=True)) for c in reg]
    assert results[0].verdict is Verdict.FAIL
    return reg, results


def test_claim_text_with_markup_is_escaped(tmp_path):
    reg, results = _hostile_results()
    out = R.write_report(tmp_path, results, META, registry=reg,
                         declared=[DeclaredClaim(c.id, c.kind, c.statement) for c in reg], figures=False,
                         mutation_path=tmp_path / "none.json")
    page = out["html"].read_text(encoding="utf-8")
    md = out["md"].read_text(encoding="utf-8")
    assert "alert(" in page and "<script>alert" not in page
    assert page.count("<script") == 1                                  # only the report's own on-load script
    assert "&lt;script&gt;alert(&#39;x&#39;)&lt;/script&gt;" in page
    assert "x &lt; y &amp; &lt;script&gt;" in page                       # the statement, in the details
    assert '<a href="#c">' not in page and "<em>" not in page        # no Markdown is interpreted
    # Markdown: literal text is escaped (no raw tag, no emphasis, no link, no code span); inside
    # a code span (the control's result) a tag is literal by definition
    assert "Control result: `<script>alert('x')</script>`" in md
    assert "<script>" not in re.sub(r"`[^`]*`", "", md.replace("\\`", ""))
    assert r"x &lt; y & &lt;script>alert('x')&lt;/script> \*a\* \[b](#c) \`d\`" in md


def test_two_renders_of_the_same_blocks_are_byte_identical(tmp_path):
    results = _results()
    reg = _toy_registry()
    declared = [DeclaredClaim(c.id, c.kind, c.statement) for c in reg]
    blocks = R.build_blocks(results, META, registry=reg, declared=declared, mutation_path=tmp_path / "none.json")
    assert R.to_html(blocks) == R.to_html(blocks)
    assert R.to_markdown(blocks) == R.to_markdown(blocks)
    again = R.build_blocks(_results(), META, registry=reg, declared=declared, mutation_path=tmp_path / "none.json")
    assert R.to_html(again).encode() == R.to_html(blocks).encode()
    assert R.to_markdown(again).encode() == R.to_markdown(blocks).encode()


def test_templates_are_package_data():
    """The templates are found relative to audits/report.py and shipped by setuptools
    (pyproject [tool.setuptools.package-data]), so a non-editable install renders too."""
    import fnmatch
    import tomllib
    assert R.TEMPLATE_DIR == Path(R.__file__).resolve().parent / "templates"
    files = sorted(p.name for p in R.TEMPLATE_DIR.iterdir() if p.is_file())
    assert {"report.html.j2", "report.md.j2", "report.css", "report.js"} <= set(files)
    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    patterns = cfg["tool"]["setuptools"]["package-data"]["audits"]
    for name in files:
        assert any(fnmatch.fnmatch(f"templates/{name}", p) for p in patterns), name
    deps = cfg["project"]["dependencies"]
    assert any(d.replace(" ", "").lower().startswith("jinja2==") for d in deps)


# --------------------------------------------------------------------------- missing data


def test_missing_registry_gives_placeholder_not_crash(tmp_path):
    empty = tmp_path / "registries"
    empty.mkdir()
    ctx = Context(mode="quick", quiet=True, registry_dir=empty, cache_dir=tmp_path / "cache")
    out = R.write_report(tmp_path / "rep", _results(), META, ctx=ctx, mutation_path=tmp_path / "none.json")
    md = out["md"].read_text(encoding="utf-8")
    caps = {fd.name: next(l for l in md.splitlines() if l.startswith(f"**Figure {i}. "))
            for i, fd in enumerate(F.FIGURES, 1)}
    for name, cap in caps.items():
        if name == "h1_barcode":                            # synthetic data needs no registry
            assert "Placeholder:" not in cap
        else:
            assert "Placeholder:" in cap and "python verify.py --regenerate" in cap, name
    assert "registry 't3_gates'" in md and "is missing" in md
    assert len(out["figures"]) == len(F.FIGURES)
    for p in out["figures"]:
        _valid_png(p.read_bytes())


def test_a_figure_that_raises_becomes_a_placeholder():
    def broken(ctx):
        raise ZeroDivisionError("figure bug")
    fd = F.FigureDef("broken", "Broken figure", ("Z.rep.pass",), broken, "nothing")
    r = F.render(fd, Context(mode="quick", quiet=True))
    assert r.placeholder and "ZeroDivisionError: figure bug" in r.missing
    _valid_png(F.png_bytes(r.fig))


def test_a_section_that_raises_becomes_a_note(tmp_path, monkeypatch):
    import theorems.paper_arithmetic as pa

    def boom(*a, **k):
        raise RuntimeError("arithmetic exploded")
    monkeypatch.setattr(pa, "audit", boom)
    out = R.write_report(tmp_path, _results(), META, figures=False, mutation_path=tmp_path / "none.json")
    md = out["md"].read_text(encoding="utf-8")
    assert "## Paper arithmetic" in md and "could not be built" in md and "arithmetic exploded" in md
    assert "## Fault injection (mutation)" in md                      # later sections still there


# --------------------------------------------------------------------------- FAIL is visible


def _summary_fail_cell(page: str) -> str:
    m = re.search(r'<tr class="summary[^"]*">(.*?)</tr>', page, re.S)
    assert m, "summary row missing"
    return re.findall(r"<td>(.*?)</td>", m.group(1))[1]


def test_fail_is_shown_prominently(tmp_path):
    """Negative test of the report: a FAIL claim gives a FAIL banner naming it, a red FAIL
    row in the claim table, and FAIL 1 in the summary counts -- in both formats."""
    results = _results(["Z.rep.pass", "Z.rep.fail"])
    out = R.write_report(tmp_path, results, META, figures=False, mutation_path=tmp_path / "none.json")
    page = out["html"].read_text(encoding="utf-8")
    md = out["md"].read_text(encoding="utf-8")
    assert '<div class="banner fail"><strong>1 claim FAIL</strong>' in page
    assert 'href="#claim-Z-rep-fail"' in page.split("<h2", 1)[0]        # the banner is above the first section
    assert re.search(r'<tr class="v-FAIL" id="claim-Z-rep-fail"><td><code>Z\.rep\.fail</code></td><td>P</td>'
                     r"<td><strong>FAIL</strong></td>", page)
    assert _summary_fail_cell(page) == "1" and 'class="summary has-fail"' in page
    assert "> **1 claim FAIL**" in md and "| `Z.rep.fail` | P | **FAIL** |" in md
    assert "### `Z.rep.fail` — FAIL" in md and "two toy cases violate the bound" in md
    rows = re.findall(r'<tr class="v-(PASS|FAIL|REFUTED|SKIP|TODO)"', page)
    assert rows == ["PASS", "FAIL"]                                     # no row dropped


def test_no_fail_banner_without_fail(tmp_path):
    results = _results(["Z.rep.pass", "Z.rep.refuted"])
    out = R.write_report(tmp_path, results, META, figures=False, mutation_path=tmp_path / "none.json")
    page = out["html"].read_text(encoding="utf-8")
    top = page.split("<h2", 1)[0]
    assert "banner fail" not in top and "No claim FAILs" in top
    assert _summary_fail_cell(page) == "0" and 'class="summary has-fail"' not in page


# --------------------------------------------------------------------------- INCONCLUSIVE, controls


def test_inconclusive_and_control_are_shown(tmp_path):
    """An INCONCLUSIVE claim shows its category (with the category's description), its
    reason and its control; a PASS whose control does not discriminate is marked -- in
    report.md and report.html; the theorem map counts INCONCLUSIVE as its own verdict."""
    from theorems.claims import INCONCLUSIVE_CATEGORIES
    ids = ["Z.rep.pass", "Z.rep.inconclusive", "Z.rep.weak_control"]
    results = _results(ids)
    assert _verdicts(results)["Z.rep.inconclusive"] is Verdict.INCONCLUSIVE
    assert _verdicts(results)["Z.rep.weak_control"] is Verdict.INCONCLUSIVE   # enforced: control is blind
    reg = _toy_registry()
    declared = [DeclaredClaim(c.id, c.kind, c.statement) for c in reg]
    outs = [R.write_report(tmp_path / n, results, META, registry=reg, declared=declared, figures=False,
                           mutation_path=tmp_path / "none.json") for n in ("a", "b")]
    for k in ("md", "html"):
        assert outs[0][k].read_bytes() == outs[1][k].read_bytes(), k
    md = outs[0]["md"].read_text(encoding="utf-8")
    page = outs[0]["html"].read_text(encoding="utf-8")
    desc = INCONCLUSIVE_CATEGORIES["premise"]
    reason = "gap 0.1 below the toy premise 0.2"
    # summary: banner and counts
    assert "No claim FAILs (3 claims: 1 PASS, 0 REFUTED, 2 INCONCLUSIVE, 0 SKIP, 0 TODO)." in md
    assert "No claim FAILs (3 claims: 1 PASS, 0 REFUTED, 2 INCONCLUSIVE, 0 SKIP, 0 TODO)." in page
    assert "| PASS | FAIL | REFUTED | INCONCLUSIVE | SKIP | TODO |\n|---|---|---|---|---|---|\n| 1 | 0 | 0 | 2 | 0 | 0 |" in md
    # claim table: the reason stands in for the measured value; the control column
    assert f"| `Z.rep.inconclusive` | E | **INCONCLUSIVE** | premise: {reason} | 4 toy seeds |" in md
    assert "| agrees | control discriminates | s |" in md
    inc_row = next(l for l in md.splitlines() if l.startswith("| `Z.rep.inconclusive` |"))
    weak_row = next(l for l in md.splitlines() if l.startswith("| `Z.rep.weak_control` |"))
    pass_row = next(l for l in md.splitlines() if l.startswith("| `Z.rep.pass` |"))
    assert inc_row.endswith("| yes | 0.2 |") and weak_row.endswith("| **no** | 0.2 |")
    assert pass_row.endswith("| yes | 0.2 |")
    assert re.search(r'<tr class="v-INCONCLUSIVE" id="claim-Z-rep-inconclusive"><td><code>Z\.rep\.inconclusive'
                     r"</code></td><td>E</td><td><strong>INCONCLUSIVE</strong></td><td>premise: gap 0\.1 below", page)
    assert '<td><a href="#detail-claim-Z-rep-inconclusive">yes</a></td>' in page
    assert '<td><a href="#detail-claim-Z-rep-weak_control"><strong>no</strong></a></td>' in page
    # details: category, its description, reason, control (what / result / discriminates)
    assert "### `Z.rep.inconclusive` — INCONCLUSIVE" in md
    assert f"**Inconclusive** — `premise` ({desc}): {reason}\n\nMeasured: `{{\"gap\":0.1}}`" in md
    assert ("**Control** (the same check on input with a known outcome): the toy check on "
            "shuffled labels — it discriminates.") in md
    assert '"rejected": 4' in md
    assert "### `Z.rep.weak_control` — INCONCLUSIVE" in md and "— **it does not discriminate**." in md
    assert "Control result: `passed too`" in md
    assert "### `Z.rep.pass` — PASS" in md                                # its control is in the details
    assert 'id="detail-claim-Z-rep-inconclusive"' in page and 'id="detail-claim-Z-rep-weak_control"' in page
    assert (f"<p><strong>Inconclusive</strong> — <code>premise</code> ({desc}): {reason}</p>") in page
    assert "the toy check on shuffled labels — it discriminates." in page and "&#34;rejected&#34;: 4" in page
    assert "<strong>it does not discriminate</strong>" in page and "<code>passed too</code>" in page
    # the theorem map counts INCONCLUSIVE on its own (not as 'not run')
    tmap = f"PASS 1, FAIL 0, REFUTED 0, INCONCLUSIVE 2, SKIP 0, not run {len(reg) - len(ids)}, TODO 0."
    assert tmap in md and tmap in page
    assert "| stated | impl. | PASS | FAIL | REFUTED | INCONCLUSIVE | SKIP/not run | TODO | status |" in md


# --------------------------------------------------------------------------- mutation summary


def test_mutation_section_absent_and_present(tmp_path):
    from audits.mutation import MutantResult, RunReport, save_summary
    absent = R.to_markdown(R._mutation(tmp_path / "none.json"))
    assert "Not run — command: `python -m audits.mutation" in absent
    rep = RunReport([MutantResult("M01", "topogates/persistence.py", "elder rule reversed", "killed",
                                  killed_by="T3.persistence.exact", seconds=3.0),
                     MutantResult("M02", "topogates/metric.py", "σ = 1", "survived", seconds=5.0)],
                    baseline={"seconds": 10.0}, wall_seconds=20.0, unusable_killers={}, jobs=2, timeout=60.0)
    path = save_summary(rep, command="python -m audits.mutation --only M01 --only M02",
                        selection="--only M01,M02", gate=0.9, path=tmp_path / "latest.json")
    doc = json.loads(path.read_text())
    assert doc["run"]["date_utc"] and "git_commit" in doc["run"] and doc["counts"]["killed"] == 1
    md = R.to_markdown(R._mutation(path))
    assert "Most recent saved run: " + doc["run"]["date_utc"] in md
    assert "Kill rate **0.500**" in md and "gate 0.9: **FAIL**" in md and "elder rule reversed" in md
    (tmp_path / "bad.json").write_text("{not json")
    assert "unreadable" in R.to_markdown(R._mutation(tmp_path / "bad.json"))


def test_mutation_cli_saves_its_summary(tmp_path, monkeypatch):
    import audits.mutation as mut
    fake = mut.RunReport([mut.MutantResult("M01", "topogates/persistence.py", "elder rule reversed", "killed",
                                           killed_by="T3.persistence.exact", seconds=1.0)],
                         baseline={"seconds": 1.0}, wall_seconds=2.0, unusable_killers={}, jobs=1, timeout=60.0)
    monkeypatch.setattr(mut, "run_mutants", lambda mutants, **kw: fake)
    monkeypatch.setattr(mut, "SUMMARY_PATH", tmp_path / "mutation" / "latest.json")
    assert mut.main(["--only", "M01", "--md", str(tmp_path / "m.md")]) == 0
    doc = json.loads((tmp_path / "mutation" / "latest.json").read_text())
    assert doc["run"]["command"] == "python -m audits.mutation --only M01 --md " + str(tmp_path / "m.md")
    assert doc["run"]["selection"] == "--only M01" and doc["counts"]["killed"] == 1
    (tmp_path / "mutation" / "latest.json").unlink()
    assert mut.main(["--only", "M01", "--no-save", "--md", str(tmp_path / "m.md")]) == 0
    assert not (tmp_path / "mutation" / "latest.json").exists()


# --------------------------------------------------------------------------- browser


def _chromium() -> Path | None:
    if CHROMIUM.is_file() and os.access(CHROMIUM, os.X_OK):
        return CHROMIUM
    found = shutil.which("chromium")
    return Path(found) if found else None


def _browser_or_skip() -> Path:
    exe = _chromium()
    if exe is None:
        if os.environ.get("TOPOGATES_REQUIRE_BROWSER") == "1":
            pytest.fail("TOPOGATES_REQUIRE_BROWSER=1 but chromium is not installed (/usr/bin/chromium)")
        pytest.skip("chromium not installed (set TOPOGATES_REQUIRE_BROWSER=1 to make this a failure)")
    return exe


def _chromium_run(exe: Path, profile: Path, *args: str) -> subprocess.CompletedProcess:
    cmd = [str(exe), "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
           "--disable-background-networking", "--disable-component-update", "--disable-sync",
           "--disable-dev-shm-usage", "--hide-scrollbars", f"--user-data-dir={profile}", *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=120)


def test_report_renders_in_headless_browser(built, tmp_path):
    exe = _browser_or_skip()
    _, (d, _) = built
    url = (d / "report.html").resolve().as_uri()
    res = _chromium_run(exe, tmp_path / "profile-dom", "--virtual-time-budget=10000", "--dump-dom", url)
    assert res.returncode == 0, res.stderr[-2000:]
    body = re.search(r"<body[^>]*>", res.stdout)
    assert body, res.stdout[:500]
    loaded = re.search(r'data-figures-loaded="(\d+)"', body.group(0))
    total = re.search(r'data-figures-total="(\d+)"', body.group(0))
    assert loaded and total, f"the on-load script did not run: {body.group(0)}"
    assert int(total.group(1)) == len(F.FIGURES)
    assert int(loaded.group(1)) == len(F.FIGURES), "some figures did not decode"
    shot = tmp_path / "shot.png"
    res = _chromium_run(exe, tmp_path / "profile-shot", "--window-size=1280,1600", f"--screenshot={shot}", url)
    assert res.returncode == 0 and shot.is_file(), res.stderr[-2000:]
    from PIL import Image, ImageStat
    im = Image.open(shot).convert("L")
    assert im.size == (1280, 1600)
    stat = ImageStat.Stat(im)
    assert stat.stddev[0] > 10, "the screenshot is blank"
    hist = im.histogram()
    assert sum(hist[:200]) / (im.size[0] * im.size[1]) > 0.01, "the screenshot has almost no ink"


def test_missing_control_and_revised_after_data_are_shown(tmp_path):
    """An E claim with no control reads 'missing' in the control column (and cannot PASS);
    a criterion revised after data is marked in the tolerance cell and explained in the
    details."""
    from theorems.claims import ClaimRegistry
    reg = ClaimRegistry()

    @reg.claim("Z.rep.nocontrol", kind="E", paper="thm:toy", statement="an empirical pass without a control")
    def _nc(ctx):
        return Evidence(passed=True, measured=1.0, tried="1 toy run")

    @reg.claim("Z.rep.revised", kind="E", paper="thm:toy", statement="a band chosen after the data",
               reference=1.0, tolerance=0.25)
    def _rv(ctx):
        return Evidence(passed=True, measured=1.1, tried="1 toy run", reference=1.0, tolerance=0.25,
                        agrees=True, control=TOY_CONTROL,
                        revised_after_data={"what": "band 0.1 -> 0.25", "reason": "node spacing seen in run 1"})

    ctx = Context(quiet=True)
    results = [run_claim(c, ctx) for c in reg]
    assert [r.verdict for r in results] == [Verdict.INCONCLUSIVE, Verdict.PASS]
    out = R.write_report(tmp_path / "r", results, META, registry=reg,
                         declared=[DeclaredClaim(c.id, c.kind, c.statement) for c in reg], figures=False,
                         mutation_path=tmp_path / "none.json")
    md = out["md"].read_text(encoding="utf-8")
    nc = next(l for l in md.splitlines() if l.startswith("| `Z.rep.nocontrol` |"))
    rv = next(l for l in md.splitlines() if l.startswith("| `Z.rep.revised` |"))
    assert "| **missing** |" in nc and "cannot_discriminate: no control ran" in nc
    assert "| 0.25 (revised after data) |" in rv
    assert "**Revised after data** — band 0.1 -> 0.25. Reason: node spacing seen in run 1" in md
