"""The two PointMaze mechanisms of the live claims, and how one claim reports both (issue 15).

Backends (:data:`BACKENDS`), both on the OGBench medium / large / giant layouts and tasks:

* ``"ogbench"`` — OGBench's own PointMaze (:mod:`topogates.envs.ogbench_env`: a kinematic
  point, ``qpos += 0.2·a``), **the paper's environment** (:data:`PAPERS_ENV`);
* ``"gymrobotics"`` — gymnasium-robotics' PointMaze (:mod:`topogates.envs.pointmaze`: a
  force on a ball with inertia), the second mechanism.

A claim decorated with :func:`on_backends` (under ``@claim``) runs its check once per
backend, with ``ctx.backend`` set, and returns one :class:`~theorems.claims.Evidence`:

* the verdict is the paper's environment's (its ``passed`` / ``refuted`` /
  ``inconclusive`` / ``control`` / reference comparison, unchanged), with one exception: a
  FAIL on the second backend is a FAIL of the claim. A FAIL is a check that failed (a frozen
  registry that does not re-derive, a broken input or implementation), not a finding about
  the paper, so it is never hidden behind the other backend's verdict; a REFUTED or
  INCONCLUSIVE of the second backend is reported beside the verdict and does not decide it;
* ``measured`` holds both backends' measurements side by side, each under its label, and a
  ``"backends"`` line that says whether their verdicts agree and, where they do not, both;
* ``details["backends"]`` keeps each backend's verdict, tried, explanation and details;
* a statement with no instance on a backend (``on_backends(instance=...)``: decided from
  the environment, e.g. an observation without the block the statement is about) is not
  run there and reported as "no instance"; where that is the paper's environment, the
  other backend's verdict decides, and the ``"backends"`` line says so.

A check never falls back from one backend to the other. Every check and registry writer that
imports ``ogbench`` declares it (:func:`requires`; :func:`on_backends` does so itself), and
``verify.py`` refuses a run or a regeneration that needs a missing package before anything
runs (exit 2, naming the package: :func:`audits.runner.required_modules`); inside a check, a
missing ``ogbench`` is an error of the claim, never a gymnasium-robotics verdict.
A test (or ``ctx.backend``) may ask for one backend only; the check then runs once.

Registries: each backend has its own (``registry_name``): the gymnasium-robotics ones keep
their names (``pointmaze_success`` …), the OGBench ones are prefixed (``ogbench_pointmaze_success``).
"""
from __future__ import annotations

import dataclasses
import functools
from typing import Callable

__all__ = ["BACKENDS", "PAPERS_ENV", "SECOND", "LABELS", "check_backend", "backend_of",
           "registry_name", "claim_registries", "with_backend", "combine", "on_backends", "project",
           "requires", "PACKAGE"]

#: the import name of the paper's environment's package (pyproject pins ``ogbench==1.2.2``)
PACKAGE = "ogbench"

PAPERS_ENV = "ogbench"
SECOND = "gymrobotics"
#: run order of :func:`on_backends`: the paper's environment first
BACKENDS = (PAPERS_ENV, SECOND)
LABELS = {"ogbench": "OGBench PointMaze (the paper's environment)",
          "gymrobotics": "gymnasium-robotics PointMaze (second mechanism)"}


def check_backend(backend) -> str:
    """``backend`` if it names a backend, else ValueError naming the argument."""
    if backend not in BACKENDS:
        raise ValueError(f"backend: expected one of {list(BACKENDS)}, got {backend!r}")
    return backend


def backend_of(ctx, default: str = SECOND) -> str:
    """The backend a check runs on: ``ctx.backend`` when set, else ``default``."""
    b = getattr(ctx, "backend", None)
    return check_backend(default if b is None else b)


def registry_name(base: str, backend: str) -> str:
    """The registry of ``base`` on ``backend``: gymnasium-robotics' keeps the name, OGBench's
    is ``ogbench_<base>``."""
    return base if check_backend(backend) == SECOND else f"{backend}_{base}"


def claim_registries(claim) -> list[str]:
    """The registries a claim reads: its ``registry`` on every backend when its check runs
    on both (:func:`on_backends`), else its ``registry`` (none without one)."""
    base = getattr(claim, "registry", None)
    if not base:
        return []
    func = getattr(claim, "func", None)
    if getattr(func, "on_backends", False):
        return [registry_name(base, b) for b in getattr(func, "registry_on", BACKENDS)]
    return [base]


