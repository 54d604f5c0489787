"""Claims, evidence and verdicts: the contract every theorem module writes against.

A *claim* is one statement of the paper with a stable ID from ``CLAIMS.md``, declared
once, next to the function that checks it::

    @claim("T1.b.lipschitz", kind="P", paper="thm:t1-app (b)",
           statement="|r(u)-r(v)| <= d_G(u,v) for all u,v",
           code=("topogates.carrier.radial_coordinate",))
    def lipschitz(ctx, *, radial=radial_coordinate):
        out = run_property(graphs(), lambda g: ..., ctx=ctx)
        return Evidence(passed=out.passed, measured=..., tried=out.tried,
                        counterexample=out.counterexample)

The check receives a :class:`Context` and keyword-only *overrides*; a negative test
injects a deliberately wrong implementation through them
(``run_claim("T1.b.lipschitz", ctx, radial=broken)``) and asserts ``FAIL``.

Verdict derivation (:func:`derive_verdict`), in this order::

    evidence.skip_reason is not None   -> SKIP
    evidence.refuted                   -> REFUTED   (needs a pinned counterexample)
    evidence.inconclusive is not None  -> INCONCLUSIVE (a reason category + a reason)
    evidence.passed                    -> PASS
    otherwise                          -> FAIL
    the check raised                   -> FAIL      (traceback summary in details)
    declared in CLAIMS.md, no check    -> TODO

then, for a claim whose kind contains E or R, a PASS without a ``control`` whose
``discriminates`` is True becomes INCONCLUSIVE (``cannot_discriminate``,
:func:`enforce_control`): a PASS must have been able to fail here.

Registries of claims are :class:`ClaimRegistry` objects. The global one
(:data:`REGISTRY`, re-exported as ``theorems.CLAIMS``) is filled by the module-level
:func:`claim` decorator; tests build isolated ones (``ClaimRegistry()``) and use
their ``.claim`` / ``.registry_writer`` methods so the global registry is never touched.
"""
from __future__ import annotations

import contextlib
import dataclasses
import enum
import fnmatch
import hashlib
import importlib
import inspect
import math
import re
import sys
import time
import traceback
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator, Mapping, Sequence

import numpy as np

__all__ = [
    "result_of",
    "REPO_ROOT", "Evidence", "Verdict", "Claim", "Context", "Result", "ClaimRegistry",
    "ClaimDeclarationError", "SkipClaim", "REGISTRY", "claim", "run_claim",
    "derive_verdict", "DeclaredClaim", "declared_claims", "declared_claim_ids",
    "parse_claims_md", "resolve_code_path", "within", "printed_tolerance",
    "to_jsonable", "KINDS", "INCONCLUSIVE_CATEGORIES", "needs_control", "enforce_control",
]

REPO_ROOT = Path(__file__).resolve().parents[1]
SHARED_CLAIMS_MD = REPO_ROOT.parent / "shared" / "CLAIMS.md"
INVENTORY = Path(__file__).resolve().parent / "claims_inventory.txt"

_ID_RE = re.compile(r"^[A-Z][A-Za-z0-9]*(\.[A-Za-z0-9_]+)+$")
_KIND_RE = re.compile(r"^[PERA](/[PERA])*$")
_LABEL_RE = re.compile(r"^[a-z]+:[A-Za-z0-9_.:-]+$")
KINDS = {"P": "property-based", "E": "empirical", "R": "registry", "A": "paper arithmetic"}


class ClaimDeclarationError(ValueError):
    """A claim is declared wrongly (duplicate ID, bad kind, bad check signature, ...)."""


class SkipClaim(Exception):
    """Raise inside a check to mark it SKIP with ``str(exc)`` as the reason."""


# --------------------------------------------------------------------------- evidence


@dataclass(frozen=True)
class Evidence:
    """What one run of a check established.

    passed:         the statement held on everything tried
    measured:       short JSON-able summary of what was measured
    tried:          how much was tried ("300 hypothesis examples", "5 seeds x 40 domains")
    reference:      the paper's printed number, or None
    tolerance:      tolerance used for the comparison with ``reference``
    agrees:         reference comparison under the declared tolerance (None: no number)
    refuted:        the paper's statement, encoded faithfully, is false (pinned
                    counterexample confirmed) -- verdict REFUTED
    counterexample: JSON-able counterexample (required when ``refuted``)
    explanation:    prose, in the paper's terms
    details:        anything else (JSON-able), e.g. per-seed numbers
    skip_reason:    set -> verdict SKIP
    inconclusive:   set -> verdict INCONCLUSIVE: ``{"category": one of
                    INCONCLUSIVE_CATEGORIES, "reason": prose}``; the check ran, but
                    what it found neither certifies nor refutes the statement here
    control:        for an empirical or registry check (kind contains E or R), the
                    same check on input whose outcome is known: where the statement
                    should fail for a check that passes here (``discriminates``: the
                    check failed there), where it holds by construction for a check
                    that refutes or fails here (``discriminates``: the check passed
                    there). ``{"what", "result", "discriminates"}``. An E/R PASS
                    without a discriminating control is INCONCLUSIVE
                    ("cannot_discriminate"): see :func:`enforce_control`.
    revised_after_data: a criterion (band, tolerance, reading) changed after a first
                    look at data: ``{"what", "reason"}`` or a list of them; the
                    report shows it. ``details["revised_after_data"]`` is lifted here.
    """

    passed: bool
    measured: Any
    tried: str
    reference: Any = None
    tolerance: Any = None
    agrees: bool | None = None
    refuted: bool = False
    counterexample: Any = None
    explanation: str = ""
    details: dict = field(default_factory=dict)
    skip_reason: str | None = None
    inconclusive: Mapping[str, str] | None = None
    control: Mapping[str, Any] | None = None
    revised_after_data: Any = None

    @classmethod
    def skip(cls, reason: str, **kw: Any) -> "Evidence":
        """Evidence for a check that cannot run here (verdict SKIP)."""
        return cls(passed=False, measured=None, tried="not run", skip_reason=reason, **kw)


