"""Pinned floating-point numerics: one place that every entry point goes through.

Why. A torch-trained object (ψθ of ``topogates.embedding``, the GCBC executor of
``topogates.executor``) is a function of the floating-point kernels that trained it.
PyTorch picks its ATen kernels by the CPU's best instruction set (``AVX512``, ``AVX2``,
``DEFAULT``), MKL and oneDNN pick theirs the same way, and OpenMP splits reductions by
thread count, so the same seed gives different weights on another CPU family. This module
is layer 1 of the harness's answer: pin what can be pinned, *before torch is first
imported*, and record what was in force. Layer 2 lives in the claims: where bits can still
differ (another BLAS, ARM, a user's override) a claim compares what it is about (gate sets
within the gate radius, success counts), never weights bit for bit.

What :func:`configure` sets (``os.environ.setdefault``: a value the user exported wins and
is recorded as such)::

    ATEN_CPU_CAPABILITY   default   ATen's portable kernels: the same code on every x86-64 CPU
    MKL_CBWR              AVX2      MKL's conditional numerical reproducibility on its AVX2 branch:
                                    the same code on every CPU with AVX2 and FMA3 (AVX2 and
                                    AVX-512 machines, Intel and AMD); COMPATIBLE on a CPU without
                                    them (see "Why AVX2" below)
    ONEDNN_MAX_CPU_ISA    SSE41     oneDNN's ISA cap (older name DNNL_MAX_CPU_ISA set too)
    NUMBA_CPU_NAME        generic   numba (the compiled kernels, topogates.compiled) emits portable
                                    x86-64 code, and its on-disk cache is valid on any CPU
    OMP_NUM_THREADS       1         one OpenMP thread: one reduction order
    MKL_NUM_THREADS       1

Why AVX2 and not COMPATIBLE (the pin before registries of December 2026). MKL's CNR branches are fixed code
paths: with ``MKL_CBWR=AVX2`` an AVX-512 machine runs the same AVX2/FMA3 code, with the same
cache blocking and reduction order, as an AVX2 one, which is the portability the harness needs
(two x86-64 machines of this decade). ``COMPATIBLE`` (SSE2) is portable to any x86-64 CPU
but made every training step 1.7-2.5x slower (measured on this 2-core machine, one thread: a
float64 GCBC step of ``topogates.executor`` 38 against 15 ms, 400 steps of ψθ on a 25k-node
carrier 8.1 against 4.7 s), and training is most of a cold ``verify.py --all``. On a CPU
without AVX2 or FMA3, MKL cannot take that branch, so :func:`configure` pins ``COMPATIBLE``
there instead (:func:`pinned_env`); the numerics key then says so, and such a machine's
weights are compared at the verdict level like any other configuration's. ATen stays on its
portable ``default`` kernels: ``avx2`` saved only 13% of a GCBC step.

``TOPOGATES_NUMERICS=host`` leaves the kernel choice to the host (threads stay pinned): the
second configuration of the two-configuration test (``tests/test_numerics.py``), which
asserts that the torch-dependent claims give the same verdicts either way.

Not pinned, on purpose: numpy's own BLAS (OpenBLAS). ``OPENBLAS_CORETYPE`` may be set by the
machine to avoid known-bad kernels and must not be changed by the project; numpy work in the
algorithm is float64 and its verdict-relevant outputs are compared with tolerances. It is
recorded by :func:`numerics_info`.

Call :func:`configure` first thing in every entry point (``verify.py``, ``tests/conftest.py``,
``benchmarks/*``, worker processes inherit the environment). :func:`apply_torch` applies the
in-process torch settings (deterministic algorithms, 1 intra-op thread) once torch is
imported; the training functions also set them locally.
"""
from __future__ import annotations

import os
import sys
from typing import Any

__all__ = ["PINNED_ENV", "MKL_FALLBACK", "pinned_env", "cpu_has_avx2_fma", "MODE_VAR", "configure", "apply_torch",
           "numerics_info", "numerics_key", "key_from_info", "NumericsError"]

