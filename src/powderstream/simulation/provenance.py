# SPDX-License-Identifier: GPL-3.0-or-later
"""What makes an output folder self-describing: ``case.toml`` (the case as resolved, every
default written with its unit; ``run --resume DIR`` reads it back) and ``run.json`` (package
version and source commit, seed, threads, backend, command line, start and end times, machine),
with one entry per part of a resumed run.

The source commit is read with ``git`` only when the package is imported from a git checkout of
its own source (an editable install); an installed wheel records its version only.
"""

from __future__ import annotations

import datetime as _dt
import json
import os
import platform
import subprocess
import sys
from functools import lru_cache
from pathlib import Path
from typing import Any

from pydantic import BaseModel

__all__ = ["RUN_JSON", "SAVED_CASE", "source_commit", "machine_summary", "RunRecord", "saved_case", "case_differences",
           "simd_summary", "simd_text", "cpu_simd_flags"]

#: the provenance file of a run, in its output folder
RUN_JSON = "run.json"
#: the resolved case of a run, in its output folder
SAVED_CASE = "case.toml"


@lru_cache(maxsize=1)
def source_commit() -> dict[str, Any] | None:
    """``{"commit", "dirty"}`` of the git checkout the package is imported from, else None."""
    pkg = Path(__file__).resolve().parents[1]  # .../src/powderstream
    root = pkg.parents[1]
    if pkg != root / "src" / "powderstream" or not (root / ".git").exists():
        return None  # an installed package: its version says what it is
    try:
        head = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True,
                              timeout=10)
        if head.returncode != 0:
            return None
        status = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
                                capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    return {"commit": head.stdout.strip(), "dirty": bool(status.stdout.strip()) if status.returncode == 0 else None}


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith(("model name", "Hardware", "Model")):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


#: the vector-extension flags a record names (x86 ``flags``, ARM ``Features`` of /proc/cpuinfo)
SIMD_FLAGS = ("sse2", "sse4_2", "avx", "avx2", "fma", "avx512f", "avx512vl", "avx512bw", "avx512dq",
              "asimd", "sve", "sve2")


def cpu_simd_flags() -> list[str]:
    """The vector extensions of this CPU that the kernel lists, in :data:`SIMD_FLAGS` order
    (empty where /proc/cpuinfo does not exist)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith(("flags", "Features")):
                have = set(line.split(":", 1)[1].split())
                return [f for f in SIMD_FLAGS if f in have]
    except OSError:
        pass
    return []


def machine_summary() -> dict[str, Any]:
    """Host, OS, CPU model and its SIMD flags, logical cores, memory [GiB], load average, Python
    and numpy."""
    import numpy as np

    try:
        mem = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 1024**3
    except (ValueError, OSError, AttributeError):
        mem = None
    try:
        load = [round(x, 2) for x in os.getloadavg()]
    except OSError:
        load = None
    return {"host": platform.node(), "os": platform.platform(), "cpu": _cpu_model(), "simd_flags": cpu_simd_flags(),
            "logical_cores": os.cpu_count(),
            "memory_GiB": round(mem, 1) if mem else None, "load_average_1_5_15min": load,
            "python": platform.python_version(), "numpy": np.__version__}


def simd_summary() -> dict[str, Any]:
    """The compiled core's SIMD path in use (None: the core is not built), the paths built and those
    the CPU supports, and the OpenMP wait settings. A bad ``POWDERSTREAM_SIMD``: a CaseError."""
    from .. import _core

    try:
        paths = _core.simd_paths()
    except ImportError:
        return {"simd_path": None, "simd_paths_built": [], "simd_paths_cpu": [], "omp_wait": _core.wait_policy()}
    return {"simd_path": _core.simd_path(), "simd_paths_built": paths["built"], "simd_paths_cpu": paths["supported"],
            "omp_wait": _core.wait_policy()}


def simd_text() -> str:
    """One line: ``SIMD path: avx2 (built: baseline, avx2, avx512; CPU: AMD EPYC ...)``."""
    s = simd_summary()
    if s["simd_path"] is None:
        return "SIMD path: none (the compiled core is not built)"
    return (f"SIMD path: {s['simd_path']} (built: {', '.join(s['simd_paths_built'])}; CPU: {_cpu_model()}, "
            f"supports {', '.join(s['simd_paths_cpu'])})")


def _now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")


def saved_case(output_dir: str | Path):
    """The case saved in a run's output folder (``case.toml``), or None if it has none."""
    from ..case import Case

    path = Path(output_dir) / SAVED_CASE
    return Case.load(path) if path.is_file() else None