#: why a check that ran gives neither PASS nor REFUTED (DESIGN.md, "Verdicts")
INCONCLUSIVE_CATEGORIES = {
    "premise": "premise not met at our operating point",
    "vacuous": "the stated bound is vacuous at our sizes",
    "not_significant": "not significant",
    "cannot_discriminate": "the check cannot discriminate here",
}


class Verdict(str, enum.Enum):
    PASS = "PASS"
    FAIL = "FAIL"
    REFUTED = "REFUTED"
    INCONCLUSIVE = "INCONCLUSIVE"
    SKIP = "SKIP"
    TODO = "TODO"

    def __str__(self) -> str:  # "PASS", not "Verdict.PASS"
        return self.value


def derive_verdict(ev: Evidence) -> Verdict:
    """SKIP if skip_reason; REFUTED if refuted; INCONCLUSIVE if inconclusive; PASS if
    passed; else FAIL."""
    if ev.skip_reason is not None:
        return Verdict.SKIP
    if ev.refuted:
        return Verdict.REFUTED
    if ev.inconclusive is not None:
        return Verdict.INCONCLUSIVE
    if ev.passed:
        return Verdict.PASS
    return Verdict.FAIL


def _evidence_problems(ev: Evidence) -> list[str]:
    """Harness invariants on Evidence; a violation makes the verdict FAIL."""
    problems = []
    if not isinstance(ev.passed, (bool, np.bool_)):
        problems.append(f"Evidence.passed must be bool, got {type(ev.passed).__name__}")
    if ev.skip_reason is None and ev.refuted:
        if ev.counterexample is None:
            problems.append("Evidence.refuted=True without a pinned counterexample")
        if ev.passed:
            problems.append("Evidence.refuted=True and passed=True contradict each other")
    if ev.agrees is not None and not isinstance(ev.agrees, (bool, np.bool_)):
        problems.append(f"Evidence.agrees must be bool or None, got {type(ev.agrees).__name__}")
    if not isinstance(ev.tried, str) or (ev.skip_reason is None and not ev.tried):
        problems.append("Evidence.tried must say how much was tried")
    if not isinstance(ev.details, dict):
        problems.append("Evidence.details must be a dict")
    if ev.inconclusive is not None:
        inc = ev.inconclusive
        if not isinstance(inc, Mapping) or inc.get("category") not in INCONCLUSIVE_CATEGORIES \
                or not inc.get("reason"):
            problems.append(f"Evidence.inconclusive must be {{'category': one of "
                            f"{sorted(INCONCLUSIVE_CATEGORIES)}, 'reason': str}}, got {inc!r}")
        if ev.refuted:
            problems.append("Evidence.inconclusive and refuted=True contradict each other")
    if ev.control is not None:
        ctl = ev.control
        if not isinstance(ctl, Mapping) or not {"what", "result", "discriminates"} <= set(ctl) \
                or not isinstance(ctl.get("discriminates"), (bool, np.bool_)):
            problems.append("Evidence.control must be {'what': str, 'result': ..., "
                            "'discriminates': bool}")
    rev = ev.revised_after_data
    if rev is not None:
        items = rev if isinstance(rev, (list, tuple)) else [rev]
        if not items or not all(isinstance(i, Mapping) and i.get("what") and i.get("reason")
                                for i in items):
            problems.append("Evidence.revised_after_data must be {'what': str, 'reason': str} "
                            f"or a non-empty list of them, got {rev!r}")
    return problems


def needs_control(kind: str) -> bool:
    """An empirical or registry claim (kind ``E``, ``R`` or a combination containing
    one, e.g. ``P/E``, ``R/A``) must show its check can fail here (DESIGN.md, "Verdicts")."""
    return bool({"E", "R"} & set(kind.split("/")))


def enforce_control(kind: str, ev: Evidence) -> Evidence:
    """The harness side of "a PASS says this check could have failed here".

    For a claim with :func:`needs_control`, evidence that would PASS without a
    ``control``, or with one whose ``discriminates`` is False, is turned into
    INCONCLUSIVE (``cannot_discriminate``) with the reason. Everything else is returned
    unchanged. This is applied by :func:`run_claim`, so no check can opt out.
    """
    if not needs_control(kind) or derive_verdict(ev) is not Verdict.PASS:
        return ev
    ctl = ev.control
    if ctl is None:
        reason = ("no control ran: the check was never shown to fail on input where the "
                  "statement should fail")
    elif not ctl.get("discriminates"):
        reason = (f"the control does not discriminate: {ctl.get('what', '?')} -> "
                  f"{_short(ctl.get('result'))}")
    else:
        return ev
    return dataclasses.replace(ev, inconclusive={"category": "cannot_discriminate", "reason": reason,
                                                 "enforced": "harness"})