def with_backend(ctx, backend: str):
    """A copy of ``ctx`` that runs on ``backend``."""
    return dataclasses.replace(ctx, backend=check_backend(backend))


def combine(evidence: dict, kind: str, absent: dict | None = None):
    """One Evidence from {backend: Evidence} (see the module docstring), computed as
    ``run_claim`` would (controls enforced). The verdict is :data:`PAPERS_ENV`'s; where the
    statement has no instance there (``absent``: {backend: reason}, :func:`on_backends`'s
    ``instance``), it is the other backend's, and the evidence says so."""
    from theorems.claims import Evidence, derive_verdict, enforce_control, to_jsonable
    absent = dict(absent or {})
    if not evidence:     # no instance anywhere: the premise is empty on every backend
        why = "; ".join(f"{b}: {r}" for b, r in absent.items())
        return Evidence(passed=False, measured={LABELS[b]: f"no instance: {r}" for b, r in absent.items()},
                        tried="not run: no backend has an instance of the statement",
                        inconclusive={"category": "premise", "reason": why},
                        details={"backends": {b: dict(verdict="no instance", reason=r) for b, r in absent.items()}})
    decider = PAPERS_ENV if PAPERS_ENV in evidence else next(iter(evidence))
    paper = evidence[decider]
    enforced = {b: enforce_control(kind, ev) for b, ev in evidence.items()}
    verdicts = {b: derive_verdict(ev) for b, ev in enforced.items()}

    def label(b):
        if b in absent:
            return "no instance"
        ev = enforced[b]
        v = verdicts[b].value
        return v + (f" ({ev.inconclusive['category']})" if v == "INCONCLUSIVE" and ev.inconclusive else "")
    order = [b for b in BACKENDS if b in evidence or b in absent]
    agree = not absent and len({label(b) for b in evidence}) == 1
    why = ("the paper's environment" if decider == PAPERS_ENV else
           f"the statement has no instance on {PAPERS_ENV}, the paper's environment")
    line = ("agree: " if agree else "DISAGREE: " if not absent else "") \
        + ", ".join(f"{b} {label(b)}" for b in order) + f"; the verdict is that of {decider} ({why})"
    measured = {LABELS[b]: (evidence[b].measured if b in evidence else f"no instance: {absent[b]}") for b in order}
    measured["backends"] = line
    details = dict(paper.details)
    details["backends"] = {b: (dict(verdict=label(b), tried=ev.tried, explanation=ev.explanation,
                                    measured=to_jsonable(ev.measured), details=to_jsonable(ev.details),
                                    inconclusive=ev.inconclusive, control=ev.control,
                                    skip_reason=ev.skip_reason)
                               if (ev := evidence.get(b)) is not None else dict(verdict="no instance", reason=absent[b]))
                           for b in order}
    inconclusive = paper.inconclusive
    if inconclusive is not None:
        inconclusive = dict(inconclusive, reason=f"{decider}: {inconclusive['reason']}")
    skip = None if paper.skip_reason is None else f"{decider}: {paper.skip_reason}"
    expl = paper.explanation
    tried = "; ".join([f"{b}: {ev.tried}" for b, ev in evidence.items()] + [f"{b}: not run (no instance)" for b in absent])
    if absent:
        expl = (expl + " " if expl else "") + " ".join(
            f"No instance on {b}: {r}." for b, r in absent.items())
    failed = [b for b in evidence if b != decider and verdicts[b].value == "FAIL"]
    if failed and verdicts[decider].value != "FAIL":
        expl = (expl + " " if expl else "") + (
            f"The check FAILs on {', '.join(failed)}: a failed check is never hidden behind "
            f"the {label(decider)} of {decider}. " + " ".join(evidence[b].explanation for b in failed))
        return dataclasses.replace(
            paper, passed=False, refuted=False, counterexample=None, inconclusive=None, skip_reason=None,
            measured=measured, details=details, explanation=expl.strip(), tried=tried)
    if len(evidence) > 1 and len({label(b) for b in evidence}) > 1:
        expl = (expl + " " if expl else "") + (
            "The two mechanisms disagree (" + ", ".join(f"{b} {label(b)}" for b in evidence)
            + f"); the verdict follows {decider}.")
    return dataclasses.replace(
        paper, measured=measured, details=details, inconclusive=inconclusive, skip_reason=skip,
        tried=tried, explanation=expl)


