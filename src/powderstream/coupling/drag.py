# SPDX-License-Identifier: GPL-3.0-or-later
"""Drag laws of the point-force coupling, chosen by name (``case.coupling.drag``).

Each law is a pure function of the particle Reynolds number ``Re_p = rho_f |u_f - u_p| d / mu``
(computed once per particle and exchange by the coupling kernel) and returns the ratio
``F / F_Stokes`` of its drag to Stokes drag, so that the force on the particle is

    F = 3 pi mu d (u_f - u_p) * factor(Re_p)        [N]

The compiled kernel (``cpp/coupling/exchange.hpp``) holds the same formulas; these numpy versions
are the documented reference the tests compare it with.

| name               | factor(Re_p)                                   | source                         |
|--------------------|------------------------------------------------|--------------------------------|
| `stokes`           | 1                                              | Stokes (1851); paper eq. (3)   |
| `schiller_naumann` | 1 + 0.15 Re^0.687 (Re < 1000); 0.44 Re/24 above | Schiller & Naumann (1933); Newton C_D = 0.44 above 1000 |
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np


def stokes(re: np.ndarray | float) -> np.ndarray:
    """Stokes drag, paper eq. (3): F = 3 pi mu d (u_f - u_p), factor 1.

    Exact in the creeping-flow limit Re_p -> 0 (Stokes 1851). In a DED stream Re_p is 4-200, where
    it is low by 1.4-7x (DESIGN section 5); the summary reports the Re_p seen.
    """
    return np.ones_like(np.asarray(re, dtype=float))


def schiller_naumann(re: np.ndarray | float) -> np.ndarray:
    """Schiller & Naumann (1933), Z. Ver. Dtsch. Ing. 77:318.

    C_D = 24/Re_p (1 + 0.15 Re_p^0.687) for Re_p < 1000, i.e. F = F_Stokes (1 + 0.15 Re_p^0.687);
    beyond Re_p = 1000 the Newton regime C_D = 0.44 (Clift, Grace & Weber 1978, table 5.2), i.e.
    F / F_Stokes = C_D Re_p / 24. The two branches meet within 0.4 % at Re_p = 1000.
    """
    re = np.asarray(re, dtype=float)
    return np.where(re < 1000.0, 1.0 + 0.15 * np.power(re, 0.687), 0.44 * re / 24.0)


#: Registry of drag laws by case name (OpenFOAM-style run-time selection).
DRAG_LAWS: dict[str, Callable[[np.ndarray | float], np.ndarray]] = {
    "stokes": stokes,
    "schiller_naumann": schiller_naumann,
}


def drag_force(law: str, diameter, rel_velocity, density: float, viscosity: float) -> np.ndarray:
    """Drag [N] of the named law for diameters (N,) [m] and u_f - u_p (N, 3) [m/s] (numpy reference)."""
    d = np.asarray(diameter, dtype=float)
    w = np.asarray(rel_velocity, dtype=float)
    re = density * np.linalg.norm(w, axis=-1) * d / viscosity
    k = 3.0 * np.pi * viscosity * d * DRAG_LAWS[law](re)
    return k[..., None] * w


def response_time(diameter, particle_density: float, viscosity: float):
    """Stokes particle response time tau_p = rho_p d^2 / (18 mu) [s]."""
    return particle_density * np.asarray(diameter, dtype=float) ** 2 / (18.0 * viscosity)