def _short(x: Any, limit: int = 160) -> str:
    t = x if isinstance(x, str) else repr(to_jsonable(x))
    return t if len(t) <= limit else t[:limit - 1] + "…"


# --------------------------------------------------------------------------- claims


@dataclass(frozen=True)
class Claim:
    """One declared statement of the paper and the function that checks it."""

    id: str                      # stable ID from CLAIMS.md, e.g. "T1.b.lipschitz"
    kind: str                    # 'P', 'E', 'R', 'A' or combos 'P/E', 'R/A', 'E/A'
    paper: str                   # paper label, e.g. "thm:t1-app (b)"
    statement: str               # one line
    code: tuple[str, ...]        # dotted paths (import + getattr) of the code under check
    registry: str | None         # registry file stem read by the check, or None
    reference: Any               # the paper's printed number, or None
    tolerance: Any               # tolerance declared in advance for `reference`
    tolerance_reason: str        # why that tolerance (printed digits, seed spread, ...)
    depends: tuple[str, ...]     # claim IDs whose results this check consumes or the proof uses
    func: Callable[..., Evidence] = dataclasses.field(compare=False, repr=False)
    # the dependency graph (audits.theorem_map), one source: the paper result this claim
    # encodes and the results its statement and its proof use (LaTeX labels, as the
    # \uses{} of a Lean blueprint: statement-uses and proof-uses kept apart)
    node: str | None = None      # e.g. "thm:t2"; None: a group of its own ("group:A")
    uses: tuple[str, ...] = ()   # labels the statement uses (definitions, e.g. "def:eta")
    proof_uses: tuple[str, ...] = ()  # labels the paper's proof uses (Appendix B)

    @property
    def kinds(self) -> tuple[str, ...]:
        return tuple(self.kind.split("/"))

    @property
    def override_names(self) -> tuple[str, ...]:
        """Names of the keyword-only overrides the check accepts."""
        return tuple(p.name for p in inspect.signature(self.func).parameters.values()
                     if p.kind is p.KEYWORD_ONLY)

    def run(self, ctx: "Context | None" = None, **overrides: Any) -> "Result":
        return run_claim(self, ctx, **overrides)


def _check_signature(cid: str, func: Callable) -> None:
    try:
        params = list(inspect.signature(func).parameters.values())
    except (TypeError, ValueError) as exc:  # pragma: no cover - builtins
        raise ClaimDeclarationError(f"{cid}: cannot inspect check signature: {exc}") from exc
    if not params or params[0].kind not in (params[0].POSITIONAL_ONLY,
                                            params[0].POSITIONAL_OR_KEYWORD):
        raise ClaimDeclarationError(
            f"{cid}: check {func.__qualname__} must take the Context as its first "
            f"positional parameter: def check(ctx, *, override=default) -> Evidence")
    for p in params[1:]:
        if p.kind is p.VAR_KEYWORD:
            continue
        if p.kind is not p.KEYWORD_ONLY or p.default is p.empty:
            raise ClaimDeclarationError(
                f"{cid}: parameter {p.name!r} of {func.__qualname__} must be keyword-only "
                f"with a default (overrides are injected as keywords)")