#: environment pinned before torch is imported (see the module docstring)
PINNED_ENV: dict[str, str] = {
    "ATEN_CPU_CAPABILITY": "default",
    "MKL_CBWR": "AVX2",                 # COMPATIBLE where the CPU lacks AVX2/FMA3 (pinned_env)
    "ONEDNN_MAX_CPU_ISA": "SSE41",
    "DNNL_MAX_CPU_ISA": "SSE41",
    "NUMBA_CPU_NAME": "generic",
}
#: thread counts pinned in both modes (a reduction's order depends on them)
THREAD_ENV: dict[str, str] = {"OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
MODE_VAR = "TOPOGATES_NUMERICS"
_MODES = ("pinned", "host")

_state: dict[str, Any] = {"configured": False, "mode": None, "user_set": [], "late": False}


class NumericsError(ValueError):
    """An invalid numerics configuration (e.g. an unknown TOPOGATES_NUMERICS value)."""


#: MKL's branch on a CPU without AVX2/FMA3 (module docstring)
MKL_FALLBACK = "COMPATIBLE"


def cpu_has_avx2_fma() -> bool:
    """AVX2 and FMA3, as numpy's runtime CPU dispatch detected them (False when unknown or
    not x86: then the portable branch is pinned)."""
    try:
        from numpy._core._multiarray_umath import __cpu_features__ as feats
    except ImportError:  # numpy < 2
        try:
            from numpy.core._multiarray_umath import __cpu_features__ as feats
        except ImportError:
            return False
    return bool(feats.get("AVX2")) and bool(feats.get("FMA3"))


def pinned_env(*, avx2: bool | None = None) -> dict[str, str]:
    """The pinned variables for this CPU (``avx2``: override the detection, for tests):
    :data:`PINNED_ENV`, with ``MKL_CBWR`` = :data:`MKL_FALLBACK` on a CPU without AVX2/FMA3."""
    env = dict(PINNED_ENV)
    if not (cpu_has_avx2_fma() if avx2 is None else avx2):
        env["MKL_CBWR"] = MKL_FALLBACK
    return env


def _mode() -> str:
    mode = os.environ.get(MODE_VAR, "pinned").strip().lower() or "pinned"
    if mode not in _MODES:
        raise NumericsError(f"environment variable {MODE_VAR}={mode!r}: expected one of {list(_MODES)}")
    return mode


def configure() -> dict:
    """Pin the kernel environment (idempotent). Returns :func:`numerics_info` without the
    torch fields (this function never imports torch).

    Must run before ``import torch`` to take effect; if torch is already imported the
    environment is still set (for child processes) and ``numerics_info()["late"]`` says
    that this process's kernels were chosen before the pin."""
    mode = _mode()
    if not _state["configured"]:
        _state["late"] = "torch" in sys.modules
        want = dict(THREAD_ENV)
        if mode == "pinned":
            want.update(pinned_env())
        user = []
        for k, v in want.items():
            if k in os.environ and os.environ[k] != v:
                user.append(k)
            os.environ.setdefault(k, v)
        _state.update(configured=True, mode=mode, user_set=sorted(user))
    return numerics_info(with_torch=False)  # importing torch here would defeat "import topogates" being light


def apply_torch() -> None:
    """In-process torch settings: deterministic algorithms, one intra-op thread."""
    import torch
    torch.use_deterministic_algorithms(True)
    torch.set_num_threads(1)


def _torch_info() -> dict:
    if "torch" not in sys.modules:
        try:
            import torch  # noqa: F401 - configure() ran first in every entry point
        except ImportError:
            return {"torch": None}
    import torch
    cfg = torch.__config__.show()
    blas = "mkl" if "BLAS_INFO=mkl" in cfg else ("openblas" if "BLAS_INFO=open" in cfg else "other")
    return {"torch": torch.__version__, "cpu_capability": torch.backends.cpu.get_cpu_capability(),
            "torch_blas": blas, "torch_threads": int(torch.get_num_threads()),
            "deterministic": bool(torch.are_deterministic_algorithms_enabled())}


def _numpy_blas() -> str | None:
    try:
        import numpy as np
        cfg = np.show_config(mode="dicts")
        return str(cfg.get("Build Dependencies", {}).get("blas", {}).get("name"))
    except Exception:  # noqa: BLE001 - informational only
        return None


def numerics_info(*, with_torch: bool = True) -> dict:
    """What is in force: mode, the pinned variables' values, the torch CPU capability, BLAS
    and thread count (JSON-able; recorded in registry provenance and the results file)."""
    keys = sorted({**PINNED_ENV, **THREAD_ENV})
    info: dict[str, Any] = {
        "mode": _state["mode"] or _mode(),
        "configured": bool(_state["configured"]),
        "env": {k: os.environ.get(k) for k in keys},
        "user_set": list(_state["user_set"]),
        "late": bool(_state["late"]),
        "numpy_blas": _numpy_blas(),
        "machine": _machine(),
    }
    if with_torch:
        info.update(_torch_info())
    return info


def numerics_key() -> dict:
    """The part of :func:`numerics_info` that decides trained weights on one machine type:
    enters the cache keys of trained checkpoints, so a checkpoint trained under one kernel
    configuration is never served to another, and tells a claim whether a frozen run had the
    same numerics as this one (then its readout must match exactly)."""
    return key_from_info(numerics_info())


def key_from_info(info: dict) -> dict:
    """:func:`numerics_key` of a recorded :func:`numerics_info` (e.g. a registry's provenance)."""
    info = dict(info or {})
    return {"cpu_capability": info.get("cpu_capability"), "torch_blas": info.get("torch_blas"),
            "MKL_CBWR": (info.get("env") or {}).get("MKL_CBWR"), "machine": info.get("machine")}


def _machine() -> str:
    import platform
    return platform.machine()