def case_differences(saved: Any, given: Any, *, ignore: tuple[str, ...] = ("run",), limit: int = 6) -> list[str]:
    """The keys where ``given`` differs from ``saved``, each as "key: saved X, given Y" in the
    case file's units (sections in ``ignore`` are left out)."""
    from ..case.io import format_value

    diffs: list[str] = []

    def walk_models(a_obj: Any, b_obj: Any, key: str) -> None:
        for k in type(a_obj).model_fields:
            if not key and k in ignore:
                continue
            va, vb = getattr(a_obj, k), getattr(b_obj, k)
            full = f"{key}.{k}" if key else k
            if isinstance(va, BaseModel) and type(va) is type(vb):
                walk_models(va, vb, full)
                continue
            if (isinstance(va, list) and isinstance(vb, list) and len(va) == len(vb) and va
                    and all(isinstance(x, BaseModel) for x in va + vb)):
                for i, (xa, xb) in enumerate(zip(va, vb)):
                    walk_models(xa, xb, f"{full}[{i}]")
                continue
            da = va.model_dump(mode="json") if hasattr(va, "model_dump") else _jsonable(va)
            db = vb.model_dump(mode="json") if hasattr(vb, "model_dump") else _jsonable(vb)
            if da != db:
                diffs.append(f"{full}: saved {_short(format_value(va, type(a_obj), k))}, given "
                             f"{_short(format_value(vb, type(b_obj), k))}")

    walk_models(saved, given, "")
    if len(diffs) > limit:
        diffs = diffs[:limit] + [f"... and {len(diffs) - limit} more"]
    return diffs


def _short(text: str, n: int = 100) -> str:
    return text if len(text) <= n else text[: n - 3] + "..."


def _jsonable(v: Any) -> Any:
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if hasattr(v, "model_dump"):
        return v.model_dump(mode="json")
    return v


class RunRecord:
    """``run.json`` of one output folder: created or extended (a resumed run adds a part) at the
    start of a run, completed at its end."""

    def __init__(self, output_dir: str | Path, case: Any, *, backend: str, threads: int, end_time: float,
                 resume: bool) -> None:
        from .. import __version__

        self.path = Path(output_dir) / RUN_JSON
        old = None
        if resume and self.path.is_file():
            try:
                old = json.loads(self.path.read_text())
            except (OSError, ValueError):
                old = None
        src = case.source_file
        self.data: dict[str, Any] = old or {
            "package": "powderstream", "version": __version__, "source": source_commit(),
            "case_file": SAVED_CASE, "case_source": str(src) if src is not None else None,
            "seed": case.seed, "backend": backend, "parts": []}
        self.part = {"version": __version__, "source": source_commit(), "command": list(sys.argv),
                     "threads_requested": threads, "threads_used": _threads_used(threads),
                     "end_time_s": end_time, "resumed": bool(resume), "started": _now(), "finished": None,
                     "status": "running", "machine": machine_summary()}
        self.part.update(simd_summary())
        self.data["parts"].append(self.part)

    def start(self, case: Any) -> None:
        """Write ``case.toml`` (a new run) and ``run.json``."""
        from ..case.io import case_to_toml

        saved = self.path.parent / SAVED_CASE
        if not self.part["resumed"] or not saved.is_file():
            saved.write_text(case_to_toml(case, target_dir=saved.parent), encoding="utf-8")
        self._write()

    def finish(self, status: str, message: str | None = None) -> None:
        self.part.update(finished=_now(), status=status, message=message)
        self._write()

    def _write(self) -> None:
        try:
            tmp = self.path.with_suffix(".json.tmp")
            tmp.write_text(json.dumps(self.data, indent=2) + "\n", encoding="utf-8")
            os.replace(tmp, self.path)
        except OSError:  # the provenance never stops a run; the folder was checked writable at start
            pass


def _threads_used(threads: int) -> int:
    """The OpenMP threads a run starts with (0: the most it may use; fewer while other processes
    keep cores busy, see summary.json's run.thread_wall_time)."""
    if threads > 0:
        return threads
    try:
        from .._core import _common

        n = getattr(_common, "max_threads", None)
        if callable(n):
            return int(n())
    except ImportError:
        pass
    return os.cpu_count() or 1
