"""The verdict snapshot (``audits/verdicts.json``) and the README block rendered from it.

``README.md`` must say what a fresh ``python verify.py --all`` prints. Its counts and its
table of every non-PASS claim live between ``<!-- verdicts:begin -->`` and
``<!-- verdicts:end -->`` and are written only by code, from the committed snapshot, which
is written only by code, from a results file of a full run::

    python verify.py --all --json /tmp/all.json
    python -m audits.readme --update /tmp/all.json   # snapshot + README block
    python -m audits.readme --check                  # README block == rendering of snapshot
    python -m audits.readme --check /tmp/all.json    # ... and this run == snapshot

Exit codes: 0 agree / written; 1 disagree (a diff or the claims that differ are printed);
2 cannot decide (unreadable or refused results file, README without the markers).

The snapshot (format ``topogates-verdicts/1``) keeps, per claim and in the run's order:
the verdict; for INCONCLUSIVE its reason category; for a claim with a paper number
``agrees`` / ``differs``; for a non-PASS claim its one-line statement (the README table
needs it). It also keeps the summary counts, derived from those verdicts, and the run's
seed and hypothesis profile (a verdict can depend on them). It keeps nothing that varies
between two runs of the same code (times, paths, measured values), so it is byte-identical
when the verdicts are.

A results file is refused (exit 2) unless it is a ``--all`` run (``mode`` "all") of the
results format, without harness errors (``harness_error``, registry-check errors, exit
code 2), not restricted by ``--only``, and, for the CLI, covers exactly the claim IDs
``verify.py --all`` runs (registered ∪ declared in CLAIMS.md: a declared claim without a
check is a TODO row of the run, so it is in the snapshot too).

The hand-written "Findings" prose outside the block is checked as well
(:func:`prose_problems`): every REFUTED claim of the snapshot is named there, and every
bullet of the Findings list starts with a claim the snapshot calls REFUTED.

:func:`compare_with_snapshot` is what ``verify.py --all`` calls to say whether README.md /
audits/verdicts.json agree with the run it just made.
"""
from __future__ import annotations

import argparse
import difflib
import json
import re
import shlex
import sys
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

__all__ = ["SNAPSHOT_FORMAT", "RESULTS_FORMAT", "BEGIN", "END", "VERDICTS", "SNAPSHOT_PATH",
           "README_PATH", "ResultsRefused", "validate_results", "snapshot_from_results",
           "dump_snapshot", "load_snapshot", "render_block", "readme_block", "replace_block",
           "compare_with_snapshot", "compare_snapshots", "agreement_lines", "prose_problems",
           "check_readme", "expected_claim_ids", "main"]

ROOT = Path(__file__).resolve().parents[1]
SNAPSHOT_PATH = Path(__file__).resolve().with_name("verdicts.json")
README_PATH = ROOT / "README.md"
SNAPSHOT_FORMAT = "topogates-verdicts/1"
RESULTS_FORMAT = "topogates-verify-results/1"
BEGIN = "<!-- verdicts:begin -->"
END = "<!-- verdicts:end -->"
#: every verdict, in the order the counts are printed
VERDICTS = ("PASS", "FAIL", "REFUTED", "INCONCLUSIVE", "SKIP", "TODO")
STATEMENT_WIDTH = 110


class ResultsRefused(ValueError):
    """A results file that cannot stand for a fresh ``verify.py --all`` (exit 2)."""


# --------------------------------------------------------------------------- snapshot


def _one_line(text: Any, width: int = STATEMENT_WIDTH) -> str:
    s = " ".join(str(text or "").split())
    return s if len(s) <= width else s[: width - 1].rstrip() + "…"


