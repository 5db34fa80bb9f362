# SPDX-License-Identifier: GPL-3.0-or-later
"""The compiled C++ core of powderstream (built by scikit-build-core + nanobind).

One extension module per solver layer, mirroring ``cpp/``:

* ``_common``   - build information, OpenMP thread control, the CPU's SIMD paths
* ``_dem``      - discrete elements for the powder (``cpp/dem``)
* ``_cfd``      - incompressible PISO finite-volume solver (``cpp/cfd``)
* ``_coupling`` - gas <-> particle exchange (``cpp/coupling``)

The solver modules are built once per SIMD path (``_cfd_baseline``, ``_cfd_avx2``,
``_cfd_avx512`` on x86-64; ``baseline`` only elsewhere: NEON is part of armv8-a), all with the
same arithmetic, so every path gives the same bits. At the first access to ``_dem``, ``_cfd``
or ``_coupling`` this package picks the best path the CPU supports among those built (or the one
named by the environment variable ``POWDERSTREAM_SIMD``) and imports that path's modules under
the plain names; ``from powderstream._core import _cfd`` works as before. One path per process:
the variants register the same C++ types.

Importing this package loads no compiled code. It sets ``GOMP_SPINCOUNT`` to ``SPIN_COUNT``
(unless the user set ``OMP_WAIT_POLICY`` or ``GOMP_SPINCOUNT``) before the OpenMP runtime is
loaded: an idle OpenMP thread spins that many times (about 0.1 ms), then sleeps, so it neither
burns a shared machine's cores for long (libgomp's own default spins ~100 times longer) nor
sleeps through the short gaps between the gas solver's parallel loops.
"""

from __future__ import annotations

import importlib
import os
import sys
from types import ModuleType
from typing import Any

__all__ = ["_common", "_dem", "_cfd", "_coupling", "simd_path", "simd_paths", "SIMD_ENV", "PATHS",
           "SPIN_COUNT", "wait_policy"]

#: the environment variable that forces a path
SIMD_ENV = "POWDERSTREAM_SIMD"
#: every path a build may carry, worst to best
PATHS = ("baseline", "avx2", "avx512")
#: the modules built once per path
_VARIANT_MODULES = ("_dem", "_cfd", "_coupling", "_dem_bench")

#: the spins of a waiting OpenMP thread before it sleeps (libgomp: one PAUSE each on x86-64, 33 ns
#: on the AMD EPYC of the records, so ~0.1 ms there). Long enough to skip the wake-up of a sleeping
#: thread (tens of microseconds in a VM) between the gas solver's parallel loops, short enough to
#: burn little of a shared core; beside busy processes the default thread count (run.threads = 0)
#: leaves no team that waits. Measured: benchmarks/build/results/wait_policy_main_job.md.
SPIN_COUNT = 3000

# The OpenMP runtime (libgomp) reads its wait settings once, when it is loaded, i.e. at the first
# import of a compiled module: set the default here, before any.
_WAIT_USER = "OMP_WAIT_POLICY" in os.environ or "GOMP_SPINCOUNT" in os.environ
if not _WAIT_USER:
    os.environ["GOMP_SPINCOUNT"] = str(SPIN_COUNT)

_path: str | None = None  # the path of this process, fixed at the first import of a solver module


def wait_policy() -> dict[str, Any]:
    """The OpenMP wait settings of this process: ``OMP_WAIT_POLICY``, ``GOMP_SPINCOUNT`` (None:
    not set) and who set them (``"user"`` or ``"powderstream"``)."""
    return {"OMP_WAIT_POLICY": os.environ.get("OMP_WAIT_POLICY"), "GOMP_SPINCOUNT": os.environ.get("GOMP_SPINCOUNT"),
            "set_by": "user" if _WAIT_USER else "powderstream"}


def simd_paths() -> dict[str, list[str]]:
    """``{"built": [...], "supported": [...]}``: the paths this build carries and those the CPU
    can run, worst to best (ImportError if the core is not built)."""
    from . import _common

    return {"built": list(_common.built_paths()), "supported": list(_common.cpu_paths())}


def _choose() -> str:
    """The path for this process: ``POWDERSTREAM_SIMD`` if set (and not ``best``), else the best
    path both built and supported. Bad value: a CaseError naming the variable."""
    from ..errors import CaseError

    paths = simd_paths()
    built, supported = paths["built"], paths["supported"]
    usable = [p for p in built if p in supported]
    want = os.environ.get(SIMD_ENV, "").strip().lower()
    accepted = ", ".join(["best", *usable])
    if want in ("", "best"):
        if not usable:
            raise CaseError(SIMD_ENV, want or "best", f"this CPU supports none of the paths built "
                            f"({', '.join(built)}; CPU: {', '.join(supported)})")
        return usable[-1]
    if want not in PATHS:
        raise CaseError(SIMD_ENV, want, f"accepted values: {accepted}")
    if want not in built:
        raise CaseError(SIMD_ENV, want, f"this build has no {want} path (built: {', '.join(built)}); accepted "
                        f"values: {accepted}")
    if want not in supported:
        raise CaseError(SIMD_ENV, want, f"this CPU cannot run the {want} path (it supports: "
                        f"{', '.join(supported)}); accepted values: {accepted}")
    return want


def simd_path() -> str:
    """The SIMD path of this process (chosen, and fixed, at the first call or solver import)."""
    global _path
    if _path is None:
        _path = _choose()
    return _path


def _load(name: str) -> ModuleType:
    mod = importlib.import_module(f"{__name__}.{name}_{simd_path()}")
    globals()[name] = mod
    sys.modules[f"{__name__}.{name}"] = mod  # `import powderstream._core._cfd` finds it too
    return mod


def __getattr__(name: str) -> Any:  # PEP 562: nothing compiled is loaded before it is used
    if name == "_common":
        return importlib.import_module(f"{__name__}._common")
    if name in _VARIANT_MODULES:
        return _load(name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