class ClaimRegistry:
    """An ordered registry of claims (by ID) and of registry writers (by name).

    ``theorems.CLAIMS`` is the global instance; tests create their own.
    ``source`` ("module:attribute") lets worker processes (``-j N``) re-import it.
    """

    def __init__(self, source: str | None = None) -> None:
        self._claims: dict[str, Claim] = {}
        self.writers: dict[str, Any] = {}   # name -> theorems.store.RegistryWriter
        self.source = source

    # -- mapping-ish interface
    def __iter__(self) -> Iterator[Claim]:
        return iter(list(self._claims.values()))

    def __len__(self) -> int:
        return len(self._claims)

    def __contains__(self, cid: object) -> bool:
        return cid in self._claims

    def __getitem__(self, cid: str) -> Claim:
        try:
            return self._claims[cid]
        except KeyError:
            raise KeyError(f"no registered claim with ID {cid!r}") from None

    def get(self, cid: str, default: Any = None) -> Any:
        return self._claims.get(cid, default)

    def ids(self) -> list[str]:
        return list(self._claims)

    def __repr__(self) -> str:
        return f"<ClaimRegistry {len(self)} claims, {len(self.writers)} writers>"

    # -- registration
    def add(self, c: Claim) -> Claim:
        old = self._claims.get(c.id)
        if old is not None:
            same_decl = (getattr(old.func, "__module__", None) == getattr(c.func, "__module__", 0)
                         and old.func.__qualname__ == c.func.__qualname__)
            if not same_decl:  # re-executing the same declaration (reload) replaces it
                raise ClaimDeclarationError(
                    f"duplicate claim ID {c.id!r}: declared by "
                    f"{old.func.__module__}.{old.func.__qualname__} and "
                    f"{c.func.__module__}.{c.func.__qualname__}")
        self._claims[c.id] = c
        return c

    def claim(self, id: str, *, kind: str, paper: str, statement: str,
              code: Sequence[str] = (), registry: str | None = None, reference: Any = None,
              tolerance: Any = None, tolerance_reason: str = "",
              depends: Sequence[str] = (), node: str | None = None, uses: Sequence[str] = (),
              proof_uses: Sequence[str] = ()) -> Callable[[Callable], Callable]:
        """Decorator registering ``func(ctx, **overrides) -> Evidence`` as claim ``id``.

        ``node`` / ``uses`` / ``proof_uses``: the claim's place in the paper's dependency
        graph (LaTeX labels; see :mod:`audits.theorem_map`)."""
        if not isinstance(id, str) or not _ID_RE.match(id):
            raise ClaimDeclarationError(f"claim ID {id!r} is not of the form T1.b.lipschitz")
        if not isinstance(kind, str) or not _KIND_RE.match(kind):
            raise ClaimDeclarationError(f"{id}: kind {kind!r} must be P, E, R, A or e.g. 'P/E'")
        if not paper or not isinstance(paper, str):
            raise ClaimDeclarationError(f"{id}: paper label is required (e.g. 'thm:t1-app (b)')")
        if not statement or not isinstance(statement, str) or "\n" in statement:
            raise ClaimDeclarationError(f"{id}: statement must be one non-empty line")
        if isinstance(code, str) or isinstance(depends, str):
            raise ClaimDeclarationError(f"{id}: code and depends are sequences, not strings")
        for path in code:
            if not isinstance(path, str) or not re.match(r"^[A-Za-z_][\w.]*$", path):
                raise ClaimDeclarationError(f"{id}: code path {path!r} is not a dotted path")
        for dep in depends:
            if not isinstance(dep, str) or not _ID_RE.match(dep):
                raise ClaimDeclarationError(f"{id}: depends entry {dep!r} is not a claim ID")
        if node is not None and (not isinstance(node, str) or not _LABEL_RE.match(node)):
            raise ClaimDeclarationError(f"{id}: node {node!r} is not a LaTeX label like 'thm:t2'")
        for field_name, labels in (("uses", uses), ("proof_uses", proof_uses)):
            if isinstance(labels, str):
                raise ClaimDeclarationError(f"{id}: {field_name} is a sequence of labels, not a string")
            for lab in labels:
                if not isinstance(lab, str) or not _LABEL_RE.match(lab):
                    raise ClaimDeclarationError(f"{id}: {field_name} entry {lab!r} is not a LaTeX label")
        if registry is not None and not re.match(r"^[a-z0-9][a-z0-9_\-]*$", str(registry)):
            raise ClaimDeclarationError(f"{id}: registry {registry!r} must be a file stem")
        if reference is not None and tolerance is None:
            raise ClaimDeclarationError(
                f"{id}: a paper reference needs a tolerance declared in advance")

        def deco(func: Callable) -> Callable:
            _check_signature(id, func)
            self.add(Claim(id=id, kind=kind, paper=paper, statement=statement,
                           code=tuple(code), registry=registry, reference=reference,
                           tolerance=tolerance, tolerance_reason=tolerance_reason,
                           depends=tuple(depends), func=func, node=node, uses=tuple(uses),
                           proof_uses=tuple(proof_uses)))
            func.claim_id = id  # type: ignore[attr-defined]
            if getattr(func, "on_backends", False):     # theorems.backends.on_backends
                func.claim_kind = kind  # type: ignore[attr-defined]
            return func

        return deco

    def registry_writer(self, name: str, **kw: Any) -> Callable[[Callable], Callable]:
        """See :func:`theorems.store.registry_writer`; registers into this registry."""
        from theorems.store import make_writer_decorator
        return make_writer_decorator(self, name, **kw)

    # -- selection and validation
    def select(self, patterns: Iterable[str], ids: Iterable[str] | None = None) -> list[str]:
        """IDs (from ``ids``, default the registered ones) matching any pattern."""
        universe = list(self._claims) if ids is None else list(ids)
        return select_ids(universe, patterns)

    def problems(self, declared: Iterable[str] | None = None) -> list[str]:
        """Cross-claim consistency: ``depends`` must name known claims."""
        known = set(self._claims) | set(declared or ())
        out = []
        for c in self:
            for dep in c.depends:
                if dep not in known:
                    out.append(f"{c.id}: depends on unknown claim {dep!r}")
                if dep == c.id:
                    out.append(f"{c.id}: depends on itself")
        return out


def select_ids(universe: Sequence[str], patterns: Iterable[str]) -> list[str]:
    """fnmatch (case-sensitive) or dotted-prefix match: 'T1', 'T3.lem.*', 'T2.filter'."""
    pats = [p for pat in patterns for p in str(pat).split(",") if p.strip()]
    pats = [p.strip() for p in pats]

    def hit(cid: str, p: str) -> bool:
        base = p.rstrip(".")
        return fnmatch.fnmatchcase(cid, p) or cid == base or cid.startswith(base + ".")

    return [cid for cid in universe if any(hit(cid, p) for p in pats)]


REGISTRY = ClaimRegistry(source="theorems:CLAIMS")


