# SPDX-License-Identifier: GPL-3.0-or-later
"""The DEM side's input: ``yade/config.json`` (+ insertion and body arrays) for
:mod:`powderstream.backends.yade_openfoam.yade_driver`, and the time-step arithmetic that keeps
YADE and OpenFOAM on the same number of exchanges.
"""

from __future__ import annotations

import json
import math
import shutil
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from ...errors import CaseError

DRIVER = Path(__file__).with_name("yade_driver.py")


def pwave_critical_step(radius_min: float, density: float, youngs_modulus: float) -> float:
    """YADE's PWaveTimeStep for spheres: min r sqrt(rho/E) [s] (DESIGN section 3)."""
    return radius_min * math.sqrt(density / youngs_modulus)


def linear_contact_time(r1: float, r2: float, density: float, youngs_modulus: float) -> float:
    """Duration of an elastic contact under the linear law [s]: half a period of the normal
    oscillator, t_c = pi sqrt(m*/k_n), m* = m1 m2/(m1+m2), k_n = 2 E r1 r2/(r1+r2) (YADE
    FrictPhys with equal E; independent of the impact speed)."""
    m1, m2 = (density * 4.0 / 3.0 * math.pi * r**3 for r in (r1, r2))
    k_n = 2.0 * youngs_modulus * r1 * r2 / (r1 + r2)
    return math.pi * math.sqrt(m1 * m2 / (m1 + m2) / k_n)


def dem_step(dt_cfd: float, dt_dem_max: float) -> tuple[float, int]:
    """(dt_DEM, substeps): the largest dt_DEM <= dt_dem_max with dt_CFD / dt_DEM an integer N,
    and floor(dt_CFD / dt_DEM) == N in floating point (YADE's exchange interval), so both sides
    make the same number of exchanges (reference doc, "Sub-cycling and stop")."""
    if not (dt_cfd > 0 and dt_dem_max > 0):
        raise CaseError("dt", (dt_cfd, dt_dem_max), "time steps must be > 0 [s]")
    n = max(1, math.ceil(dt_cfd / dt_dem_max - 1e-12))
    dt = dt_cfd / n
    while math.floor(dt_cfd / dt) != n:       # round-off: nudge down until the floor is n
        dt = np.nextafter(dt, 0.0)
    return float(dt), n


@dataclass
class YadeConfig:
    """Everything the driver reads (SI)."""

    dt_cfd: float
    substeps: int
    cfd_steps: int
    dt_dem: float
    material: dict                     # youngs_modulus, shear_stiffness_ratio, friction, density
    fluid_density: float
    gravity: list[float]
    domain: dict                       # {"min": [x, y, z], "max": [...]} [m]
    planes: list[float] = field(default_factory=list)
    initial: dict = field(default_factory=dict)    # position, velocity, radius, fraction lists
    insertion: str | None = None        # npz with time, position, velocity, radius, fraction, outlet
    body: dict | None = None            # nozzle_body.body_description(nozzle)
    collision_period: int = 1
    record_collisions: bool = True
    collisions: bool = True             # False: no particle contacts (coupling.mode two_way)
    trace: bool = False
    substrate_z: float | None = None
    output_dir: str = "yade_out"
    report_every_exchanges: int = 50
    snapshot_interval: float = 0.0      # [s] particle snapshots; 0 = none
    records_every_s: float = 30.0       # [s] wall time between periodic record saves
    boundary_names: list[str] | None = None   # removal boundaries, native naming

    def write(self, case_dir: str | Path) -> Path:
        d = Path(case_dir) / "yade"
        d.mkdir(parents=True, exist_ok=True)
        (d / "config.json").write_text(json.dumps(asdict(self), indent=1))
        shutil.copyfile(DRIVER, d / "yade_driver.py")
        shutil.copyfile(DRIVER.with_name("nozzle_body.py"), d / "nozzle_body.py")
        return d / "yade_driver.py"