def on_backends(fn: Callable | None = None, *, instance: Callable | None = None,
                registry_on: tuple[str, ...] = BACKENDS) -> Callable:
    """Run the check ``fn(ctx, **kw)`` on every backend (the paper's first) and
    :func:`combine` the results; with ``ctx.backend`` set, or with an ``experiment``
    keyword (whose ``backend`` decides), run it on that backend only.

    ``instance(ctx) -> str | None`` (optional): why the statement has no instance on
    ``ctx``'s backend (None: it has one), decided from the environment itself, never
    from a result; such a backend is not run and does not decide the verdict (e.g. T6's
    frame rules, stated for frames with a velocity block, on OGBench's (x, y) observation).
    Asked for one backend only, a backend without an instance gives INCONCLUSIVE (premise).
    ``registry_on``: the backends that have a registry of the claim (:func:`claim_registries`;
    default all; a backend without an instance has none).

    The claim's kind (for the control rule) is set on the wrapper by ``@claim`` when the
    claim is registered; the wrapper declares :data:`PACKAGE` (:func:`requires`)."""
    if fn is None:
        return functools.partial(on_backends, instance=instance, registry_on=registry_on)

    def reason(c):
        return None if instance is None else instance(c)

    @functools.wraps(fn)
    def run(ctx, *args, **kw):
        from theorems.claims import Evidence, SkipClaim
        exp = kw.get("experiment")
        one = getattr(ctx, "backend", None) is not None or exp is not None
        if one:
            c = ctx if getattr(ctx, "backend", None) is not None else with_backend(ctx, exp.backend)
            r = reason(c)
            if r is None:
                return fn(c, *args, **kw)
            return Evidence(passed=False, measured=f"no instance: {r}", tried="not run (no instance)",
                            inconclusive={"category": "premise", "reason": f"{c.backend}: {r}"})
        evidence, absent = {}, {}
        for b in BACKENDS:       # a SKIP of one backend (e.g. --quick without its cache) is that backend's
            c = with_backend(ctx, b)
            r = reason(c)
            if r is not None:
                absent[b] = r
                continue
            try:
                evidence[b] = fn(c, *args, **kw)
            except SkipClaim as exc:
                evidence[b] = Evidence.skip(str(exc) or "skipped")
        return combine(evidence, run.claim_kind, absent)
    run.claim_kind = "E"          # set by @claim (theorems.claims) to the claim's kind
    run.on_backends = True
    run.instance = instance
    run.registry_on = tuple(check_backend(b) for b in registry_on)
    return requires(PACKAGE)(run)


def requires(*modules: str) -> Callable[[Callable], Callable]:
    """Declare the import names of packages a check or a registry writer needs beyond the
    run dependencies (``fn.requires``, merged with any already declared). Put it under
    ``@claim`` / ``@registry_writer``. ``verify.py`` imports every declared package of the
    selected claims (their ``depends`` included) or writers before it runs anything and
    exits 2 naming the one that is missing (:func:`audits.runner.required_modules`)."""
    def deco(fn: Callable) -> Callable:
        fn.requires = tuple(dict.fromkeys((*getattr(fn, "requires", ()), *modules)))
        return fn
    return deco


def project(result, backend: str):
    """The Result of one backend inside a Result of an :func:`on_backends` claim (its verdict,
    measured values, inconclusive reason, control, tried, explanation and details, as the
    combination recorded them); any other Result unchanged. For a consumer that reads one
    backend's registries beside a claim's evidence (``X.operating_point`` reads
    gymnasium-robotics')."""
    from theorems.claims import Verdict
    ev = getattr(result, "evidence", None)
    per = ev.details.get("backends") if ev is not None and isinstance(ev.details, dict) else None
    if not isinstance(per, dict) or check_backend(backend) not in per:
        return result
    one = per[backend]
    verdict = Verdict(str(one["verdict"]).split()[0])
    evidence = dataclasses.replace(
        ev, passed=verdict is Verdict.PASS or (verdict is Verdict.INCONCLUSIVE and ev.passed),
        refuted=verdict is Verdict.REFUTED, measured=one["measured"], details=one["details"] or {},
        inconclusive=one["inconclusive"], control=one["control"], skip_reason=one["skip_reason"],
        tried=one["tried"], explanation=one["explanation"])
    return dataclasses.replace(result, verdict=verdict, evidence=evidence)