def claim(id: str, *, kind: str, paper: str, statement: str, code: Sequence[str] = (),
          registry: str | None = None, reference: Any = None, tolerance: Any = None,
          tolerance_reason: str = "", depends: Sequence[str] = (), node: str | None = None,
          uses: Sequence[str] = (), proof_uses: Sequence[str] = ()) -> Callable:
    """Register a check into the global registry (``theorems.CLAIMS``)."""
    return REGISTRY.claim(id, kind=kind, paper=paper, statement=statement, code=code,
                          registry=registry, reference=reference, tolerance=tolerance,
                          tolerance_reason=tolerance_reason, depends=depends, node=node,
                          uses=uses, proof_uses=proof_uses)


# --------------------------------------------------------------------------- context


@dataclass
class Context:
    """Run-time settings handed to every check.

    seed:          base seed; every random draw derives from (seed, tag)
    mode:          'quick' (smallest sizes, ≤ 1 min for everything), 'all', 'regenerate'
    profile:       hypothesis profile name ('dev', 'ci', 'thorough'); None = active one
    max_examples:  overrides every property's example count when set
    registry_dir:  frozen registries (read by R claims, written by --regenerate)
    cache_dir:     generated data cache (.npz keyed by config hash); not committed
    quiet:         suppress ctx.log progress lines
    backend:       the PointMaze backend of a live claim that runs on both
                   (:mod:`theorems.backends`); None = every backend, the paper's first
    """

    seed: int = 0
    mode: str = "quick"
    profile: str | None = None
    max_examples: int | None = None
    registry_dir: Path = field(default_factory=lambda: REPO_ROOT / "registries")
    cache_dir: Path = field(default_factory=lambda: REPO_ROOT / ".cache")
    quiet: bool = False
    backend: str | None = None

    def __post_init__(self) -> None:
        if self.mode not in ("quick", "all", "regenerate"):
            raise ValueError(f"Context.mode must be 'quick', 'all' or 'regenerate', "
                             f"got {self.mode!r}")
        if not isinstance(self.seed, (int, np.integer)) or self.seed < 0:
            raise ValueError(f"Context.seed must be a non-negative int, got {self.seed!r}")
        self.seed = int(self.seed)
        if self.backend is not None:
            from theorems.backends import check_backend
            check_backend(self.backend)
        self.registry_dir = Path(self.registry_dir)
        self.cache_dir = Path(self.cache_dir)

    @property
    def quick(self) -> bool:
        return self.mode == "quick"

    def log(self, msg: str) -> None:
        """One progress line on stderr."""
        if not self.quiet:
            print(f"  · {msg}", file=sys.stderr, flush=True)

    def seed_for(self, tag: str) -> int:
        """A 64-bit integer seed derived from (seed, tag)."""
        return int(np.random.SeedSequence(self._entropy(tag)).generate_state(2, np.uint32)
                   .astype(np.uint64).dot(np.array([1, 2**32], dtype=np.uint64)))

    def rng(self, tag: str) -> np.random.Generator:
        """A fresh Generator seeded from (seed, tag) via SeedSequence; never global RNG."""
        return np.random.default_rng(np.random.SeedSequence(self._entropy(tag)))

    def _entropy(self, tag: str) -> list[int]:
        digest = hashlib.sha256(str(tag).encode("utf-8")).digest()
        return [self.seed] + [int.from_bytes(digest[i:i + 4], "little") for i in range(0, 16, 4)]

    def require(self, *modules: str) -> None:
        """Raise SkipClaim unless every module imports (opt-in SKIP for optional deps)."""
        for m in modules:
            try:
                importlib.import_module(m)
            except ImportError as exc:
                raise SkipClaim(f"needs {m} ({exc})") from None

    def read_registry(self, name: str):
        from theorems.store import read_registry
        return read_registry(name, registry_dir=self.registry_dir)

    def cached(self, name: str, config: Mapping[str, Any], compute: Callable[[], Mapping]):
        from theorems.store import cached_arrays
        return cached_arrays(name, config, compute, cache_dir=self.cache_dir, log=self.log)


# --------------------------------------------------------------------------- running


