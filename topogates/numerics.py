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
    MKL_CBWR              COMPATIBLE MKL's conditional numerical reproducibility, vendor-neutral path
    ONEDNN_MAX_CPU_ISA    SSE41     oneDNN's ISA cap (older name DNNL_MAX_CPU_ISA set too)
    NUMBA_CPU_NAME        generic   numba (the compiled kernels, topogates.compiled) emits portable
                                    x86-64 code, and its on-disk cache is valid on any CPU
    OMP_NUM_THREADS       1         one OpenMP thread: one reduction order
    MKL_NUM_THREADS       1

Why COMPATIBLE and not AVX2 (measured, December 2026). ``MKL_CBWR=AVX2`` trains 1.7-2.5x
faster on this machine, but MKL honours a named branch on Intel CPUs only: on a non-Intel
CPU (this AMD EPYC) it runs its ``AUTO`` branch instead, which dispatches by ISA, so the
weights would depend on the CPU vendor and generation while the variable said "AVX2". The
branch in force is read back from MKL (:func:`mkl_branch`: ``COMPATIBLE`` here under the pin,
``AUTO`` under ``MKL_CBWR=AVX2``), recorded by :func:`numerics_info`, and enters the numerics
key whenever it is not the branch the variable asked for (:func:`key_from_info`), so an
override MKL did not honour never passes for another machine's numerics.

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

__all__ = ["PINNED_ENV", "MODE_VAR", "configure", "mkl_branch", "apply_torch", "numerics_info",
           "numerics_key", "key_from_info", "NumericsError"]

#: environment pinned before torch is imported (see the module docstring)
PINNED_ENV: dict[str, str] = {
    "ATEN_CPU_CAPABILITY": "default",
    "MKL_CBWR": "COMPATIBLE",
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
            want.update(PINNED_ENV)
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


#: MKL's CNR branch codes (mkl_cbwr.h) → names as ``MKL_CBWR`` spells them
_MKL_BRANCHES = {0: "OFF", 1: "BRANCH_OFF", 2: "AUTO", 3: "COMPATIBLE", 4: "SSE2", 6: "SSSE3",
                 7: "SSE4_1", 8: "SSE4_2", 9: "AVX", 10: "AVX2", 11: "AVX512_MIC", 12: "AVX512",
                 13: "AVX512_MIC_E1", 14: "AVX512_E1"}


def mkl_branch() -> str | None:
    """The CNR branch MKL runs under, read back from MKL (``mkl_cbwr_get(MKL_CBWR_BRANCH)``,
    through the ``mkl_serv_cbwr_get`` service symbol that torch's statically linked MKL
    exports); None when it cannot be read (torch not imported, another BLAS, no such symbol).
    Why: MKL runs a named branch on Intel CPUs only and ``AUTO`` elsewhere (module docstring),
    so the variable alone does not say which code ran."""
    torch = sys.modules.get("torch")
    if torch is None:
        return None
    try:
        import ctypes
        lib = ctypes.CDLL(os.path.join(os.path.dirname(torch.__file__), "lib", "libtorch_cpu.so"))
        get = lib.mkl_serv_cbwr_get
    except (OSError, AttributeError):
        return None
    get.restype, get.argtypes = ctypes.c_int, [ctypes.c_int]
    code = int(get(1))                                   # MKL_CBWR_BRANCH
    return _MKL_BRANCHES.get(code, str(code))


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
            "deterministic": bool(torch.are_deterministic_algorithms_enabled()),
            "mkl_branch": mkl_branch() if blas == "mkl" else None}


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
            "MKL_CBWR": _mkl_key(info), "machine": info.get("machine")}


def _mkl_key(info: dict) -> str | None:
    """``MKL_CBWR`` as asked for, with the branch MKL actually ran appended when that is
    another one (``"AVX2 (runs AUTO)"`` on a non-Intel CPU); the variable alone when the
    branch was not recorded (older provenance) or the variable is unset (MKL's own choice)."""
    asked = (info.get("env") or {}).get("MKL_CBWR")
    ran = info.get("mkl_branch")
    if asked is None or ran is None:
        return asked
    name = asked.split(",")[0].strip().upper()
    name = name.split("=", 1)[1].strip() if name.startswith("BRANCH=") else name
    return asked if name == ran else f"{asked} (runs {ran})"


def _machine() -> str:
    import platform
    return platform.machine()
