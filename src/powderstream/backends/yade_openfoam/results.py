# SPDX-License-Identifier: GPL-3.0-or-later
"""Map what the two programs wrote back into powderstream's result form.

Written into the output folder (neutral form, documented in docs/backends/yade-openfoam.md,
to be aligned with the native backend's ``summary.json`` when that format is fixed):

- ``summary.json``: backend and versions, time stepping, mass balance (integers, exact),
  per-plane crossing statistics, collision statistics, wall-time split;
- ``planes.npz``: ``crossings`` (n, 11) = particle, plane index, t [s], x y z [m], vx vy vz [m/s],
  d [m], collisions so far; ``planes`` (z [m]); ``collisions`` (m, 7) = t [s], x y z [m],
  relative normal speed [m/s], particle 1, particle 2; ``trace`` (k, 8) = t, particle, x y z,
  vx vy vz (when tracing is on).

Everything is read from the files as they are, so a run that died still yields the records
written up to its last periodic save (``"complete": false``).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

MASS_BOUNDARIES = ("x_min", "x_max", "y_min", "y_max", "z_min", "z_max")


def plane_statistics(crossings: np.ndarray, planes: np.ndarray) -> list[dict]:
    """Per plane: count, centroid (x, y) [m], D4sigma in x and y (4 standard deviations of the
    crossing positions, the second-moment beam diameter, DESIGN section 7) [m], mean axial speed
    [m/s]. Number-weighted (every particle counts once per crossing)."""
    out = []
    for j, z in enumerate(planes):
        c = crossings[crossings[:, 1] == j] if len(crossings) else np.zeros((0, 11))
        entry = {"z_m": float(z), "crossings": int(len(c))}
        if len(c) >= 2:
            xy = c[:, 3:5]
            entry["centroid_m"] = xy.mean(axis=0).tolist()
            entry["d4sigma_m"] = (4.0 * xy.std(axis=0)).tolist()
            entry["mean_axial_speed_m_s"] = float(c[:, 8].mean())
            entry["mean_diameter_m"] = float(c[:, 9].mean())
        out.append(entry)
    return out


def collect(output_dir: str | Path, case_dir: str | Path, *, meta: dict | None = None) -> dict:
    """Read ``case_dir``'s YADE and OpenFOAM records, write summary.json and planes.npz into
    ``output_dir``, return the summary."""
    out, d = Path(output_dir), Path(case_dir)
    yo = d / "yade_out"
    ysum = json.loads((yo / "summary.json").read_text()) if (yo / "summary.json").is_file() else {}
    rec = dict(np.load(yo / "records.npz")) if (yo / "records.npz").is_file() else {}
    tfile = d / "postProcessing" / "powderstreamFoam-timing.json"
    ftim = json.loads(tfile.read_text()) if tfile.is_file() else {}
    planes = np.asarray(rec.get("planes", np.zeros(0)), dtype=float)
    crossings = np.asarray(rec.get("crossings", np.zeros((0, 11))), dtype=float)
    collisions = np.asarray(rec.get("collisions", np.zeros((0, 7))), dtype=float)
    per_particle = np.asarray(rec.get("collisions_per_particle", np.zeros((0, 2))))

    removed = ysum.get("removed", {})
    injected = int(ysum.get("injected", 0))
    in_flight = int(ysum.get("in_flight", 0))
    left = {k: int(removed.get(k, 0)) for k in MASS_BOUNDARIES}
    deposited = {"substrate": int(removed.get("substrate", 0)),
                 "nozzle": int(removed.get("nozzle", 0))}
    accounted = in_flight + sum(left.values()) + sum(deposited.values())
    summary = {
        "backend": "yade-openfoam",
        "complete": bool(ysum.get("final", False)) and bool(ftim.get("terminated_cleanly", False)),
        "time": {
            "simulated_s": ysum.get("time_s"),
            "dem_iterations": ysum.get("iterations"),
            "dt_dem_s": ysum.get("dt_dem_s"),
            "exchange_interval": ysum.get("exchange_interval"),
            "cfd_steps": ftim.get("cfd_steps"),
        },
        "mass_balance": {
            "injected": injected, "in_flight": in_flight, "left": left, "deposited": deposited,
            "not_yet_inserted": int(ysum.get("events_not_yet_inserted", 0)),
            "balanced": injected == accounted,
        },
        "planes": plane_statistics(crossings, planes),
        "collisions": {
            "events": int(len(collisions)),
            "particles_with_collision": int((per_particle[:, 1] > 0).sum()) if len(per_particle) else 0,
            "fraction_with_collision": (float((per_particle[:, 1] > 0).mean())
                                        if len(per_particle) else 0.0),
            "mean_relative_normal_speed_m_s": (float(collisions[:, 4].mean())
                                               if len(collisions) else None),
        },
        "timing": {"yade": ysum.get("timing"), "yade_wall_s": ysum.get("wall_s"),
                   "yade_cpu_s": ysum.get("cpu_s"),
                   "openfoam": ftim},
    }
    if meta:
        summary.update(meta)
    out.mkdir(parents=True, exist_ok=True)
    np.savez(out / "planes.npz", crossings=crossings, planes=planes, collisions=collisions,
             trace=np.asarray(rec.get("trace", np.zeros((0, 8)))))
    (out / "summary.json").write_text(json.dumps(summary, indent=1, default=float))
    return summary