@dataclass
class Result:
    """Outcome of running (or not running) one claim."""

    claim: Claim | None
    verdict: Verdict
    evidence: Evidence | None
    seconds: float
    error: str | None = None           # "ExcType: message" when the check raised
    harness_error: bool = False        # bad registry / missing dependency -> exit 2
    declared: "DeclaredClaim | None" = None
    #: seconds by stage of this run (``topogates.stages.profile``: data, rollouts, carriers,
    #: embedding, executors, gates, shells, waiting; exclusive wall time); None when not run here
    stages: dict | None = None

    @property
    def id(self) -> str:
        return self.claim.id if self.claim is not None else self.declared.id  # type: ignore

    @property
    def kind(self) -> str:
        if self.claim is not None:
            return self.claim.kind
        return self.declared.kind if self.declared is not None else ""

    @property
    def reference(self) -> Any:
        if self.evidence is not None and self.evidence.reference is not None:
            return self.evidence.reference
        return self.claim.reference if self.claim is not None else None

    @property
    def tolerance(self) -> Any:
        if self.evidence is not None and self.evidence.tolerance is not None:
            return self.evidence.tolerance
        return self.claim.tolerance if self.claim is not None else None

    @property
    def agrees(self) -> bool | None:
        return None if self.evidence is None or self.evidence.agrees is None \
            else bool(self.evidence.agrees)

    def to_json(self) -> dict:
        c, e, d = self.claim, self.evidence, self.declared
        return to_jsonable({
            "id": self.id, "kind": self.kind, "verdict": self.verdict.value,
            "paper": c.paper if c else None,
            "statement": c.statement if c else (d.statement if d else None),
            "code": list(c.code) if c else [], "registry": c.registry if c else None,
            "depends": list(c.depends) if c else [],
            "measured": e.measured if e else None, "tried": e.tried if e else None,
            "reference": self.reference, "tolerance": self.tolerance,
            "tolerance_reason": c.tolerance_reason if c else "",
            "agrees": self.agrees, "refuted": bool(e.refuted) if e else False,
            "counterexample": e.counterexample if e else None,
            "explanation": e.explanation if e else "", "skip_reason": e.skip_reason if e else None,
            "inconclusive": dict(e.inconclusive) if e and e.inconclusive else None,
            "control": dict(e.control) if e and e.control else None,
            "revised_after_data": e.revised_after_data if e else None,
            "details": e.details if e else {}, "seconds": round(self.seconds, 3),
            "error": self.error, "harness_error": self.harness_error,
            **({"stages": dict(self.stages)} if self.stages is not None else {}),
        })


def _traceback_summary(exc: BaseException, limit: int = 8) -> dict:
    tb = traceback.TracebackException.from_exception(exc)
    frames = [f"{Path(f.filename).name}:{f.lineno} in {f.name}: {(f.line or '').strip()}"
              for f in tb.stack[-limit:]]
    return {"exception": type(exc).__name__, "message": str(exc), "frames": frames,
            "traceback": "".join(tb.format())[-4000:]}


def _is_harness_exception(exc: BaseException) -> bool:
    """Exceptions meaning 'the harness cannot run' (exit 2), not 'the claim is false'."""
    from theorems.store import RegistryError
    return isinstance(exc, (RegistryError, ModuleNotFoundError))


#: callables notified with every Result that :func:`run_claim` returns (see observe_runs)
_OBSERVERS: list[Callable[["Result"], None]] = []


@contextlib.contextmanager
def observe_runs() -> Iterator[list["Result"]]:
    """Collect every Result that :func:`run_claim` returns inside the block.

    The pytest plugin (:mod:`audits.pytest_claims`) checks a test's
    ``@pytest.mark.claim(..., expect=...)`` against these: a marker is a fact about what
    the test ran, not a declaration."""
    seen: list[Result] = []
    _OBSERVERS.append(seen.append)
    try:
        yield seen
    finally:
        _OBSERVERS.remove(seen.append)


#: nesting depth of :func:`run_claim` in this process (the stage profile is per outermost claim)
_RUN_DEPTH = 0


def run_claim(claim_or_id: Claim | str, ctx: Context | None = None, *,
              registry: ClaimRegistry | None = None, **overrides: Any) -> Result:
    """Run one claim's check and derive its verdict; never raises for a failing check.

    Unknown override names raise TypeError (a misspelt override must not turn a
    negative test into a vacuous FAIL). Everything raised inside the check becomes
    FAIL with a traceback summary in ``evidence.details``; RegistryError and
    ModuleNotFoundError additionally set ``harness_error`` (verify exits 2).
    """
    global _RUN_DEPTH
    from topogates import stages
    if _RUN_DEPTH == 0:          # a claim composing other claims keeps one profile
        stages.reset()
    _RUN_DEPTH += 1
    try:
        res = _run_claim(claim_or_id, ctx, registry=registry, **overrides)
    finally:
        _RUN_DEPTH -= 1
    if _RUN_DEPTH == 0:      # in place: the memo of result_of holds this very object
        res.stages = {k: round(v, 3) for k, v in stages.profile().items()}
    for notify in list(_OBSERVERS):
        notify(res)
    return res


