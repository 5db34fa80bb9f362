# SPDX-License-Identifier: GPL-3.0-or-later
"""Map what YADE and OpenFOAM wrote back into the native backend's result files.

The output folder of a yade-openfoam run holds the same files as a native coupled run
(:mod:`powderstream.writers`), built with the same functions:

- ``summary.json``: the native schema (groups ``mode``, ``status``, ``coupling``,
  ``mass_balance``, ``collisions``, ``gas``, ``dem``, ``run``, ``files``, ``stream_window``,
  ``stream`` from :func:`powderstream.post.add_stream_results`), written with
  :func:`powderstream.outputs.summary.write_summary`; plus ``backend = "yade-openfoam"`` and a
  ``yade_openfoam`` group (versions, launch command, translation, mesh, raw timings of both
  programs). Figures the backend does not record have ``null`` values and a reason in
  ``not_recorded`` (the Re_p percentiles and the impulse sums are computed inside
  powderstreamFoam and not written);
- ``crossings.h5``: :class:`powderstream.outputs.planes.PlaneCrossings`;
- ``collisions.npz`` (``pp_*``, ``pw_*``, ``wall_names``) and ``removals.npz``
  (``boundary_names``, ``time``, ``boundary``, ``id``, ``position``, ``velocity``, ``radius``,
  ``collisions``), the native layout;
- ``particles/particles_NNNNN.vtp`` + ``particles.pvd`` from YADE's snapshots;
- ``gas/gas_NNNNN.vtr`` + ``gas.pvd``: OpenFOAM's written fields (U, kinematic p, the
  particles' body force per unit mass) sampled onto the native backend's rectilinear grid
  (:meth:`powderstream.cfd.grid.Grid.from_case`) by trilinear interpolation between the cell
  centres of the OpenFOAM block mesh (nozzle cells filled from their nearest fluid cell first),
  so both backends' .vtr files have the same cells and the same ``solid`` mask.

Differences of content that follow from the models (docs/backends/yade-openfoam.md): the nozzle
body removes particles in YADE (removal boundary ``body``) where the native DEM reflects them
(``particle_wall_events``); YADE advances every particle at the global contact step
(``dem.flight_step`` = ``dem.contact_step``).

Everything is read from the files as they are, so a run that died still yields what the ranks
wrote up to its last periodic save (``status = "failed"``).
"""

from __future__ import annotations

import json
import logging
import math
from pathlib import Path

import numpy as np

log = logging.getLogger("powderstream.backends.yade_openfoam")

NOT_RECORDED = ("computed inside powderstreamFoam's exchange and not written by this backend "
                "(Re_p percentiles, drag/reaction impulse sums)")


# ------------------------------------------------------------------------------ records
def _load_records(case_dir: Path) -> tuple[dict, dict, dict]:
    yo = case_dir / "yade_out"
    ysum = json.loads((yo / "summary.json").read_text()) if (yo / "summary.json").is_file() else {}
    rec = dict(np.load(yo / "records.npz")) if (yo / "records.npz").is_file() else {}
    tfile = case_dir / "postProcessing" / "powderstreamFoam-timing.json"
    ftim = json.loads(tfile.read_text()) if tfile.is_file() else {}
    return ysum, rec, ftim


def _rows(rec: dict, key: str, width: int) -> np.ndarray:
    return np.asarray(rec.get(key, np.zeros((0, width))), dtype=float).reshape(-1, width)