def validate_results(doc: Any, expected_ids: Iterable[str] | None = None) -> None:
    """Raise :class:`ResultsRefused` unless ``doc`` is a complete, clean ``--all`` run."""
    if not isinstance(doc, Mapping):
        raise ResultsRefused("not a results document (expected a JSON object)")
    if doc.get("format") != RESULTS_FORMAT:
        raise ResultsRefused(f"format {doc.get('format')!r}, expected {RESULTS_FORMAT!r}")
    if doc.get("mode") != "all":
        raise ResultsRefused(f"mode {doc.get('mode')!r}: the README states what "
                             f"`python verify.py --all` prints; give the results of a --all run")
    rows = doc.get("results")
    if not isinstance(rows, list) or not rows:
        raise ResultsRefused("no results")
    ids = [r.get("id") if isinstance(r, Mapping) else None for r in rows]
    if any(not isinstance(i, str) or not i for i in ids):
        raise ResultsRefused("a result without an ID")
    dup = sorted({i for i in ids if ids.count(i) > 1})
    if dup:
        raise ResultsRefused(f"duplicate claim IDs: {', '.join(dup)}")
    bad = [f"{r['id']} {r.get('verdict')!r}" for r in rows if r.get("verdict") not in VERDICTS]
    if bad:
        raise ResultsRefused(f"unknown verdicts: {', '.join(bad)}")
    herr = [r["id"] for r in rows if r.get("harness_error")]
    nerr = (doc.get("summary") or {}).get("harness_errors") or 0
    reg_err = (doc.get("registry_check") or {}).get("errors") or []
    if herr or nerr or reg_err or doc.get("exit_code") == 2:
        what = []
        if herr or nerr:
            what.append(f"harness errors in {', '.join(herr) or f'{nerr} claims'}")
        if reg_err:
            what.append(f"{len(reg_err)} registry-check errors")
        if doc.get("exit_code") == 2 and not what:
            what.append("exit code 2")
        raise ResultsRefused("the harness could not run everything (" + "; ".join(what) +
                             "): fix that and rerun `python verify.py --all`")
    cmd = doc.get("command")
    if isinstance(cmd, str):
        try:
            argv = shlex.split(cmd)
        except ValueError:
            argv = cmd.split()
        if any(a == "--only" or a.startswith("--only=") for a in argv):
            raise ResultsRefused(f"a partial run ({cmd!r}): give the results of "
                                 f"`python verify.py --all` without --only")
    for r in rows:
        if r["verdict"] == "INCONCLUSIVE" and not (r.get("inconclusive") or {}).get("category"):
            raise ResultsRefused(f"{r['id']}: INCONCLUSIVE without a reason category")
    counts = (doc.get("summary") or {}).get("verdicts") or {}
    mine = _count(r["verdict"] for r in rows)
    off = [f"{k} {v} (rows say {mine.get(k, 0)})" for k, v in counts.items() if mine.get(k, 0) != v]
    if off:
        raise ResultsRefused(f"summary counts disagree with the rows: {', '.join(off)}")
    if expected_ids is not None:
        exp = set(expected_ids)
        missing, extra = sorted(exp - set(ids)), sorted(set(ids) - exp)
        if missing or extra:
            parts = []
            if missing:
                parts.append(f"{len(missing)} claims not in the results ({', '.join(missing[:8])}"
                             f"{', ...' if len(missing) > 8 else ''})")
            if extra:
                parts.append(f"{len(extra)} unknown claims ({', '.join(extra[:8])}"
                             f"{', ...' if len(extra) > 8 else ''})")
            raise ResultsRefused("the results do not cover the claims of `verify.py --all`: "
                                 + "; ".join(parts) + " (an --only run, or stale results?)")


def _count(verdicts: Iterable[str]) -> dict[str, int]:
    out = {v: 0 for v in VERDICTS}
    for v in verdicts:
        out[v] += 1
    return out


def _paper_word(agrees: Any) -> str | None:
    return None if agrees is None else ("agrees" if agrees else "differs")


def _control_word(r: Mapping) -> str | None:
    """"discriminates" / "blind" / "missing" for an E/R claim that ran (as
    :func:`audits.runner.control_word`, from the JSON form of a result)."""
    from theorems.claims import needs_control
    if not needs_control(str(r.get("kind") or "")) or r["verdict"] in ("SKIP", "TODO") or r.get("error"):
        return None
    ctl = r.get("control")
    if not ctl:
        return "missing"
    return "discriminates" if ctl.get("discriminates") else "blind"