def _run_claim(claim_or_id: Claim | str, ctx: Context | None, *,
               registry: ClaimRegistry | None, **overrides: Any) -> Result:
    if isinstance(claim_or_id, Claim):
        c = claim_or_id
    else:
        if registry is None:
            from theorems import load_claims
            registry = load_claims()
        c = registry[claim_or_id]
    ctx = ctx if ctx is not None else Context()
    params = inspect.signature(c.func).parameters
    if not any(p.kind is p.VAR_KEYWORD for p in params.values()):
        unknown = sorted(set(overrides) - set(c.override_names))
        if unknown:
            raise TypeError(f"{c.id}: unknown override(s) {unknown}; the check accepts "
                            f"{list(c.override_names)}")
    t0 = time.perf_counter()
    unresolved = [f"{p}: {err}" for p in c.code if (err := resolve_code_path(p)[1])]
    if unresolved:
        ev = Evidence(passed=False, measured=None, tried="not run",
                      explanation="code paths do not resolve: " + "; ".join(unresolved),
                      details={"unresolved": unresolved})
        return Result(c, Verdict.FAIL, ev, time.perf_counter() - t0,
                      error="unresolved code path: " + unresolved[0])
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("default")
        try:
            ev = c.func(ctx, **overrides)
            exc_info: BaseException | None = None
        except SkipClaim as exc:
            ev, exc_info = Evidence.skip(str(exc) or "skipped"), None
        except Exception as exc:  # noqa: BLE001 - reported, never swallowed
            ev, exc_info = None, exc
    seconds = time.perf_counter() - t0
    warned = _warning_summary(caught)
    if exc_info is not None:
        summary = _traceback_summary(exc_info)
        if warned:
            summary["warnings"] = warned
        ev = Evidence(passed=False, measured=None, tried="raised",
                      explanation=f"check raised {type(exc_info).__name__}: {exc_info}",
                      details=summary)
        return Result(c, Verdict.FAIL, ev, seconds,
                      error=f"{type(exc_info).__name__}: {exc_info}",
                      harness_error=_is_harness_exception(exc_info))
    if not isinstance(ev, Evidence):
        bad = Evidence(passed=False, measured=None, tried="malformed",
                       explanation=f"check returned {type(ev).__name__}, not Evidence")
        return Result(c, Verdict.FAIL, bad, seconds, error=bad.explanation)
    if warned and isinstance(ev.details, dict):  # recorded, not printed over the progress
        ev = dataclasses.replace(ev, details={**ev.details, "warnings": warned})
    if ev.revised_after_data is None and isinstance(ev.details, dict) \
            and ev.details.get("revised_after_data") is not None:
        ev = dataclasses.replace(ev, revised_after_data=ev.details["revised_after_data"])
    problems = _evidence_problems(ev)
    if problems:
        return Result(c, Verdict.FAIL, ev, seconds, error="malformed evidence: " + "; ".join(problems))
    ev = enforce_control(c.kind, ev)
    res = Result(c, derive_verdict(ev), ev, seconds)
    if not overrides:
        _RESULT_MEMO[(c.id, _memo_key(ctx))] = res
    return res


#: results of override-free runs in this process, so a claim that composes other claims'
#: evidence (``X.operating_point``) reuses what the runner already computed in this run
_RESULT_MEMO: dict = {}


def remember_result(res: Result, ctx: Context) -> None:
    """Make ``res`` the result :func:`result_of` returns for its claim under ``ctx``: the
    runner hands a worker the results of a claim's ``depends`` that another worker computed
    (an override-free ``run_claim`` under the same context; claims are deterministic, so it
    is the result this process would compute)."""
    if res.claim is None:
        raise ValueError("remember_result: a result without its claim")
    _RESULT_MEMO[(res.claim.id, _memo_key(ctx))] = res


def _memo_key(ctx: Context) -> tuple:
    return (ctx.seed, ctx.mode, ctx.profile, ctx.max_examples, str(ctx.registry_dir),
            str(ctx.cache_dir), ctx.backend)


def result_of(claim_id: str, ctx: Context, *, registry: ClaimRegistry | None = None) -> Result:
    """The Result of ``claim_id`` under ``ctx`` without overrides: the one this process
    already computed for the same settings, else a fresh ``run_claim``."""
    hit = _RESULT_MEMO.get((claim_id, _memo_key(ctx)))
    return hit if hit is not None else run_claim(claim_id, ctx, registry=registry)


def _warning_summary(caught: list, limit: int = 10) -> list[str]:
    """Distinct warnings raised during a check: 'file:line Category: message'."""
    seen: dict[str, None] = {}
    for w in caught:
        seen.setdefault(f"{Path(w.filename).name}:{w.lineno} {w.category.__name__}: {w.message}")
    return list(seen)[:limit]


def resolve_code_path(path: str) -> tuple[Any, str | None]:
    """Import the longest module prefix of ``path`` and getattr the rest.

    Returns (object, None) or (None, error message).
    """
    parts = path.split(".")
    last_exc: Exception | None = None
    for i in range(len(parts), 0, -1):
        modname = ".".join(parts[:i])
        try:
            obj = importlib.import_module(modname)
        except ModuleNotFoundError as exc:
            if exc.name is not None and not (modname == exc.name or modname.startswith(exc.name + ".")):
                return None, f"importing {modname} failed: {exc}"  # a dependency is missing
            last_exc = exc
            continue
        for attr in parts[i:]:
            try:
                obj = getattr(obj, attr)
            except AttributeError:
                return None, f"{modname} has no attribute path {'.'.join(parts[i:])!r}"
        return obj, None
    return None, f"no importable module prefix ({last_exc})"


# --------------------------------------------------------------------------- inventory


@dataclass(frozen=True)
class DeclaredClaim:
    """One row of CLAIMS.md (kind/statement/section empty when only the inventory exists)."""

    id: str
    kind: str = ""
    statement: str = ""
    section: str = ""


def parse_claims_md(text: str) -> list[DeclaredClaim]:
    """Rows ``| ID | kind | statement |`` of CLAIMS.md, in document order."""
    out: list[DeclaredClaim] = []
    section = ""
    for line in text.splitlines():
        if line.startswith("#"):
            section = line.lstrip("#").strip()
            continue
        if not line.lstrip().startswith("|"):
            continue
        cells = [c.strip() for c in re.split(r"(?<!\\)\|", line.strip())[1:-1]]
        if len(cells) < 2 or not _ID_RE.match(cells[0]):
            continue
        statement = cells[2].replace("\\|", "|") if len(cells) > 2 else ""
        out.append(DeclaredClaim(cells[0], cells[1], statement, section))
    return out


