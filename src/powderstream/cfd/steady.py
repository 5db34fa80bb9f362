# SPDX-License-Identifier: GPL-3.0-or-later
"""Steady start (DESIGN section 4): run the gas of a case alone until the relative change per
step falls below ``cfd.steady_tolerance``, or after a bounded simulated time of three
flow-through times of the box at the fastest outlet speed (:func:`.nozzle_bc.steady_time_bound`;
6.2 ms for the default nozzle), at most ``cfd.steady_max_steps`` steps; save the state, and start
coupled runs from it with :meth:`FlowSolver.load` or :func:`load_or_compute`. A laminar jet at
the nozzle's Reynolds numbers can stay unsteady (the change per step levels off near 1e-2); the
time bound then ends the start with a warning "statistically steady, not converged" and
``SteadyResult.reason = "max_time"``, never an error."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Callable

from ..errors import CaseError
from .solver import FlowSolver, SteadyResult

__all__ = ["steady_start", "load_or_compute"]


def steady_start(
    case: Any,
    path: str | Path | None = None,
    progress: Callable[[int, Any], None] | None = None,
    solver: FlowSolver | None = None,
) -> tuple[FlowSolver, SteadyResult]:
    """Gas flow of ``case`` run towards its steady state; saved to ``path`` (NPZ) if given.

    ``cfd.steady_max_steps = 0`` means no steady start: the solver is returned at rest. A run that
    does not reach the tolerance is returned (and saved) with ``converged = False``: laminar jets
    may stay unsteady, and the caller decides (the summary reports it)."""
    s = FlowSolver.from_case(case) if solver is None else solver
    tol = case.cfd.steady_tolerance
    if tol <= case.cfd.pressure_tolerance:
        raise CaseError(
            "cfd.steady_tolerance", tol,
            f"must exceed cfd.pressure_tolerance = {case.cfd.pressure_tolerance:g}: the pressure "
            "solve leaves a change of about its tolerance in every step",
        )
    n = case.cfd.steady_max_steps
    if n == 0:
        res = SteadyResult(False, 0, float("inf"), s.time)
    else:
        res = s.run_steady(tolerance=tol, max_steps=n, callback=progress)
    s.steady_result = res
    if path is not None:
        s.save(path)
    return s, res


def load_or_compute(case: Any, path: str | Path, progress: Callable[[int, Any], None] | None = None) -> FlowSolver:
    """The saved steady state at ``path`` if it exists and matches the case's grid, else a new
    steady start saved there."""
    path = Path(path)
    if path.exists():
        fresh = FlowSolver.from_case(case)
        import numpy as np

        d = np.load(path, allow_pickle=False)
        if all(np.array_equal(d[k], getattr(fresh.grid, k)) for k in ("x_faces", "y_faces", "z_faces")) and np.array_equal(
            d["solid"], fresh.solid
        ):
            fresh.load_fields(d)
            return fresh
    s, _ = steady_start(case, path, progress)
    return s
