# SPDX-License-Identifier: GPL-3.0-or-later
"""Gas-field output: the cell-centred field on the rectilinear grid as VTK XML (.vtr, ParaView)
and slices as PNG (matplotlib). Diagnostics only read the solver (STYLE habit 9)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..outputs.vtk import write_vtr

__all__ = ["write_field", "save_slice_png"]


def write_field(solver: Any, path: str | Path, density: float | None = None) -> Path:
    """Write U [m/s] (face velocities averaged to cell centres), p (kinematic [m^2/s^2]; and
    p_Pa = rho p if ``density`` [kg/m^3] is given or the solver knows it), the solid mask, the
    body force f [m/s^2] and div u [1/s] as cell data of a .vtr file."""
    g = solver.grid
    rho = density if density is not None else getattr(solver, "density", None)
    data = {
        "U": solver.cell_velocity(),
        "p": np.array(solver.p),
        "solid": solver.solid.astype(np.uint8),
        "f": np.array(solver.body_force_view),
        "div": solver.divergence(),
    }
    if rho is not None:
        data["p_Pa"] = rho * np.array(solver.p)
    return write_vtr(path, g.x_faces, g.y_faces, g.z_faces, cell_data=data)


def save_slice_png(
    solver: Any, path: str | Path, normal: str = "y", position: float = 0.0, quantity: str = "speed"
) -> Path:
    """PNG of a slice through the cell centres nearest to ``position`` [m] normal to ``normal``
    ("x", "y" or "z"); ``quantity`` "speed" [m/s], "u", "v", "w" or "p". Solid cells are grey."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    g = solver.grid
    axis = "xyz".index(normal)
    idx = int(np.clip(np.searchsorted(g.faces(axis), position) - 1, 0, (g.nx, g.ny, g.nz)[axis] - 1))
    U = solver.cell_velocity()
    field = {
        "speed": np.linalg.norm(U, axis=-1),
        "u": U[..., 0],
        "v": U[..., 1],
        "w": U[..., 2],
        "p": np.array(solver.p),
    }[quantity]
    arr_axis = 2 - axis
    sl = np.take(field, idx, axis=arr_axis)
    solid = np.take(solver.solid, idx, axis=arr_axis)
    sl = np.ma.masked_where(solid, sl)
    others = [a for a in range(3) if a != axis]  # plot axes in (x, y, z) order
    h_ax, v_ax = others[0], others[1]
    # sl has the array axes of the two remaining dimensions in [k, j, i] order: (v_ax, h_ax)
    fig, ax = plt.subplots(figsize=(6, 5), dpi=100)
    cmap = plt.get_cmap("viridis").with_extremes(bad="0.6")
    m = ax.pcolormesh(g.faces(h_ax) * 1e3, g.faces(v_ax) * 1e3, sl, cmap=cmap, shading="flat")
    unit = {"speed": "m/s", "u": "m/s", "v": "m/s", "w": "m/s", "p": "m^2/s^2 (kinematic)"}[quantity]
    fig.colorbar(m, ax=ax, label=f"{quantity} [{unit}]")
    ax.set_xlabel(f"{'xyz'[h_ax]} [mm]")
    ax.set_ylabel(f"{'xyz'[v_ax]} [mm]")
    if v_ax == 2:
        ax.invert_yaxis()  # z points from the nozzle toward the workpiece: draw it downward
    ax.set_aspect("equal")
    ax.set_title(f"gas {quantity}, {normal} = {g.centres(axis)[idx] * 1e3:.3g} mm, t = {solver.time:.4g} s")
    path = Path(path)
    fig.savefig(path)
    plt.close(fig)
    return path
