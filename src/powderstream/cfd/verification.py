# SPDX-License-Identifier: GPL-3.0-or-later
"""Verification cases of the gas solver, shared by the tests (tests/cfd) and the record scripts
(benchmarks/cfd/verify_*.py). Each returns the measured figures; the tolerances and their
justification live in the tests' docstrings."""

from __future__ import annotations

import math

import numpy as np

from . import ghia1982
from .grid import Grid
from .solver import FlowSolver

__all__ = ["cavity", "cavity_errors", "taylor_green_error", "channel_profile_error", "diffusive_dt"]


def diffusive_dt(grid: Grid, nu: float, number: float = 0.5) -> float:
    """dt [s] at which nu dt sum_d 4/h_d^2 = ``number`` on the finest cell. The viscous
    diagonal is implicit (no stability limit), but each PISO corrector is one Jacobi sweep of
    it, so a transient is followed accurately only near this step; the steady state itself
    does not depend on dt."""
    inv = sum(4.0 / grid.widths(a).min() ** 2 for a in range(3) if not (grid.periodic[a] and grid.widths(a).size == 1))
    return number / (nu * inv)


def cavity(n: int, re: float, tolerance: float = 1e-7, max_steps: int = 200000, courant: float = 0.5,
           convection: str = "linear") -> FlowSolver:
    """2-D lid-driven cavity (unit square, lid y = 1 at speed 1 along +x, nu = 1/Re) on an n x n
    grid, one periodic cell in z, run from rest to a steady state (relative change per step
    below ``tolerance``). Central ("linear") convection by default, the scheme of Ghia et al."""
    g = Grid.uniform((0, 0, 0), (1, 1, 1.0 / n), (n, n, 1), periodic=(False, False, True))
    s = FlowSolver(g, 1.0 / re, wall_velocity={"y+": (1.0, 0.0, 0.0)}, max_timestep=1.0,
                   courant=courant, pressure_tolerance=1e-8, convection=convection)
    res = s.run_steady(tolerance=tolerance, max_steps=max_steps)
    s.steady_result = res
    return s


def _centre_line_u(s: FlowSolver) -> tuple[np.ndarray, np.ndarray]:
    """u(y) at x = 0.5: the x-face column there (n even) or the average of the two next to it."""
    g = s.grid
    n = g.nx
    if n % 2 == 0:
        u = np.array(s.u[0, :, n // 2])
    else:  # x = 0.5 is a cell centre: mean of its two x-faces
        u = 0.5 * np.array(s.u[0, :, n // 2] + s.u[0, :, n // 2 + 1])
    y = np.concatenate([[0.0], g.y_centres, [1.0]])
    return y, np.concatenate([[0.0], u, [1.0]])


def _centre_line_v(s: FlowSolver) -> tuple[np.ndarray, np.ndarray]:
    g = s.grid
    n = g.ny
    if n % 2 == 0:
        v = np.array(s.v[0, n // 2, :])
    else:  # y = 0.5 is a cell centre: mean of its two y-faces
        v = 0.5 * np.array(s.v[0, n // 2, :] + s.v[0, n // 2 + 1, :])
    x = np.concatenate([[0.0], g.x_centres, [1.0]])
    return x, np.concatenate([[0.0], v, [0.0]])


def cavity_errors(s: FlowSolver, re: int) -> dict[str, float]:
    """RMS and max deviation from Ghia et al. (1982) of u on x = 0.5 and v on y = 0.5, in units
    of the lid speed (solver values linearly interpolated to the tabulated points)."""
    y, u = _centre_line_u(s)
    x, v = _centre_line_v(s)
    du = np.interp(ghia1982.Y, y, u) - np.array(ghia1982.U[re])
    dv = np.interp(ghia1982.X, x, v) - np.array(ghia1982.V[re])
    return {
        "rms_u": float(np.sqrt(np.mean(du**2))),
        "rms_v": float(np.sqrt(np.mean(dv**2))),
        "max_u": float(np.abs(du).max()),
        "max_v": float(np.abs(dv).max()),
    }


def taylor_green_error(n: int, nu: float = 0.01, t_end: float = 1.0, dt: float | None = None,
                       convection: str = "linear", norm: str = "max") -> float:
    """Max-norm error of u against the decaying Taylor-Green vortex u = sin x cos y e^{-2 nu t},
    v = -cos x sin y e^{-2 nu t} on the periodic box [0, 2 pi]^2 (n x n, one cell in z).
    ``norm``: "max" or "l1" (mean absolute error)."""
    L = 2 * math.pi
    g = Grid.uniform((0, 0, 0), (L, L, L / n), (n, n, 1), periodic=(True, True, True))
    s = FlowSolver(g, nu, max_timestep=1.0, pressure_tolerance=1e-8, pressure_max_iterations=2000,
                   convection=convection)
    xf, yc = g.x_faces, g.y_centres
    s.u[0] = np.sin(xf)[None, :] * np.cos(yc)[:, None]
    s.v[0] = -np.cos(g.x_centres)[None, :] * np.sin(g.y_faces)[:, None]
    s.refresh()
    if dt is None:
        s.advance(t_end)
    else:
        steps = int(round(t_end / dt))
        for _ in range(steps):
            s.step(t_end / steps)
    decay = math.exp(-2 * nu * s.time)
    ue = np.sin(xf)[None, :] * np.cos(yc)[:, None] * decay
    err = np.abs(s.u[0] - ue)
    return float(err.max() if norm == "max" else err.mean())


def channel_profile_error(n: int, driving: str = "force", nu: float = 1.0, t_end: float = 2.0) -> tuple[float, FlowSolver]:
    """Plane Poiseuille flow between no-slip walls y = 0 and y = 1.

    ``driving = "force"``: periodic in x, body force f = 1 along x; exact u = f y (1 - y) / (2 nu).
    ``driving = "pressure"``: free (total-pressure) boundaries at x = 0 and x = 2 with p0 = dp
    and 0; exact u = (dp / L) y (1 - y) / (2 nu) up to the inflow head |u|^2/2 (kept below 1e-9 of
    dp by the small dp). Returns (max |u - exact| / max exact, solver)."""
    if driving == "force":
        g = Grid.uniform((0, 0, 0), (0.5, 1, 0.5), (2, n, 1), periodic=(True, False, True))
        s = FlowSolver(g, nu, max_timestep=diffusive_dt(g, nu), pressure_tolerance=1e-8,
                       pressure_max_iterations=2000)
        s.body_force[..., 0] = 1.0
        grad = 1.0
    else:
        dp, L = 1e-4, 2.0
        g = Grid.uniform((0, 0, 0), (L, 1, 1.0 / n), (4, n, 1), periodic=(False, False, True))
        s = FlowSolver(g, nu, boundaries={"x-": "free", "x+": "free"}, max_timestep=diffusive_dt(g, nu),
                       reference_pressure={"x-": dp, "x+": 0.0}, pressure_tolerance=1e-10,
                       pressure_max_iterations=2000)
        grad = dp / L
    s.advance(t_end)
    y = s.grid.y_centres
    exact = grad * y * (1 - y) / (2 * nu)
    u = np.array(s.u[0, :, 1])
    return float(np.abs(u - exact).max() / exact.max()), s