def snapshot_from_results(doc: Mapping, expected_ids: Iterable[str] | None = None) -> dict:
    """The snapshot of a validated ``--all`` results document."""
    validate_results(doc, expected_ids)
    claims = []
    for r in doc["results"]:
        c: dict[str, Any] = {"id": r["id"], "verdict": r["verdict"]}
        paper = _paper_word(r.get("agrees"))
        if paper is not None:
            c["paper"] = paper
        if r["verdict"] == "INCONCLUSIVE":
            c["inconclusive"] = r["inconclusive"]["category"]
        ctl = _control_word(r)
        if ctl is not None:
            c["control"] = ctl
        if r["verdict"] != "PASS":
            c["statement"] = _one_line(r.get("statement"))
        claims.append(c)
    return {"format": SNAPSHOT_FORMAT,
            "run": {"mode": doc["mode"], "seed": doc.get("seed"), "profile": doc.get("profile")},
            "summary": _summary(claims), "claims": claims}


def _summary(claims: Sequence[Mapping]) -> dict:
    return {"claims": len(claims), "verdicts": _count(c["verdict"] for c in claims),
            "paper": {"agrees": sum(c.get("paper") == "agrees" for c in claims),
                      "differs": sum(c.get("paper") == "differs" for c in claims)}}


def dump_snapshot(snap: Mapping) -> str:
    """Canonical bytes: sorted keys, one-space indent, UTF-8 text, trailing newline."""
    return json.dumps(snap, indent=1, sort_keys=True, ensure_ascii=False, allow_nan=False) + "\n"


def load_snapshot(path: Path | None = None) -> dict:
    path = Path(path) if path is not None else SNAPSHOT_PATH
    snap = json.loads(path.read_text(encoding="utf-8"))
    if snap.get("format") != SNAPSHOT_FORMAT:
        raise ValueError(f"{path}: format {snap.get('format')!r}, expected {SNAPSHOT_FORMAT!r}")
    if snap.get("summary") != _summary(snap["claims"]):
        raise ValueError(f"{path}: summary does not match its claims (edited by hand?); "
                         f"regenerate it with `python -m audits.readme --update RESULTS.json`")
    return snap


# --------------------------------------------------------------------------- rendering


def _md_cell(s: str) -> str:
    return s.replace("\\", "\\\\").replace("|", "\\|")


def counts_sentence(snap: Mapping) -> str:
    v = snap["summary"]["verdicts"]
    return "`python verify.py --all` currently reports " + \
        ", ".join(f"{k} {v.get(k, 0)}" for k in VERDICTS)


def render_block(snap: Mapping) -> str:
    """The README text between the markers (markers excluded), from the snapshot alone."""
    from theorems.claims import INCONCLUSIVE_CATEGORIES
    s = snap["summary"]
    differs = [c["id"] for c in snap["claims"] if c.get("paper") == "differs"]
    run = snap.get("run") or {}
    lines = ["<!-- generated from audits/verdicts.json by `python -m audits.readme --update "
             "RESULTS.json`; do not edit by hand -->",
             counts_sentence(snap),
             f"({s['claims']} claims, the paper-arithmetic claims `A.arith.*` included; seed "
             f"{run.get('seed')}, hypothesis profile `{run.get('profile')}`): "
             f"{s['paper']['differs']} claims carry a paper number that our measurement does "
             f"not reproduce (`differs`), {s['paper']['agrees']} one that it reproduces (`agrees`).",
             ""]
    rest = [c for c in snap["claims"] if c["verdict"] != "PASS"]
    if rest:
        lines += ["| claim | verdict | paper number | statement |", "|---|---|---|---|"]
        for c in rest:
            st = c.get("statement", "")
            if c["verdict"] == "INCONCLUSIVE":
                cat = c.get("inconclusive", "")
                st = f"*{INCONCLUSIVE_CATEGORIES.get(cat, cat)}*: {st}"
            lines.append(f"| `{c['id']}` | {c['verdict']} | {c.get('paper', '')} | "
                         f"{_md_cell(st)} |")
    else:
        lines.append("Every claim PASSes.")
    if differs:
        lines += ["", f"Claims whose paper number differs ({len(differs)}): "
                  + ", ".join(f"`{i}`" for i in differs) + "."]
    return "\n".join(lines)


def _split(text: str) -> tuple[str, str, str]:
    """(before, inside, after) around the markers; ValueError unless exactly one pair."""
    if text.count(BEGIN) != 1 or text.count(END) != 1:
        raise ValueError(f"README.md must contain exactly one {BEGIN} and one {END} "
                         f"(found {text.count(BEGIN)} and {text.count(END)})")
    before, _, rest = text.partition(BEGIN)
    inside, _, after = rest.partition(END)
    if END in before:
        raise ValueError(f"{END} comes before {BEGIN} in README.md")
    return before, inside, after


