"""The claim registry: ``CLAIMS`` = every registered claim of the paper, in order.

``theorems.CLAIMS`` (or ``from theorems import CLAIMS``) imports each theorem module of
:data:`THEOREM_MODULES` that exists, on first access: a missing module is fine (its
claims show as TODO); a module that fails to import raises -- it is never skipped
silently. Loading is lazy so that ``theorems.claims`` / ``theorems.store`` /
``theorems.properties`` can be imported (e.g. by tests/conftest.py) without importing
the theorem modules and the code they check.

Theorem modules register their checks with :func:`theorems.claims.claim` and their
registry writers with :func:`theorems.store.registry_writer`; they must not import
``CLAIMS`` from here. Nothing here imports torch or mujoco; checks that need them
import them inside the check.
"""
from __future__ import annotations

import importlib
import importlib.util
from typing import Any

from theorems.claims import (REGISTRY, Claim, ClaimRegistry, Context, Evidence, Result,
                             SkipClaim, Verdict, claim, declared_claim_ids, declared_claims,
                             run_claim)

__all__ = ["CLAIMS", "THEOREM_MODULES", "load_claims", "loaded_modules", "Claim",
           "ClaimRegistry", "Context", "Evidence", "Result", "SkipClaim", "Verdict", "claim",
           "run_claim", "declared_claim_ids", "declared_claims"]

#: theorem modules, in the order their claims are listed (fixed; append new ones here)
THEOREM_MODULES: tuple[str, ...] = (
    "theorems.t1_eikonal",
    "theorems.t2_filter",
    "theorems.t3_bottleneck",
    "theorems.t4_rank",
    "theorems.t5_cascade",
    "theorems.t6_wasserstein",
    "theorems.paper_arithmetic",
    "theorems.t3_e1",
    "theorems.t3_h1",
    "theorems.t3_gates",
    "theorems.t3_constants",
    "theorems.t3_seed",
    "theorems.x_operating_point",
    "theorems.t3_hierarchy",
    "theorems.t3_mechinv",
    "theorems.x_transfer",
)

_state: dict[str, Any] = {"loaded": None, "loading": False}


def load_claims() -> ClaimRegistry:
    """Import every existing theorem module (once) and return the global registry."""
    if _state["loaded"] is None and not _state["loading"]:
        _state["loading"] = True
        try:
            loaded = []
            for name in THEOREM_MODULES:
                if importlib.util.find_spec(name) is None:
                    continue  # not written yet: its claims are TODO
                importlib.import_module(name)  # errors propagate
                loaded.append(name)
            _state["loaded"] = tuple(loaded)
        finally:
            _state["loading"] = False
    return REGISTRY


def loaded_modules() -> tuple[str, ...]:
    load_claims()
    return _state["loaded"] or ()


def __getattr__(name: str) -> Any:  # PEP 562: CLAIMS is loaded on first access
    if name == "CLAIMS":
        return load_claims()
    raise AttributeError(f"module 'theorems' has no attribute {name!r}")