def plane_crossings(rec: dict, planes: np.ndarray, fraction_of_id: np.ndarray, t_end: float,
                    density: float, mode: str):
    """YADE's crossing rows (particle, plane, t, x, y, z, vx, vy, vz, d, collisions so far) as
    the native :class:`~powderstream.outputs.planes.PlaneCrossings`."""
    from ...outputs.planes import PlaneCrossings

    c = _rows(rec, "crossings", 11)
    pid = c[:, 0].astype(np.int64)
    frac = fraction_of_id[pid] if len(pid) else pid
    return PlaneCrossings.from_arrays(
        planes, meta={"t_start": 0.0, "t_end": float(t_end), "particle_density": float(density),
                      "mode": mode, "backend": "yade-openfoam"},
        plane=c[:, 1].astype(np.int32), x=c[:, 3], y=c[:, 4], vx=c[:, 6], vy=c[:, 7], vz=c[:, 8],
        diameter=c[:, 9], time=c[:, 2], particle_id=pid, fraction=np.asarray(frac, np.int32),
        collided=c[:, 10] > 0)


# ------------------------------------------------------------------------------ gas fields
def _time_dirs(case_dir: Path) -> list[tuple[float, str]]:
    """Written OpenFOAM times (serial case folder, or processor0 of a decomposed one)."""
    base = case_dir / "processor0" if (case_dir / "processor0").is_dir() else case_dir
    out = []
    for p in base.iterdir():
        try:
            t = float(p.name)
        except ValueError:
            continue
        if p.is_dir() and (p / "U").is_file():
            out.append((t, p.name))
    return sorted(out)


def _internal(path: Path, n: int, comps: int) -> np.ndarray:
    from foamlib import FoamFieldFile

    v = np.asarray(FoamFieldFile(path).internal_field, dtype=float)
    if v.ndim == 0 or (comps == 3 and v.ndim == 1 and v.size == 3 and n != 1):
        v = np.broadcast_to(v, (n, comps) if comps == 3 else (n,))   # written as uniform
    return np.asarray(v).reshape(n, comps) if comps == 3 else np.asarray(v).reshape(n)


def read_fields(case_dir: Path, time_name: str, n_cells: int) -> dict[str, np.ndarray]:
    """U [m/s], p [m^2/s^2], particleForce [m/s^2] of one written time, in the (undecomposed)
    subset mesh's cell order; decomposed cases are gathered with cellProcAddressing."""
    from foamlib import FoamFile

    names = (("U", 3), ("p", 1), ("particleForce", 3))
    procs = sorted(case_dir.glob("processor[0-9]*"), key=lambda p: int(p.name[9:]))
    if not procs:
        return {k: _internal(case_dir / time_name / k, n_cells, c) for k, c in names
                if (case_dir / time_name / k).is_file()}
    out = {k: np.zeros((n_cells, c) if c == 3 else n_cells) for k, c in names}
    have = set()
    for pd in procs:
        addr = np.asarray(FoamFile(pd / "constant" / "polyMesh" / "cellProcAddressing")[None],
                          dtype=np.int64)
        for k, c in names:
            f = pd / time_name / k
            if f.is_file():
                out[k][addr] = _internal(f, len(addr), c)
                have.add(k)
    return {k: v for k, v in out.items() if k in have}


