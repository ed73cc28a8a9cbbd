"""The machine a number was computed on: CPU model, the kernels torch and the BLAS dispatch to, threads.

    from mvbench.host import host_info
    host_info()   # {"cpu_model": "AMD EPYC", "cpu_capability": "AVX512", "blas": "mkl", ...}

Runs are bit-identical on one host but not across hosts: torch picks its vectorised kernels by the CPU's
instruction set (``cpu_capability``), oneDNN and MKL pick theirs too, and float sums split over another
number of threads round differently. So every result cell, checkpoint config and evidence file records
these fields (docs/evaluation.md, "What reproduces bit for bit"). :data:`PORTABLE_DISPATCH` is the setting
that pins every one of those dispatches to one level.
"""

from __future__ import annotations

import functools
import os
import platform
from typing import Any

#: Environment variables that fix the instruction set torch, oneDNN and MKL dispatch to, read by each library
#: when it first runs a kernel (so they must be set before torch computes anything). AVX2 is the level every
#: x86-64 CPU of the last decade has; docs/evaluation.md says what pinning it costs and what it fixes
#: (docs/evidence/host-dependence.json: on an AVX-512 host, ATen's and oneDNN's own choices each change
#: ViPILA's pretrained weights; pinned, two runs agree bit for bit, at 1.17x the pretraining time).
PORTABLE_DISPATCH = {"ATEN_CPU_CAPABILITY": "avx2", "ONEDNN_MAX_CPU_ISA": "AVX2", "MKL_CBWR": "AVX2,STRICT"}
NATIVE = "MVBENCH_NATIVE_DISPATCH"
"""Set to 1 to let torch, oneDNN and MKL pick the host's own kernels (faster on AVX-512, not portable)."""


def pin_dispatch(environ=os.environ) -> dict[str, str]:
    """Pin the kernel dispatch to :data:`PORTABLE_DISPATCH` on an x86-64 CPU, unless ``MVBENCH_NATIVE_DISPATCH=1``;
    a variable the user set already is kept. Returns what is in force. The ``mvbench`` command calls it first thing, before
    torch runs a kernel (afterwards torch's choice is fixed for the process); a script calls it the same way."""
    if environ.get(NATIVE) != "1" and platform.machine().lower() in ("x86_64", "amd64"):  # x86 levels only
        for key, value in PORTABLE_DISPATCH.items():
            environ.setdefault(key, value)
    return {k: environ[k] for k in PORTABLE_DISPATCH if k in environ}


def dispatch_key() -> str:
    """The kernel choices a computed number depends on, for cache keys: torch's capability in force and the
    oneDNN and MKL settings (``AVX2|ONEDNN_MAX_CPU_ISA=AVX2|MKL_CBWR=AVX2,STRICT`` when pinned)."""
    pins = [f"{k}={os.environ[k]}" for k in PORTABLE_DISPATCH if k != "ATEN_CPU_CAPABILITY" and k in os.environ]
    return "|".join([cpu_capability(), *pins])


@functools.lru_cache(maxsize=1)
def cpu_model() -> str:
    """The CPU's model name (``/proc/cpuinfo``'s, else platform's), e.g. ``AMD EPYC``."""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith(("model name", "Model", "Hardware")) and ":" in line:
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown"


def cpu_capability() -> str:
    """The vector instruction level torch's CPU kernels dispatch to (``AVX512``, ``AVX2``, ``DEFAULT``, ...)."""
    import torch

    return torch.backends.cpu.get_cpu_capability()


@functools.lru_cache(maxsize=1)
def _blas() -> dict[str, Any]:
    """torch's BLAS (from its build settings) and numpy's (from its build configuration)."""
    import torch

    config = torch.__config__.show()
    torch_blas = next((part.split("=", 1)[1] for part in config.replace(",", " ").split() if part.startswith("BLAS_INFO=")),
                      "unknown")  # fmt: skip
    return {"blas": torch_blas, "numpy_blas": _numpy_blas()}


def _numpy_blas() -> str:
    """numpy's BLAS as its build recorded it (name and version): the same whatever else the process loaded,
    unlike threadpoolctl's list of the BLAS libraries loaded so far."""
    import numpy as np

    try:
        blas = np.__config__.CONFIG["Build Dependencies"]["blas"]
        return f"{blas['name']} {blas.get('version', '')}".strip()
    except (AttributeError, KeyError, TypeError):
        return "unknown"


def host_info() -> dict[str, Any]:
    """What makes a number host-dependent, as it stands now (threads are read at the call)."""
    import torch

    return {
        "cpu_model": cpu_model(),
        "cpu_capability": cpu_capability(),
        **_blas(),
        "torch_threads": torch.get_num_threads(),
        "torch_interop_threads": torch.get_num_interop_threads(),
        "cores": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1),
        "machine": platform.machine(),
        "python": platform.python_version(),
        "torch": torch.__version__,
        "dispatch_pins": {k: os.environ[k] for k in PORTABLE_DISPATCH if k in os.environ},
    }


def release_memory() -> bool:
    """Hand the C heap's free pages back to the OS (glibc's ``malloc_trim``); False where there is no glibc.

    A long-lived worker (a sweep's, task admission's) runs one evaluation after another; each frees its arrays,
    but glibc keeps the freed pages of its arenas, so the resident size only grew: an admission worker reached
    9.2 GB and the OOM killer ended it. Measured here: four evaluations in one process grew it from 791 to 1,132
    MB, and ``malloc_trim`` after each brought it back to 510-526 MB (Python's own allocations grew by 0.3 MB).
    """
    import ctypes
    import ctypes.util

    name = ctypes.util.find_library("c")
    if platform.system() != "Linux" or not name:
        return False
    try:
        trim = ctypes.CDLL(name).malloc_trim
    except (OSError, AttributeError):  # musl and others have no malloc_trim
        return False
    trim(0)
    return True