def readme_block(text: str) -> str:
    """The README text between the markers, without the newlines next to them."""
    return _split(text)[1].strip("\n")


def replace_block(text: str, block: str) -> str:
    before, _, after = _split(text)
    return f"{before}{BEGIN}\n{block}\n{END}{after}"


# --------------------------------------------------------------------------- comparison


def _describe(c: Mapping | None) -> str:
    if c is None:
        return "absent"
    out = c["verdict"]
    if c.get("inconclusive"):
        out += f" ({c['inconclusive']})"
    if c.get("paper"):
        out += f", paper number {c['paper']}"
    return out


def compare_snapshots(new: Mapping, old: Mapping) -> list[str]:
    """One message per claim whose verdict, INCONCLUSIVE category or paper agreement
    differs between snapshot ``new`` (this run) and ``old`` (committed), in run order."""
    key = ("verdict", "inconclusive", "paper")
    a = {c["id"]: c for c in new["claims"]}
    b = {c["id"]: c for c in old["claims"]}
    ids = list(a) + [i for i in b if i not in a]
    out = []
    for cid in ids:
        x, y = a.get(cid), b.get(cid)
        if x is not None and y is not None and all(x.get(k) == y.get(k) for k in key):
            continue
        if x is None:
            out.append(f"{cid}: not in this run (snapshot: {_describe(y)})")
        elif y is None:
            out.append(f"{cid}: this run {_describe(x)}, not in the snapshot")
        else:
            out.append(f"{cid}: this run {_describe(x)}, snapshot {_describe(y)}")
    return out


def compare_with_snapshot(results: Mapping, snapshot: Mapping | Path | None = None) -> list[str]:
    """Messages for every claim whose verdict (or INCONCLUSIVE category, or paper
    agreement) in the results document ``results`` (``runner.results_json``) differs from
    the committed snapshot; ``[]`` when README.md / audits/verdicts.json agree with it.

    A results document that cannot stand for ``verify.py --all`` (another mode, harness
    errors) gives one message saying why."""
    snap = snapshot if isinstance(snapshot, Mapping) else load_snapshot(snapshot)
    try:
        new = snapshot_from_results(results)
    except ResultsRefused as exc:
        return [f"not comparable with audits/verdicts.json: {exc}"]
    out = compare_snapshots(new, snap)
    if out and new.get("run") != snap.get("run"):
        r, s = new.get("run") or {}, snap.get("run") or {}
        out.append(f"(this run: seed {r.get('seed')}, profile {r.get('profile')}; "
                   f"snapshot: seed {s.get('seed')}, profile {s.get('profile')})")
    return out


def agreement_lines(results: Mapping, snapshot: Mapping | Path | None = None) -> list[str]:
    """What ``verify.py --all`` prints after its summary: one line when README.md /
    audits/verdicts.json agree with ``results``, else a heading and one line per claim.
    Never raises (a missing or broken snapshot is reported as a line)."""
    try:
        diffs = compare_with_snapshot(results, snapshot)
    except (OSError, ValueError, KeyError, TypeError) as exc:
        return [f"README.md/audits/verdicts.json: cannot compare ({type(exc).__name__}: {exc})"]
    if not diffs:
        return ["README.md/audits/verdicts.json agree with this run"]
    n = sum(not d.startswith(("(", "not comparable")) for d in diffs)
    head = (f"README.md/audits/verdicts.json disagree with this run on {n} claims "
            f"(python verify.py --all --json R.json && python -m audits.readme --update R.json):"
            if n else "README.md/audits/verdicts.json:")
    return [head] + [f"  {d}" for d in diffs]


_ID = re.compile(r"`([A-Z][A-Za-z0-9]*(?:\.[A-Za-z0-9_]+)+)`")


def _findings(text: str) -> str:
    """The "## Findings" section of the README, without the generated block."""
    before, _, after = _split(text)
    text = before + after
    m = re.search(r"^## Findings.*?$(.*?)(?=^## |\Z)", text, flags=re.M | re.S)
    return m.group(1) if m else ""