class GasSampler:
    """OpenFOAM block-mesh cell values -> the native grid's cell centres (module docstring)."""

    def __init__(self, case, case_dir: Path):
        from scipy import ndimage

        from ...cfd.grid import Grid
        from ...cfd.nozzle_bc import nozzle_masks
        from ...nozzle import Nozzle
        from .translation import grid_nodes

        x, y, z = grid_nodes(case)
        self.centres = [0.5 * (a[1:] + a[:-1]) for a in (z, y, x)]      # block, (z, y, x)
        self.shape = tuple(len(c) for c in self.centres)
        fluid_file = case_dir / "fluid_cells.npy"
        self.fluid = (np.load(fluid_file) if fluid_file.is_file()
                      else np.arange(int(np.prod(self.shape)), dtype=np.int64))
        solid = np.ones(int(np.prod(self.shape)), dtype=bool)
        solid[self.fluid] = False
        # nearest fluid cell of every block cell (identity on fluid cells)
        _, idx = ndimage.distance_transform_edt(solid.reshape(self.shape), return_indices=True)
        self.nearest = np.ravel_multi_index(tuple(idx), self.shape).ravel()
        self.grid = Grid.from_case(case)
        self.solid, _ = nozzle_masks(self.grid, Nozzle.from_case(case))
        pts = self.grid.cell_centre_points().reshape(-1, 3)[:, ::-1]     # (z, y, x)
        for a in range(3):   # beyond the outermost centres: constant (no extrapolation)
            pts[:, a] = np.clip(pts[:, a], self.centres[a][0], self.centres[a][-1])
        self.points = pts

    def sample(self, values: np.ndarray) -> np.ndarray:
        """Cell values in the subset mesh's order ((n,) or (n, 3)) -> native (nz, ny, nx[, 3])."""
        from scipy.interpolate import RegularGridInterpolator

        comps = values.shape[1:] if values.ndim > 1 else ()
        block = np.zeros((int(np.prod(self.shape)),) + comps)
        block[self.fluid] = values
        block = block[self.nearest].reshape(self.shape + comps)
        f = RegularGridInterpolator(tuple(self.centres), block, method="linear")
        return f(self.points).reshape((self.grid.nz, self.grid.ny, self.grid.nx) + comps)


def write_gas_series(case, case_dir: Path, out: Path, n_cells: int, t_offset: float) -> list:
    """gas/gas_NNNNN.vtr for every written OpenFOAM time after the coupled start; returns
    [(time [s] of the coupled run, file)]."""
    from ...outputs import vtk

    times = [(t - t_offset, name) for t, name in _time_dirs(case_dir) if t - t_offset > 1e-12]
    if not times:
        return []
    sampler = GasSampler(case, case_dir)
    g = sampler.grid
    (out / "gas").mkdir(exist_ok=True)
    series = []
    for k, (t, name) in enumerate(times):
        f = read_fields(case_dir, name, n_cells)
        cell = {"velocity": sampler.sample(f["U"]), "p": sampler.sample(f["p"])}
        if "particleForce" in f:
            cell["body_force"] = sampler.sample(f["particleForce"])
        cell["solid"] = sampler.solid.astype(np.uint8)
        fname = f"gas_{k:05d}.vtr"
        vtk.write_vtr(out / "gas" / fname, g.x_faces, g.y_faces, g.z_faces, cell_data=cell)
        series.append((t, f"gas/{fname}"))
    return series


def write_particle_series(case_dir: Path, out: Path, snapshots: list) -> list:
    """particles/particles_NNNNN.vtp from YADE's snapshot npz files; [(time [s], file)]."""
    from ...outputs import vtk

    series = []
    if not snapshots:
        return series
    (out / "particles").mkdir(exist_ok=True)
    for k, (t, name) in enumerate(snapshots):
        src = case_dir / "yade_out" / name
        if not src.is_file():
            continue
        with np.load(src) as z:
            data = {"velocity": z["velocity"], "diameter": z["diameter"], "id": z["id"],
                    "collisions": z["collisions"]}
            fname = f"particles_{k:05d}.vtp"
            vtk.write_vtp(out / "particles" / fname, z["position"], point_data=data)
        series.append((float(t), f"particles/{fname}"))
    return series


