# SPDX-License-Identifier: GPL-3.0-or-later
"""Hand-made coupled systems for the simulation tests: a DEM system of a few spheres and a small
periodic gas box (a module with a unique name: conftest modules of several test folders clash)."""

from __future__ import annotations

import numpy as np

RHO_F = 1.66  # [kg/m^3] argon (DESIGN section 4)
MU = 2.23e-5  # [Pa s]
RHO_P = 7980.0  # [kg/m^3] 316L


def make_dem(positions, velocities, radii, *, gravity=(0.0, 0.0, 0.0), h=1e-7, nflight=10,
             youngs=193e9, box=None):
    """A linear-law DEM system with the given spheres (316L) and no walls."""
    from powderstream._core import _dem

    s = _dem.System(0, np.asarray(gravity, dtype=float), 0.25)
    mat = s.add_material(RHO_P, youngs, 0.3, 0.3, 1.0)
    s.set_stepping(h, nflight, 1e-5, 0.2)
    if box is not None:
        s.set_box(np.asarray(box[0], float), np.asarray(box[1], float))
    pos = np.ascontiguousarray(positions, dtype=float).reshape(-1, 3)
    n = len(pos)
    s.add_spheres(pos, np.ascontiguousarray(velocities, dtype=float).reshape(-1, 3), np.zeros((n, 3)),
                  np.ascontiguousarray(radii, dtype=float).reshape(-1), np.full(n, mat, dtype=np.int32))
    return s


def make_periodic_flow(velocity, *, n=4, length=4e-3, max_dt=1e-5):
    """A periodic gas box of n^3 cells with a uniform velocity [m/s] (stays uniform without force)."""
    from powderstream.cfd import FlowSolver, Grid

    g = Grid.uniform((0.0, 0.0, 0.0), (length,) * 3, (n, n, n), periodic=(True, True, True))
    f = FlowSolver(g, MU / RHO_F, max_timestep=max_dt)
    f.u[...] = velocity[0]
    f.v[...] = velocity[1]
    f.w[...] = velocity[2]
    f.refresh()
    return f




def toy_case(**over):
    """A small nozzle case for end-to-end tests: the default three-jet nozzle with 3 mm bores
    (so a 0.74 mm grid resolves them: ~19k cells), 4 ms of stream, one thread, no checkpoints.
    ``over``: ``section__key=value`` overrides (SI)."""
    from powderstream.case import Case

    d = Case.default().model_dump()
    d["nozzle"]["outlet_diameter"] = 3e-3
    d["domain"]["half_width"] = 10e-3
    d["domain"]["z_min"] = -3e-3
    d["domain"]["z_max"] = 16e-3
    g = d["domain"]["grid"]
    g.update(spacing=0.74e-3, coarse_spacing=1.5e-3, growth=1.2, grading="graded")
    d["cfd"]["steady_max_steps"] = 400
    d["cfd"]["steady_tolerance"] = 1e-3
    d["run"]["end_time"] = 4e-3
    d["run"]["threads"] = 1
    d["outputs"]["checkpoint_interval"] = 1.0
    d["outputs"]["figures"] = False
    for k, v in over.items():
        sec, key = k.split("__")
        if "." in sec:
            a, b = sec.split(".")
            d[a][b][key] = v
        else:
            d[sec][key] = v
    return Case.model_validate(d)