def _bullets(prose: str) -> list[str]:
    """Markdown list items ("- " plus their indented continuation lines), each one line."""
    items: list[str] = []
    cur: str | None = None
    for line in prose.splitlines():
        if line.startswith("- "):
            if cur:
                items.append(cur)
            cur = line[2:].strip()
        elif cur is not None and line.startswith("  ") and line.strip():
            cur += " " + line.strip()
        else:
            if cur:
                items.append(cur)
            cur = None
    if cur:
        items.append(cur)
    return items


def _subjects(item: str) -> list[str]:
    """Claim IDs a Findings bullet states something about: those outside parentheses,
    except one followed by "PASS" (e.g. "our restatement `X.corrected` PASSes")."""
    out, depth = [], 0
    i = 0
    while i < len(item):
        ch = item[i]
        if ch == "(":
            depth += 1
        elif ch == ")":
            depth = max(0, depth - 1)
        elif ch == "`":
            j = item.find("`", i + 1)
            if j < 0:
                break
            m = _ID.fullmatch(item[i:j + 1])
            if m and depth == 0 and not item[j + 1:].lstrip().startswith("PASS"):
                out.append(m.group(1))
            i = j
        i += 1
    return out


#: the INCONCLUSIVE list's bullets open with one of these labels (theorems.claims categories)
_CATEGORY_LABELS = {"premise not met": "premise", "vacuous at our sizes": "vacuous",
                    "not significant": "not_significant", "cannot discriminate": "cannot_discriminate"}


def _lists(prose: str) -> list[tuple[str, list[str]]]:
    """(the paragraph line that introduces a list, the list's bullets), in order."""
    out: list[tuple[str, list[str]]] = []
    intro, block = "", []
    for line in prose.splitlines() + [""]:
        if line.startswith("- ") or (block and line.startswith("  ") and line.strip()):
            block.append(line)
            continue
        if block:
            out.append((intro, _bullets("\n".join(block))))
            block = []
        if line.strip():
            intro = line.strip()
    return out


def prose_problems(text: str, snap: Mapping) -> list[str]:
    """The hand-written Findings prose against the snapshot: every REFUTED and every
    INCONCLUSIVE claim is named there; every claim a bullet is about (:func:`_subjects`)
    has the verdict its list is introduced with ("The REFUTED statements ...",
    "INCONCLUSIVE, with the reason ..."), and in the INCONCLUSIVE list the category its
    bullet's label names ("premise not met: ...")."""
    verdict = {c["id"]: c["verdict"] for c in snap["claims"]}
    category = {c["id"]: c.get("inconclusive") for c in snap["claims"]}
    prose = _findings(text)
    if not prose:
        return ["README.md has no '## Findings' section"]
    named = set(_ID.findall(prose))
    out = [f"{cid}: {v}, but the Findings prose of README.md does not explain it"
           for cid, v in verdict.items() if v in ("REFUTED", "INCONCLUSIVE") and cid not in named]
    for intro, items in _lists(prose):
        want = "REFUTED" if "REFUTED" in intro else ("INCONCLUSIVE" if "INCONCLUSIVE" in intro else None)
        if want is None:
            continue
        for item in items:
            subjects = [i for i in _subjects(item) if i in verdict]
            if not subjects:
                out.append(f"Findings bullet names no known claim: {item[:60]!r}")
            label = next((c for lab, c in _CATEGORY_LABELS.items() if item.startswith(lab)), None)
            if want == "INCONCLUSIVE" and label is None:
                out.append(f"Findings bullet of the INCONCLUSIVE list opens with no category label "
                           f"({', '.join(_CATEGORY_LABELS)}): {item[:60]!r}")
            for cid in subjects:
                if verdict[cid] != want:
                    out.append(f"{cid}: the Findings prose lists it among the {want} statements, "
                               f"but the snapshot says {verdict[cid]}")
                elif want == "INCONCLUSIVE" and label and category.get(cid) != label:
                    out.append(f"{cid}: the Findings prose gives the category {label}, "
                               f"but the snapshot says {category.get(cid)}")
    unknown = sorted(i for i in named if i not in verdict and not i.endswith(".*")
                     and i.split(".")[0] in {c.split(".")[0] for c in verdict})
    out += [f"{cid}: named in the Findings prose, but not a claim" for cid in unknown]
    return out