# ------------------------------------------------------------------------------ timing
def time_split(ysum: dict, ftim: dict) -> tuple[dict, dict]:
    """(wall split [s], cpu split [s]) in the native keys dem / cfd / coupling / output.

    YADE and OpenFOAM are two processes that run at the same time (YADE's DEM sub-steps of an
    exchange interval overlap OpenFOAM's PISO step), so the parts do not add up to the wall
    time; ``waiting_for_cfd`` is what YADE spent inside FoamCoupling beyond the fluid side's
    exchange work (the CFD step being the longer of the two)."""
    eng = (ysum.get("timing") or {}).get("engines", {})
    fc = float(eng.get("FoamCoupling", 0.0))
    runners = sum(float(v) for k, v in eng.items() if k.startswith("PyRunner"))
    dem = sum(float(v) for k, v in eng.items() if k != "FoamCoupling" and not k.startswith("PyRunner"))
    ex = sum(float(ftim.get(k) or 0.0) for k in ("exchange_locate_s", "exchange_owners_s",
                                                 "exchange_deltat_s", "exchange_receive_s"))
    wall = {"dem": dem, "cfd": float(ftim.get("cfd_s") or 0.0), "coupling": ex,
            "output": runners + float(ftim.get("write_s") or 0.0),
            "waiting_for_cfd": max(0.0, fc - ex)}
    # CPU: only process totals exist (YADE's whole process, OpenFOAM's rank 0): "dem" is
    # YADE's, "cfd" OpenFOAM rank 0's; their exchange and output shares are inside them
    cpu = {"dem": ysum.get("cpu_s"), "cfd": ftim.get("cpu_s_rank0"), "coupling": None,
           "output": None}
    return wall, cpu


