# SPDX-License-Identifier: GPL-3.0-or-later
"""``run_case``: a case end to end, in any mode and on any backend (DESIGN sections 1 and 7).

The composition root: it checks the run's options, prepares the output folder and its log, builds
the :class:`~powderstream.simulation.Simulation` of the case (its scene, engines and writers) and
executes it; ``run.backend = "yade-openfoam"`` hands the case to that backend's launcher instead.

Output folder: ``summary.json``, ``crossings.h5``, ``collisions.npz``, ``removals.npz``,
``run.log``, ``run.json`` and ``case.toml`` (provenance: :mod:`.provenance`), ``particles/`` (.vtp series + particles.pvd), in the coupled modes ``gas/`` (.vtr
series + gas.pvd) and ``gas_steady.npz``, ``checkpoint.npz``, PNG figures
(:mod:`powderstream.writers`).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from ..errors import CaseError
from .output_folder import prepare_output, run_log
from .provenance import SAVED_CASE, RunRecord, case_differences, saved_case

__all__ = ["run_case"]


def run_case(case: Any, output_dir: str | Path, *, end_time: float | None = None,
             threads: int | None = None, resume: bool = False, force: bool = False,
             steady_state: str | Path | None = None, progress: bool = True, **backend_options: int) -> dict:
    """Run ``case`` and write its results into ``output_dir``; returns the summary dict.

    ``end_time`` [s] and ``threads`` override ``case.run``. ``resume=True`` continues from
    ``output_dir/checkpoint.npz``: the result equals the uninterrupted run's bit for bit (same
    thread count) when the checkpoint was written during that run (periodic, Ctrl-C / SIGTERM, or
    the last one before a kill). Continuing a *finished* run to a later ``end_time`` starts from
    its last checkpoint, which lies on the chunk grid of the loop: every run writes one at the
    last grid point at or before its end time, so the continuation replays the chunk that the end
    time cut and equals the longer uninterrupted run bit for bit. ``steady_state``: a saved steady
    gas state to start from (coupled modes). ``backend_options`` (yade-openfoam):
    ``fluid_ranks``, ``dem_ranks``, ``dem_threads``.
    """
    if case.run.backend == "yade-openfoam":
        from ..backends.yade_openfoam import run as run_yade_openfoam

        if resume or steady_state is not None:
            raise CaseError("run.backend", "yade-openfoam",
                            "resume and --steady-state exist on the native backend only")
        # the launcher owns the folder and writes case.toml and run.json itself
        return run_yade_openfoam(case, output_dir, fluid_ranks=backend_options.get("fluid_ranks", 1),
                                 dem_ranks=backend_options.get("dem_ranks", 1),
                                 dem_threads=backend_options.get("dem_threads", 1),
                                 end_time=end_time, force=force)
    t_end = float(case.run.end_time if end_time is None else end_time)
    if not (t_end > 0 and math.isfinite(t_end)):
        raise CaseError("run.end_time", t_end, "accepted range: 0 < value [s]")
    nthreads = case.run.threads if threads is None else int(threads)
    if nthreads < 0:
        raise CaseError("run.threads", nthreads, "accepted range: 0 <= value (0 = the free cores)")
    if steady_state is not None and case.coupling.mode == "ballistic":
        raise CaseError("steady_state", str(steady_state), "has no use in coupling.mode = 'ballistic' (no gas)")
    output_dir = Path(output_dir)
    if case.nozzle.kind == "stl":
        # a bad mesh body is refused before anything is written (the mesh is read once: cached)
        from ..nozzle import Nozzle

        Nozzle.from_case(case)
    prepare_output(output_dir, force=force, resume=resume)
    if resume:
        _same_case(case, output_dir)
    from .simulation import Simulation

    record = RunRecord(output_dir, case, backend="native", threads=nthreads, end_time=t_end, resume=resume)
    record.start(case)
    status, message = "failed", None
    try:
        with run_log(output_dir, append=resume):
            sim = Simulation.from_case(case, output_dir, threads=nthreads, steady_state=steady_state,
                                       progress=progress)
            summary = sim.execute(t_end, resume=resume)
        status = summary.get("status", "completed")
        return summary
    except KeyboardInterrupt as exc:
        status, message = "interrupted", str(exc) or None
        raise
    except Exception as exc:
        message = str(exc)
        raise
    finally:
        record.finish(status, message)


def _same_case(case: Any, output_dir: Path) -> None:
    """Refuse to resume ``output_dir`` with a case other than the one saved there (only the run
    section may change), naming what differs."""
    from .simulation import case_fingerprint

    saved = saved_case(output_dir)
    if saved is None or case_fingerprint(saved) == case_fingerprint(case):
        return  # a folder of an older version without case.toml: the checkpoint's fingerprint decides
    diffs = case_differences(saved, case)
    raise CaseError("resume", str(output_dir),
                    "the case differs from the one this folder was run with (only the [run] section may "
                    "change on resume): " + "; ".join(diffs or ["(the outlet-BC data or another table)"])
                    + f". Resume without a case argument to use the saved {SAVED_CASE}")