def check_readme(text: str, snap: Mapping) -> list[str]:
    """Problems of README ``text`` against snapshot ``snap``: a unified diff when the
    block is not the rendering of the snapshot, then :func:`prose_problems`."""
    want, have = render_block(snap), readme_block(text)
    out = []
    if have != want:
        diff = difflib.unified_diff(have.splitlines(), want.splitlines(),
                                    "README.md (block)", "rendering of audits/verdicts.json",
                                    lineterm="")
        out.append("README.md block differs from the rendering of audits/verdicts.json "
                   "(run `python -m audits.readme --update RESULTS.json`):\n" + "\n".join(diff))
    return out + prose_problems(text, snap)


def expected_claim_ids() -> list[str]:
    """The claim IDs ``verify.py --all`` runs: registered ∪ declared in CLAIMS.md."""
    import theorems
    from theorems.claims import declared_claims
    return sorted(set(theorems.load_claims().ids()) | {d.id for d in declared_claims()})


# --------------------------------------------------------------------------- CLI


def _read_results(path: Path) -> Any:
    try:
        return json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise ResultsRefused(f"cannot read {path}: {exc}") from exc


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m audits.readme", description=__doc__.split("\n\n")[0])
    act = p.add_mutually_exclusive_group(required=True)
    act.add_argument("--update", metavar="RESULTS.json",
                     help="write audits/verdicts.json and the README block from a --all results file")
    act.add_argument("--check", nargs="?", const="", metavar="RESULTS.json",
                     help="README block == rendering of the snapshot; with a results file, "
                          "also this run's verdicts == the snapshot")
    act.add_argument("--render", action="store_true", help="print the block rendered from the snapshot")
    p.add_argument("--snapshot", type=Path, default=SNAPSHOT_PATH, help=argparse.SUPPRESS)
    p.add_argument("--readme", type=Path, default=README_PATH, help=argparse.SUPPRESS)
    args = p.parse_args(argv)

    def err(msg: str) -> int:
        print(f"audits.readme: {msg}", file=sys.stderr)
        return 2

    if args.update:
        try:
            snap = snapshot_from_results(_read_results(Path(args.update)), expected_claim_ids())
            text = args.readme.read_text(encoding="utf-8")
            new_text = replace_block(text, render_block(snap))
        except (ResultsRefused, ValueError, OSError) as exc:
            return err(f"refused {args.update}: {exc}" if isinstance(exc, ResultsRefused) else str(exc))
        old = None
        if args.snapshot.exists():
            try:
                old = load_snapshot(args.snapshot)
            except (ValueError, OSError):
                old = None
        args.snapshot.write_text(dump_snapshot(snap), encoding="utf-8")
        if new_text != text:
            args.readme.write_text(new_text, encoding="utf-8")
        changes = compare_snapshots(snap, old) if old is not None else ["(no previous snapshot)"]
        for line in changes:
            print(line)
        print(f"wrote {args.snapshot} ({len(changes) if old is not None else 'all'} claims changed); "
              f"{args.readme}: {'block rewritten' if new_text != text else 'unchanged'}")
        print(counts_sentence(snap))
        for msg in prose_problems(new_text, snap):
            print(f"warning: {msg} (edit the Findings prose by hand)")
        return 0

    try:
        snap = load_snapshot(args.snapshot)
    except (ValueError, OSError) as exc:
        return err(str(exc))
    if args.render:
        print(render_block(snap))
        return 0
    try:
        problems = check_readme(args.readme.read_text(encoding="utf-8"), snap)
    except (ValueError, OSError) as exc:
        return err(str(exc))
    if args.check:
        try:
            doc = _read_results(Path(args.check))
            snapshot_from_results(doc, expected_claim_ids())  # refuse before comparing
        except ResultsRefused as exc:
            return err(f"refused {args.check}: {exc}")
        diffs = compare_with_snapshot(doc, snap)
        if diffs:
            problems.append(f"{args.check} disagrees with audits/verdicts.json on "
                            f"{sum(not d.startswith('(') for d in diffs)} claims:\n  "
                            + "\n  ".join(diffs))
    for msg in problems:
        print(msg)
    if problems:
        return 1
    print("README.md agrees with audits/verdicts.json" +
          (f", and {args.check} with both" if args.check else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
