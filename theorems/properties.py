"""Run a hypothesis property outside pytest and report what it found.

    out = run_property(st_graphs(), prop, ctx=ctx)       # prop(x) -> (ok, info)
    out.passed, out.n_examples, out.counterexample, out.message, out.tried

``prop(x)`` returns ``(ok: bool, info: dict)``, a bare bool, or None, or raises
AssertionError (any other exception is a failure too: the code under check crashed).
On failure the *shrunk* falsifying example is captured (the input of hypothesis's
final replay), made JSON-able with :func:`to_jsonable`, together with ``info``.

Determinism and seeds: every run is ``@seed(s)`` with ``s`` derived from
(``ctx.seed``, tag) -- tag defaults to the property's qualified name -- and
``database=None``; so the same ``ctx.seed`` replays exactly the same examples and
another ``--seed`` draws different ones. (``derandomize=True`` alone would seed from
a digest of the wrapper's source, the same for every property and every ``--seed``;
an explicit ``@seed`` takes precedence over it.) ``report_multiple_bugs=False``: with
hypothesis's default, after a first failure it keeps generating for further distinct
failures until a *wall-clock* limit (10 s since the first bug) and replays every
distinct failure; the t3_elbow pin once came out different in a heavily loaded parallel
test run. With one bug the search stops at its first failure and shrinks that one, a
function of the seed alone; hypothesis's wall-clock branch is never taken.

Example count: ``ctx.max_examples`` (CLI override) > ``max_examples`` argument
(the claim's own budget) > the ``ctx.profile`` profile > the active profile
(``HYPOTHESIS_PROFILE`` in pytest, see tests/conftest.py).
"""
from __future__ import annotations

import hashlib
import os
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

from hypothesis import HealthCheck, Phase, Verbosity, example, given, seed, settings
from hypothesis.errors import Flaky, HypothesisException, Unsatisfiable
from hypothesis.reporting import with_reporter

from theorems.claims import to_jsonable

__all__ = ["PropertyOutcome", "run_property", "PROFILES", "register_profiles",
           "load_profile_from_env", "profile_max_examples", "to_jsonable"]

PROFILES: dict[str, dict[str, Any]] = {
    "dev": dict(max_examples=30),
    "ci": dict(derandomize=True, deadline=None, print_blob=True, max_examples=100),
    "thorough": dict(max_examples=2000, deadline=None),
}


def register_profiles() -> None:
    """Register the dev / ci / thorough hypothesis profiles (idempotent)."""
    for name, kw in PROFILES.items():
        settings.register_profile(name, **kw)


register_profiles()


def load_profile_from_env(var: str = "HYPOTHESIS_PROFILE", default: str = "dev") -> str:
    name = os.environ.get(var, default)
    settings.load_profile(name)
    return name


def profile_max_examples(profile: str | None = None) -> int:
    return (settings.get_profile(profile) if profile else settings.default).max_examples


class PropertyFalsified(AssertionError):
    """prop(x) returned a false verdict."""


@dataclass(frozen=True)
class PropertyOutcome:
    passed: bool
    n_examples: int                 # completed calls of prop (pinned + generated + shrinking)
    counterexample: Any             # JSON-able shrunk falsifying input, or None
    message: str                    # short human-readable summary
    info: dict = field(default_factory=dict)     # prop's info for the counterexample
    n_pinned: int = 0               # pinned examples run first
    max_examples: int = 0
    seed: int = 0                   # the hypothesis seed used
    raw_counterexample: Any = field(default=None, compare=False, repr=False)
    all_counterexamples: tuple = ()  # one per distinct failure (JSON-able)

    @property
    def tried(self) -> str:
        """For Evidence.tried: '300 hypothesis examples (2 pinned)'."""
        pinned = f" ({self.n_pinned} pinned)" if self.n_pinned else ""
        if self.passed:
            return f"{self.n_examples} hypothesis examples{pinned}"
        return f"falsified; {self.n_examples} hypothesis calls incl. shrinking{pinned}"


def _derive_seed(base: int, tag: str) -> int:
    return int.from_bytes(hashlib.sha256(f"{int(base)}:{tag}".encode()).digest()[:8], "little")


def _normalise(ret: Any) -> tuple[bool, dict]:
    if ret is None:
        return True, {}
    if isinstance(ret, tuple) and len(ret) == 2:
        ok, info = ret
        return bool(ok), dict(info or {})
    if isinstance(ret, (bool,)) or type(ret).__name__ == "bool_":
        return bool(ret), {}
    raise TypeError(f"property returned {type(ret).__name__}; expected (ok, info), bool or None")