# ------------------------------------------------------------------------------ collect
def collect(output_dir: str | Path, case_dir: str | Path, case=None, *, meta: dict | None = None,
            message: str | None = None) -> dict:
    """Read ``case_dir``'s YADE and OpenFOAM records and write the native result files into
    ``output_dir`` (module docstring); return the summary as written. Without ``case`` (old
    callers) only the neutral ``yade_openfoam`` group and the mass balance are written."""
    from ...outputs.summary import collision_statistics, quantity, write_summary

    out, d = Path(output_dir), Path(case_dir)
    out.mkdir(parents=True, exist_ok=True)
    meta = dict(meta or {})
    ysum, rec, ftim = _load_records(d)
    complete = bool(ysum.get("final", False)) and bool(ftim.get("terminated_cleanly", False))
    t_end = float(ysum.get("time_s") or 0.0)
    names = [str(v) for v in rec.get("boundary_names", [])] or \
        ["x-", "x+", "y-", "y+", "z-", "z+", "body"]
    removed_counts = {n: 0 for n in names}
    rm = _rows(rec, "removals", 11)
    for b in rm[:, 1].astype(int):
        removed_counts[names[b]] += 1
    injected = int(ysum.get("injected", 0))
    in_flight = int(ysum.get("in_flight", 0))
    frac_of_id = np.asarray(rec.get("fraction_of_id", np.zeros(0)), dtype=np.int64)
    coll = _rows(rec, "collisions", 7)
    per_particle = np.asarray(rec.get("collisions_per_particle", np.zeros((0, 2))),
                              dtype=np.int64).reshape(-1, 2)
    mode = case.coupling.mode if case is not None else meta.get("mode", "four_way")

    # plane data, collisions, removals: the native layout
    np.savez(out / "collisions.npz", pp_time=coll[:, 0], pp_position=coll[:, 1:4],
             pp_normal_speed=coll[:, 4], pp_id1=coll[:, 5].astype(np.int64),
             pp_id2=coll[:, 6].astype(np.int64), pw_time=np.zeros(0), pw_position=np.zeros((0, 3)),
             pw_normal_speed=np.zeros(0), pw_id=np.zeros(0, np.int64), pw_wall=np.zeros(0, np.int64),
             wall_names=np.array(names[6:]))
    np.savez(out / "removals.npz", boundary_names=np.array(names), time=rm[:, 0],
             boundary=rm[:, 1].astype(np.int64), id=rm[:, 2].astype(np.int64), position=rm[:, 3:6],
             velocity=rm[:, 6:9], radius=rm[:, 9], collisions=rm[:, 10].astype(np.int64))
    trace = rec.get("trace")
    if trace is not None and len(trace):
        np.save(out / "trace.npy", trace)

    wall_split, cpu_split = time_split(ysum, ftim)
    yof = {"complete": complete, "versions": meta.pop("versions", None),
           "command": meta.pop("command", None), "fluid_ranks": meta.pop("fluid_ranks", None),
           "dem_threads": meta.pop("dem_threads", None),
           "translation": meta.pop("translation", None), "mesh": meta.pop("mesh", None),
           "gas_start": meta.get("gas_start"),
           "time": {"simulated_s": ysum.get("time_s"), "dem_iterations": ysum.get("iterations"),
                    "dt_dem_s": ysum.get("dt_dem_s"), "exchange_interval": ysum.get("exchange_interval"),
                    "cfd_steps": ftim.get("cfd_steps")},
           "timing": {"yade": ysum.get("timing"), "yade_wall_s": ysum.get("wall_s"),
                      "yade_cpu_s": ysum.get("cpu_s"), "openfoam": ftim,
                      "launcher_wall_s": meta.get("wall_s")},
           "not_recorded": NOT_RECORDED}
    mb = {"injected": injected, "in_flight": in_flight, "removed": removed_counts,
          "not_yet_inserted": int(ysum.get("events_not_yet_inserted", 0)),
          "dropped_by_injector": int((yof["translation"] or {}).get("insertion_dropped", 0)),
          "exact": injected == in_flight + sum(removed_counts.values())}
    summary: dict = {"backend": "yade-openfoam", "mode": mode,
                     "status": "completed" if complete else "failed",
                     "message": message if not complete else None}
    if case is None:
        summary.update(mass_balance=mb, yade_openfoam=yof)
        write_summary(out / "summary.json", summary)
        return json.loads((out / "summary.json").read_text())

    rho = float(case.powder.material.density)
    planes = np.asarray(case.plane_positions, dtype=float)
    pc = plane_crossings(rec, planes, frac_of_id, t_end, rho, mode)
    pc.save(out / "crossings.h5")
    mb["removed_mass"] = {n: quantity(float(rho * 4 / 3 * math.pi * (rm[rm[:, 1] == b, 9] ** 3).sum()), "mg")
                          for b, n in enumerate(names)}

    # collisions per particle over every inserted particle
    ncoll = np.zeros(len(frac_of_id), np.int64)
    inserted = np.zeros(len(frac_of_id), bool)
    if len(per_particle):
        ncoll[per_particle[:, 0]] = per_particle[:, 1]
        inserted[per_particle[:, 0]] = True
    coll_stats = collision_statistics(case.powder.outlet_bc.fractions, frac_of_id, ncoll, inserted)

    # ParaView series
    snapshots = ysum.get("snapshots") or []
    particles = write_particle_series(d, out, snapshots)
    t_offset = float((meta.get("gas_start") or {}).get("time_s") or 0.0)
    n_cells = int((yof["mesh"] or {}).get("cells") or ftim.get("cells_total") or 0)
    gas: list = []
    try:
        if n_cells:
            gas = write_gas_series(case, d, out, n_cells, t_offset)
    except Exception as exc:  # noqa: BLE001 - a field file must never cost the run's results
        log.warning("gas fields not mapped onto the native grid: %s", exc)
        yof["gas_mapping_error"] = str(exc)
    from ...outputs import vtk

    for series, name in ((particles, "particles.pvd"), (gas, "gas.pvd")):
        if series:
            vtk.write_pvd(out / name, series)

    wall = float(meta.get("wall_s") or ysum.get("wall_s") or 0.0)
    sim_ms = t_end * 1e3
    gs = meta.get("gas_start")
    setup = meta.get("setup_time") or {}
    dt_dem = float(ysum.get("dt_dem_s") or 0.0)
    summary.update({
        "end_time": quantity(t_end, "ms"),
        "coupling": {"drag": case.coupling.drag, "deposit": case.coupling.deposit,
                     "exchange": "explicit: YADE FoamCoupling, the force of each exchange held "
                                 "over the CFD step",
                     "re_p_percentiles": {f"p{p}": quantity(None, "1") for p in (5, 25, 50, 75, 95, 99)},
                     "re_p_max": quantity(None, "1"),
                     "particle_exchanges": int(ftim.get("particles_exchanged_total") or 0),
                     "momentum": {"drag_impulse_on_particles": quantity(None, "N*s"),
                                  "reaction_impulse_on_gas": quantity(None, "N*s"),
                                  "not_placed_in_fluid": quantity(None, "N*s"),
                                  "relative_residual": quantity(None, "1")}},
        "mass_balance": mb,
        "collisions": {"particle_particle_events": int(len(coll)), "particle_wall_events": 0,
                       **coll_stats},
        # no residual criterion on this backend: a fixed settling time (or none)
        "gas": {"steady_start": ({"source": "settled without powder", "steps": gs.get("steps"),
                                  "converged": None, "change": None,
                                  "reason": "fixed flow-through time", "gas_time": gs.get("time_s")}
                                 if gs else {"source": "from rest", "steps": 0, "converged": None,
                                             "change": None, "reason": "cfd.steady_max_steps = 0",
                                             "gas_time": 0.0}),
                "cells": n_cells},
        "dem": {"contact_law": case.dem.contact_law, "contact_step": quantity(dt_dem, "s"),
                "flight_step": quantity(dt_dem, "s"), "multirate": False,
                "steps": int(ysum.get("iterations") or 0), "inserted": injected,
                "removed": int(sum(removed_counts.values())),
                "contacts_pp": int(len(coll)), "contacts_pw": 0},
        "run": {"threads": yof["dem_threads"] or 1, "steps": int(ftim.get("cfd_steps") or 0),
                "wall_time": quantity(wall, "s"),
                "wall_time_split": {k: quantity(v, "s") for k, v in wall_split.items()},
                "cpu_time_split": {k: quantity(v, "s") for k, v in cpu_split.items()},
                # native keys: dem = YADE input, cfd_build = OpenFOAM mesh, gas_steady = gas start
                "setup_time": {"dem": quantity(setup.get("translation"), "s"),
                               "cfd_build": quantity(setup.get("mesh"), "s"),
                               "gas_steady": quantity((gs or {}).get("wall_s", 0.0), "s")},
                # the native engines' timers: YADE's engines (injection inside them), the
                # exchange, OpenFOAM's steps (the reaction inside them), the writers; per-engine
                # CPU time is not measured on this backend (only the process totals above)
                "engine_wall_time": {k: quantity(v, "s") for k, v in (
                    ("injection", None), ("exchange", wall_split["coupling"]), ("dem", wall_split["dem"]),
                    ("reaction", None), ("gas", wall_split["cfd"]), ("writers", wall_split["output"]),
                    ("checkpoints", None))},
                "engine_cpu_time": {k: quantity(None, "s") for k in (
                    "injection", "exchange", "dem", "reaction", "gas", "writers", "checkpoints")},
                "wall_s_per_simulated_ms": (wall / sim_ms) if sim_ms > 0 else None,
                "simd_path": None,  # YADE and OpenFOAM run; the package's compiled core does not
                # YADE's OpenMP threads, fixed for the run (OpenFOAM's ranks: yade_openfoam block)
                "threads_policy": "fixed",
                "thread_wall_time": {"threads": [yof["dem_threads"] or 1], "wall_time": quantity([wall], "s")},
                "checkpoints_written": 0},
        "files": {"crossings": "crossings.h5", "collisions": "collisions.npz",
                  "removals": "removals.npz", "log": "yade-openfoam/log.run",
                  "particles": [f for _, f in particles], "gas": [f for _, f in gas],
                  **{k: f for k, f in (("case", "case.toml"), ("provenance", "run.json")) if (out / f).is_file()}},
    })
    summary["yade_openfoam"] = yof
    from ...post import add_stream_results

    if t_end > 0:
        add_stream_results(summary, out, pc, case, t_end, log=log)
    write_summary(out / "summary.json", summary)
    return json.loads((out / "summary.json").read_text())