def declared_claims(claims_md: Path | None = None,
                    inventory: Path | None = None) -> list[DeclaredClaim]:
    """Claims declared in ``<repo>/../shared/CLAIMS.md``, else the vendored inventory."""
    md = SHARED_CLAIMS_MD if claims_md is None else Path(claims_md)
    if md.is_file():
        rows = parse_claims_md(md.read_text(encoding="utf-8"))
        if not rows:
            raise ValueError(f"{md}: no claim rows found (| ID | kind | statement |)")
        return rows
    inv = INVENTORY if inventory is None else Path(inventory)
    return [DeclaredClaim(i) for i in read_inventory(inv)]


def read_inventory(path: Path = INVENTORY) -> list[str]:
    ids = []
    for n, line in enumerate(Path(path).read_text(encoding="utf-8").splitlines(), 1):
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        if not _ID_RE.match(line):
            raise ValueError(f"{path}:{n}: {line!r} is not a claim ID")
        ids.append(line)
    return ids


def declared_claim_ids(claims_md: Path | None = None, inventory: Path | None = None) -> list[str]:
    return [d.id for d in declared_claims(claims_md, inventory)]


# --------------------------------------------------------------------------- helpers


def within(measured: Any, reference: Any, tolerance: Any) -> bool:
    """``|measured − reference| ≤ atol + rtol·|reference|`` elementwise.

    tolerance: a number (absolute), or {"atol": a, "rtol": r}; ``reference`` may be
    a number, a sequence or a dict (compared on the reference's keys).
    """
    if isinstance(reference, Mapping):
        if not isinstance(measured, Mapping):
            raise TypeError("reference is a dict, measured is not")
        per_key = isinstance(tolerance, Mapping) and not set(tolerance) <= {"atol", "rtol"}
        return all(within(measured[k], v, tolerance.get(k, 0.0) if per_key else tolerance)
                   for k, v in reference.items())
    if isinstance(tolerance, Mapping):
        atol = float(tolerance.get("atol", 0.0))
        rtol = float(tolerance.get("rtol", 0.0))
    else:
        atol, rtol = float(tolerance), 0.0
    if isinstance(reference, (list, tuple, np.ndarray)):
        m, r = np.asarray(measured, dtype=float), np.asarray(reference, dtype=float)
        if m.shape != r.shape:
            return False
        return bool(np.all(np.abs(m - r) <= atol + rtol * np.abs(r)))
    m, r = float(measured), float(reference)
    if math.isnan(m) or math.isnan(r):
        return False
    return abs(m - r) <= atol + rtol * abs(r)


def printed_tolerance(printed: str) -> dict:
    """Rounding tolerance a printed decimal allows: '0.0511' -> {'atol': 5e-5, 'rtol': 0}.

    Handles '7.1e-6', '95.1', '2.8e4', '-3'. Half a unit in the last printed digit.
    """
    s = printed.strip().lower().replace("×10^", "e").replace("%", "")
    mant, _, exp = s.partition("e")
    decimals = len(mant.split(".", 1)[1]) if "." in mant else 0
    e = int(exp) if exp else 0
    return {"atol": 0.5 * 10.0 ** (e - decimals), "rtol": 0.0}


def to_jsonable(x: Any, _depth: int = 0) -> Any:
    """Make ``x`` JSON-serialisable, losslessly where possible.

    numpy arrays -> nested lists; numpy scalars -> Python scalars (float64 repr is exact
    under json); non-finite floats -> "nan"/"inf"/"-inf"; dataclasses -> dict of fields;
    tuples/sets -> lists (sets sorted); Path/Enum -> str/value; bytes -> hex;
    anything else -> repr().
    """
    if _depth > 50:
        return repr(x)
    d = _depth + 1
    if x is None or isinstance(x, (bool, str)):
        return x
    if isinstance(x, enum.Enum):
        return to_jsonable(x.value, d)
    if isinstance(x, (int, np.integer)) and not isinstance(x, (bool, np.bool_)):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    if isinstance(x, (float, np.floating)):
        f = float(x)
        if math.isnan(f):
            return "nan"
        if math.isinf(f):
            return "inf" if f > 0 else "-inf"
        return f
    if isinstance(x, (complex, np.complexfloating)):
        return {"real": to_jsonable(x.real, d), "imag": to_jsonable(x.imag, d)}
    if isinstance(x, np.ndarray):
        if x.dtype == object:
            return [to_jsonable(v, d) for v in x.tolist()]
        return to_jsonable(x.tolist(), d)
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        return {f.name: to_jsonable(getattr(x, f.name), d) for f in dataclasses.fields(x)}
    if isinstance(x, Mapping):
        return {str(k): to_jsonable(v, d) for k, v in x.items()}
    if isinstance(x, (set, frozenset)):
        items = [to_jsonable(v, d) for v in x]
        try:
            return sorted(items)
        except TypeError:
            return sorted(items, key=repr)
    if isinstance(x, (list, tuple)):
        return [to_jsonable(v, d) for v in x]
    if isinstance(x, Path):
        return str(x)
    if isinstance(x, (bytes, bytearray)):
        return bytes(x).hex()
    if hasattr(x, "tolist"):
        return to_jsonable(x.tolist(), d)
    return repr(x)