@contextmanager
def without_local_constants():
    """Run hypothesis without the constants it mines from the *imported* local modules.

    hypothesis (6.1xx) draws about 5% of primitive values from literal constants found in
    the source of every non-site-packages module in ``sys.modules``
    (``hypothesis.internal.conjecture.providers._get_local_constants``). What a property
    search generates therefore depended on which of our modules happened to be imported:
    the pinned t3_elbow counterexample came out different in a pytest-xdist worker
    (fewer modules loaded) than under ``verify.py`` (all claims loaded). Our own code,
    because hypothesis has no setting for this: the module-level function is replaced by
    an empty constant set for the duration of the search and the provider's constant
    cache is cleared on entry and exit (hypothesis is pinned exactly, 6.173.3; if its
    internals move, this raises instead of silently searching differently)."""
    from hypothesis.internal.conjecture import providers as P
    from hypothesis.internal.constants_ast import Constants
    orig = P._get_local_constants
    empty = Constants()
    P._get_local_constants = lambda: empty
    P.CONSTANTS_CACHE.cache.clear()
    try:
        yield
    finally:
        P._get_local_constants = orig
        P.CONSTANTS_CACHE.cache.clear()

def run_property(strategy, prop: Callable[[Any], Any], *, ctx, max_examples: int | None = None,
                 examples: Sequence[Any] = (), tag: str | None = None) -> PropertyOutcome:
    """Run ``prop`` over ``strategy`` with hypothesis; never raises for a false property.

    Pinned ``examples`` run first (hypothesis ``@example``). A property whose every
    draw was rejected (assume/filter) is reported as not passed (Unsatisfiable)."""
    if ctx is None:
        raise TypeError("run_property needs ctx (seed, profile, max_examples)")
    profile = settings.get_profile(ctx.profile) if getattr(ctx, "profile", None) else settings.default
    n_max = ctx.max_examples or max_examples or profile.max_examples
    tag = tag or f"{getattr(prop, '__module__', '?')}.{getattr(prop, '__qualname__', repr(prop))}"
    hseed = _derive_seed(ctx.seed, tag)

    calls = {"n": 0}
    finals: list[tuple[Any, dict, str]] = []      # failures seen in final replays
    last_fail: list[tuple[Any, dict, str]] = []   # the most recent failing call

    def is_final() -> bool:
        try:
            from hypothesis.control import current_build_context
            return bool(current_build_context().is_final)
        except Exception:  # noqa: BLE001 - internal API; fall back to "last failure"
            return False

    def body(x: Any) -> None:
        try:
            ok, info = _normalise(prop(x))
        except AssertionError as exc:
            calls["n"] += 1
            rec = (x, {}, f"AssertionError: {exc}")
            last_fail[:] = [rec]
            if is_final():
                finals.append(rec)
            raise
        except HypothesisException:
            raise  # assume()/reject: not a completed example
        except Exception as exc:
            calls["n"] += 1
            rec = (x, {}, f"{type(exc).__name__}: {exc}")
            last_fail[:] = [rec]
            if is_final():
                finals.append(rec)
            raise
        calls["n"] += 1
        if not ok:
            rec = (x, info, f"property false: {to_jsonable(info)}" if info else "property false")
            last_fail[:] = [rec]
            if is_final():
                finals.append(rec)
            raise PropertyFalsified(rec[2])

    test = given(strategy)(body)
    for ex in reversed(list(examples)):  # decorators apply bottom-up; keep given order
        test = example(ex)(test)
    test = settings(
        parent=profile, max_examples=n_max, derandomize=True, database=None, deadline=None,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                               HealthCheck.filter_too_much],
        print_blob=False, verbosity=Verbosity.normal, report_multiple_bugs=False,
        phases=(Phase.explicit, Phase.reuse, Phase.generate, Phase.target, Phase.shrink),
    )(test)
    test = seed(hseed)(test)

    report: list[str] = []
    common = dict(n_pinned=len(examples), max_examples=n_max, seed=hseed)
    try:
        with with_reporter(lambda s: report.append(str(s))), without_local_constants():
            test()
    except Unsatisfiable as exc:
        return PropertyOutcome(False, calls["n"], None,
                               f"unsatisfiable: no valid example ({exc})", **common)
    except Exception as exc:  # noqa: BLE001 - falsified (or flaky): report, don't raise
        recs = finals or last_fail
        if not recs:  # failed outside prop (strategy error, health check, ...)
            return PropertyOutcome(False, calls["n"], None,
                                   f"hypothesis error {type(exc).__name__}: {exc}"[:2000],
                                   **common)
        x, info, msg = recs[-1]
        flaky = " (flaky: did not reproduce)" if isinstance(exc, Flaky) else ""
        return PropertyOutcome(
            False, calls["n"], to_jsonable(x), (msg + flaky)[:2000], info=to_jsonable(info),
            raw_counterexample=x,
            all_counterexamples=tuple(to_jsonable(r[0]) for r in recs), **common)
    return PropertyOutcome(True, calls["n"], None,
                           f"held on {calls['n']} examples", **common)
