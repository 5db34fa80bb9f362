# SPDX-License-Identifier: GPL-3.0-or-later
"""Gas phase: incompressible laminar PISO finite volumes on a staggered Cartesian grid.

``Grid`` (graded per axis) -> ``FlowSolver`` (by hand for verification cases, or
``FlowSolver.from_case(case)`` around the nozzle with the paper's boundary conditions) ->
``step()`` / ``advance()`` / ``run_steady()``; fields are numpy views (contract section 6, "CFD data layout").
Scheme and verification: ``cpp/cfd/flow.hpp``, ``tests/cfd/``.
"""

from .grid import Grid, graded_faces, uniform_faces
from .solver import SIDES, FlowSolver, SteadyResult
from .steady import load_or_compute, steady_start

__all__ = ["Grid", "FlowSolver", "SteadyResult", "SIDES", "graded_faces", "uniform_faces", "steady_start", "load_or_compute"]
