# SPDX-License-Identifier: GPL-3.0-or-later
"""``powderstream check``: what a case is, what its run will be, and whether it can run.

The report sits above every layer it reads (the case, the nozzle, the powder, the gas grid, the
engine and writer lists): it applies the set-up rules of the run through the same code
(:meth:`powderstream.simulation.Scene.check`), so it refuses exactly what ``run`` would refuse,
then prints the case tree, the coupling regime (:mod:`powderstream.regime`), the engine list and
the writers of the run, and a cost estimate.

The cost estimate is an order-of-magnitude guide for planning a run, not a prediction:

* particles in flight = number rate x mean flight time; the number rate is mdot / m_mean with
  m_mean the number-mean particle mass of the size distribution; the flight time is the path
  from the outlet to the end of the domain (z_max, or the substrate) along the jet axis,
  z_end / cos(alpha), at the mass-weighted mean outlet speed of the outlet BC (straight,
  constant-speed flight: drag and gravity change it by a few per cent over ~20 mm);
* DEM critical step dt_c = r_min sqrt(rho_p / E) (P-wave estimate, DESIGN section 3), chosen
  step = dem.timestep_fraction x dt_c; with multi-rate stepping free particles take
  dem.flight_step;
* CFD cells of the case's grid (:meth:`powderstream.cfd.Grid.from_case`), CFD step
  dt_f = min(courant dx_min / U_peak, max_timestep) with U_peak = PEAK_SPEED_RATIO x the largest
  mean outlet speed (carrier jets, shielding gas): the jets' peak at cell centres is about 1.5
  times their mean outlet speed (18.9 against 12.6 m/s in the default case,
  docs/backends/yade-openfoam.md), and the gas solver's Courant step follows the actual peak; in
  the coupled modes the step is whole DEM flight intervals, as the run takes it;
* the steady gas start: its time bound (three flow-through times of the box at the fastest
  outlet speed) on the grids of its grid sequencing (two thirds on the coarse grid at a step f
  times longer, one third on the case grid), at most ``cfd.steady_max_steps`` steps per grid;
* the wall time: WALL_PER_CELL_STEP x the gas cell-steps (coupled run and steady start) x
  2 / threads + WALL_OVERHEAD, calibrated on the main job measured on the project's 2-vCPU AMD
  EPYC machine with AVX2 and nothing else running (benchmarks/coupling/results/before_after.md,
  sitting 5, and main_job_under_load_avx2_2.md: 173.3 to 183.9 s for the default case, 10 ms
  four_way, 2 threads; sitting 4: 6.2 to 6.8 s for it in ballistic mode). Another CPU scales it
  by its speed; shared cores make it several times longer.
"""

from __future__ import annotations

import math
import os
from typing import Any

__all__ = ["cost_estimate", "cost_text", "summary_tree", "check", "check_text"]

#: peak / mean outlet speed of a jet on the gas grid [-] (module docstring)
PEAK_SPEED_RATIO = 1.5
#: [s] wall time per gas cell and step with 2 threads on the reference machine (module docstring):
#: (178.6 s mean of the three main-job runs - WALL_OVERHEAD) / the main job's estimated 1.315e9 cell-steps
WALL_PER_CELL_STEP = 1.31e-7
#: [s] what a run costs besides the gas (start-up, DEM, figures): the ballistic main job's 6.2-6.8 s
WALL_OVERHEAD = 6.5
#: the machine the wall-time estimate is calibrated on
REFERENCE_MACHINE = "the quiet 2-vCPU AMD EPYC (AVX2) of benchmarks/coupling/results/before_after.md"


def number_mean_mass(case) -> float:
    """Number-mean particle mass [kg] of the case's size distribution (the powder layer's)."""
    from .powder import SizeDistribution

    return float(SizeDistribution.from_case(case).number_mean_mass())


def grid_cells(case) -> tuple[int, int, int]:
    """(nx, ny, nz) of the CFD grid of the case (the CFD layer's grid builder)."""
    from .cfd import Grid

    g = Grid.from_case(case)
    return int(g.nx), int(g.ny), int(g.nz)


def cost_estimate(case, reg=None) -> dict[str, Any]:
    """The cost figures of ``powderstream check`` (SI; see the module docstring)."""
    from .regime import regime as _regime

    reg = reg if reg is not None else _regime(case)
    p, n = case.powder, case.nozzle
    m_mean = number_mean_mass(case)
    rate = p.mass_flow / m_mean  # [1/s]
    s = case.domain.substrate
    z_end = min(case.domain.z_max, s.standoff) if s.enabled else case.domain.z_max
    path = z_end / math.cos(n.jet_angle)  # [m]
    speeds = [f.outlet_speed for f in reg.fractions]
    u_p = (reg.mass_flow / (reg.particle_density * reg.alpha_slip)) / _outlet_area(case)
    flight_time = path / u_p
    in_flight = rate * flight_time
    r_min = p.size_distribution.support[0] / 2
    e = case.youngs_modulus_contact
    dt_crit = r_min * math.sqrt(p.material.density / e)
    dt_dem = case.dem.timestep_fraction * dt_crit
    end = case.run.end_time
    nx, ny, nz = grid_cells(case)
    u_max = max(reg.gas_outlet_speed, n.shielding_outlet_speed, max(speeds))
    u_peak = PEAK_SPEED_RATIO * u_max
    dt_stable = min(case.cfd.courant * case.domain.grid.spacing / u_peak, case.cfd.max_timestep)
    interval = max(math.floor(case.dem.flight_step / dt_dem), 1) * dt_dem  # the DEM flight interval [s]
    dt_cfd = math.floor(dt_stable / interval) * interval if dt_stable >= interval else dt_stable
    flight = min(case.dem.flight_step, dt_cfd)
    gas = _gas_on(case)
    steady = _steady_cell_steps(case, u_max, dt_stable, nx * ny * nz) if gas else 0
    cell_steps = (nx * ny * nz * math.ceil(end / dt_cfd) if gas else 0) + steady
    threads = case.run.threads or (os.cpu_count() or 1)
    wall = WALL_OVERHEAD + WALL_PER_CELL_STEP * cell_steps * 2.0 / threads
    return {
        "number_mean_particle_mass": m_mean,
        "particle_rate": rate,
        "flight_path": path,
        "mean_outlet_speed": u_p,
        "mean_flight_time": flight_time,
        "particles_in_flight": in_flight,
        "particles_injected": rate * end,
        "dem_critical_step": dt_crit,
        "dem_step": dt_dem,
        "dem_flight_step": flight if case.dem.multirate else None,
        "dem_steps": math.ceil(end / dt_dem),
        "dem_flight_steps": math.ceil(end / flight) if case.dem.multirate else None,
        "cfd_grid": [nx, ny, nz],
        "cfd_cells": nx * ny * nz,
        "cfd_max_speed": u_max,
        "cfd_peak_speed": u_peak,
        "cfd_step": dt_cfd,
        "cfd_steps": math.ceil(end / dt_cfd),
        "steady_start_cell_steps": steady,
        "gas_cell_steps": cell_steps,
        "wall_time_estimate": wall,
        "wall_time_threads": threads,
        "wall_time_reference": REFERENCE_MACHINE,
        "end_time": end,
        "units": {
            "number_mean_particle_mass": "kg", "particle_rate": "1/s", "flight_path": "m",
            "mean_outlet_speed": "m/s", "mean_flight_time": "s", "dem_critical_step": "s",
            "dem_step": "s", "dem_flight_step": "s", "cfd_max_speed": "m/s", "cfd_peak_speed": "m/s",
            "cfd_step": "s", "wall_time_estimate": "s", "end_time": "s",
        },
    }


def _gas_on(case) -> bool:
    from .coupling import MODES

    return bool(MODES[case.coupling.mode]["gas"])


def _steady_cell_steps(case, u_max: float, dt_stable: float, cells: int) -> int:
    """Cell-steps of the steady gas start (module docstring)."""
    from .cfd.nozzle_bc import STEADY_FLOW_THROUGHS
    from .cfd.steady import FINE_FLOW_THROUGHS, coarse_case, sequencing_factor

    if case.cfd.steady_max_steps == 0:
        return 0
    d = case.domain
    z_end = d.gas_z_end
    bound = STEADY_FLOW_THROUGHS * (z_end - d.z_min) / u_max  # [s] (nozzle_bc.steady_time_bound)
    n_max = case.cfd.steady_max_steps
    f = sequencing_factor(case)
    if f <= 1.0:
        return cells * min(math.ceil(bound / dt_stable), n_max)
    t_fine = bound * FINE_FLOW_THROUGHS / STEADY_FLOW_THROUGHS
    cx, cy, cz = grid_cells(coarse_case(case, f))
    dt_coarse = min(dt_stable * f, case.cfd.max_timestep)
    return (cx * cy * cz * min(math.ceil((bound - t_fine) / dt_coarse), n_max)
            + cells * min(math.ceil(t_fine / dt_stable), n_max))


def _outlet_area(case) -> float:
    from .regime import _gas_outlet

    return _gas_outlet(case)[0]


def _mm(x: float) -> str:
    return f"{x * 1e3:.4g} mm"


def summary_tree(case) -> str:
    """Short tree summary of the case (Oceananigans-style ``show``)."""
    n, g, p, d = case.nozzle, case.gas, case.powder, case.domain
    sd = p.size_distribution
    lo, hi = sd.support
    src = f" ({case.source_file})" if case.source_file is not None else " (built-in default)"
    if n.kind == "stl":
        from pathlib import Path

        noz = (f"stl {Path(n.body).name} ({n.body_unit}), {len(n.outlets)} outlets "
               f"({sum(o.role == 'carrier' for o in n.outlets)} carrier), H_f (carrier axes meet) = "
               f"{_mm(n.focus_distance)}")
    elif n.kind == "discrete":
        noz = (
            f"discrete, {n.jets} jets of {_mm(n.outlet_diameter)}, H_f = {_mm(n.focus_distance)}, "
            f"alpha = {math.degrees(n.jet_angle):.4g} deg, R_o = {_mm(n.ring_radius)}"
        )
    else:
        noz = (
            f"annular, gap {_mm(n.annular_gap)}, H_f = {_mm(n.focus_distance)}, "
            f"alpha = {math.degrees(n.jet_angle):.4g} deg, R_o = {_mm(n.ring_radius)}"
        )
    shield = f"shielding {n.shielding_gas_flow * 6e4:.4g} L/min through {_mm(n.shielding_diameter)}" if n.shielding_gas_flow > 0 else "no shielding gas"
    if n.kind == "stl" and n.shielding_gas_flow > 0:
        shield = f"shielding {n.shielding_gas_flow * 6e4:.4g} L/min"
    dist = (
        f"table ({sd.basis} basis) {lo * 1e6:g}-{hi * 1e6:g} µm, {len(sd.fractions)} fractions"
        if sd.kind == "table"
        else f"lognormal ({sd.basis} basis) d10/d50/d90 = {sd.d10 * 1e6:g}/{sd.d50 * 1e6:g}/{sd.d90 * 1e6:g} µm, {lo * 1e6:g}-{hi * 1e6:g} µm"
    )
    bc = p.outlet_bc
    bcs = f"outlet BC {len(bc.fractions)} fractions ({'file ' + bc.source if bc.source else 'inline'})"
    gv = case.head.gravity_vector
    grav = "microgravity (g = 0)" if case.head.gravity == 0 else f"{case.head.gravity:g} m/s^2 along ({gv[0] / case.head.gravity:.3g}, {gv[1] / case.head.gravity:.3g}, {gv[2] / case.head.gravity:.3g})"
    e_note = f", reduced E = {case.dem.reduced_youngs_modulus / 1e9:g} GPa (WARNING: softer than the material)" if case.dem.reduced_youngs_modulus is not None else ""
    grid = d.grid
    grading = f"uniform {_mm(grid.spacing)}" if grid.grading == "uniform" else f"graded {_mm(grid.spacing)} .. {_mm(grid.coarse_spacing)} (growth {grid.growth:g})"
    sub = "no substrate"
    if d.substrate.enabled:
        tilt = f", inclined {math.degrees(d.substrate.tilt):.4g} deg about y" if d.substrate.tilt else ""
        sub = f"substrate at {_mm(d.substrate.standoff)}{tilt} ({d.substrate.particles})"
    rows = [
        ("nozzle", noz + " (generic, not the COAX12 V5)" if _is_default_nozzle(case) else noz),
        ("gas", f"{g.name}, rho = {g.density:g} kg/m^3, mu = {g.viscosity:g} Pa s at {g.temperature:g} K, {g.pressure:g} Pa; carrier {n.carrier_gas_flow * 6e4:.4g} L/min, {shield}"),
        ("powder", f"{p.material.name}, {p.mass_flow * 6e4:.4g} g/min, rho = {p.material.density:g} kg/m^3, E = {p.material.youngs_modulus / 1e9:g} GPa; {dist}; {bcs}"),
        ("domain", f"|x|,|y| <= {_mm(d.half_width)}, z = {_mm(d.z_min)} .. {_mm(d.z_max)}, grid {grading}, {sub}"),
        ("head", grav if case.head.gravity == 0 else f"gravity {grav}"),
        ("dem", f"{case.dem.contact_law}, step = {case.dem.timestep_fraction:g} x critical" + (f", multi-rate (flight step <= {case.dem.flight_step * 1e6:g} µs)" if case.dem.multirate else "") + e_note),
        ("cfd", f"Courant {case.cfd.courant:g}, step <= {case.cfd.max_timestep:g} s, PISO {case.cfd.piso_correctors} correctors"),
        ("coupling", f"{case.coupling.mode}, drag {case.coupling.drag}, deposit {case.coupling.deposit}"),
        ("run", f"{case.run.end_time * 1e3:g} ms on {case.run.backend}, {f'threads {case.run.threads}' if case.run.threads else 'a thread per free core'}, seed {case.seed}"),
    ]
    if case.laser.enabled:
        lz = case.laser
        rows.insert(len(rows) - 1, ("laser", f"{lz.power:g} W {lz.profile}, {lz.wavelength * 1e9:g} nm, diameter "
                                    f"{_mm(lz.diameter)}, {lz.material.preset} absorptivity {lz.material.absorptivity:g}"))
    lines = ["Case" + src]
    for i, (k, v) in enumerate(rows):
        lines.append(("└── " if i == len(rows) - 1 else "├── ") + f"{k}: {v}")
    return "\n".join(lines)


def _is_default_nozzle(case) -> bool:
    from .case.model import NozzleSpec

    return case.nozzle == NozzleSpec()


def cost_text(c: dict[str, Any]) -> str:
    """The cost estimate as printed by ``powderstream check``."""
    lines = [
        "Cost estimate (order of magnitude; see powderstream.preflight)",
        f"  particles: {c['particle_rate']:.4g} /s (number-mean mass {c['number_mean_particle_mass']:.3g} kg), "
        f"{c['particles_injected']:.4g} injected in {c['end_time'] * 1e3:g} ms",
        f"  in flight: {c['particles_in_flight']:.4g} (path {c['flight_path'] * 1e3:.3g} mm at "
        f"{c['mean_outlet_speed']:.3g} m/s: {c['mean_flight_time'] * 1e3:.3g} ms)",
        f"  DEM step: critical r_min sqrt(rho/E) = {c['dem_critical_step']:.3g} s, chosen {c['dem_step']:.3g} s "
        f"-> {c['dem_steps']:,} steps",
    ]
    if c["dem_flight_step"] is not None:
        lines.append(f"  DEM flight step (multi-rate): {c['dem_flight_step']:.3g} s -> {c['dem_flight_steps']:,} steps")
    nx, ny, nz = c["cfd_grid"]
    lines += [
        f"  CFD grid: {nx} x {ny} x {nz} = {c['cfd_cells']:,} cells",
        f"  CFD step: {c['cfd_step']:.3g} s (mean outlet speed {c['cfd_max_speed']:.3g} m/s, jet peak "
        f"~{c['cfd_peak_speed']:.3g} m/s) -> {c['cfd_steps']:,} steps",
    ]
    if c["steady_start_cell_steps"]:
        lines.append(f"  steady gas start: {c['steady_start_cell_steps']:.3g} cell-steps")
    w = c["wall_time_estimate"]
    n = c["wall_time_threads"]
    when = f"{w / 60:.2g} min" if w >= 90 else f"{w:.2g} s"
    lines.append(f"  wall time: about {when} with {n} thread{'s' if n != 1 else ''} on {c['wall_time_reference']}; "
                 f"slower or shared cores take longer")
    return "\n".join(lines)


def check(case, *, slip_range: tuple[float, float] = (5.0, 20.0)) -> dict[str, Any]:
    """What ``powderstream check --json`` prints: the case (SI), the regime, the engines, the
    writers and the cost. Applies every set-up rule of the run first (a :class:`CaseError`)."""
    from .regime import regime as _regime
    from .simulation import Scene, build_engines
    from .simulation.provenance import simd_summary
    from .writers import build_writers

    nozzle = Scene.check(case)
    reg = _regime(case, slip_range=slip_range)
    extra = {"nozzle": nozzle.to_dict()} if case.nozzle.kind == "stl" else {}
    return {
        "source": str(case.source_file) if case.source_file is not None else None,
        "case": case.model_dump(mode="json"),
        **extra,
        "regime": reg.to_dict(),
        "engines": [e.describe() for e in build_engines(case)],
        "writers": [w.describe() for w in build_writers(case)],
        "cost": cost_estimate(case, reg),
        **({"laser_time_scales": _laser_scales(case)} if case.laser.enabled else {}),
        "simd": simd_summary(),
    }


def _laser_scales(case) -> list[dict[str, float]]:
    from .laser.timescales import time_scales

    return time_scales(case)


def check_text(case, *, slip_range: tuple[float, float] = (5.0, 20.0)) -> str:
    """What ``powderstream check`` prints (after the same rules as :func:`check`)."""
    from .regime import regime as _regime
    from .simulation import Scene, build_engines, engine_table
    from .simulation.provenance import simd_text
    from .writers import build_writers, writer_table

    nozzle = Scene.check(case)
    reg = _regime(case, slip_range=slip_range)
    simd = simd_text()
    body = [stl_report(nozzle)] if case.nozzle.kind == "stl" else []
    parts = [summary_tree(case), *body, str(reg), engine_table(build_engines(case)),
             writer_table(build_writers(case)), cost_text(cost_estimate(case, reg))]
    if case.laser.enabled:
        from .laser.timescales import time_scales_text

        parts.append(time_scales_text(case))
    parts.append(simd)
    return "\n\n".join(parts)


def stl_report(nozzle) -> str:
    """A mesh body as ``powderstream check`` prints it: the body, each outlet, what a repair did
    and, with ``nozzle.detect``, the bores found along the declared axes."""
    lines = [repr(nozzle)]
    if nozzle.repair_report:
        r = nozzle.repair_report
        lines.append(f"repair: boundary edges {r['boundary_edges_before']} -> {r['boundary_edges_after']}")
    for d in nozzle.detected or []:
        if not d["measured"]:
            lines.append(f"detect {d['name']}: not measured ({d['reason']})")
            continue
        c = ", ".join(f"{v * 1e3:.4g}" for v in d["found_centre_m"])
        lines.append(f"detect {d['name']}: bore {d['found_diameter_m'] * 1e3:.4g} mm (declared "
                     f"{d['declared_diameter_m'] * 1e3:.4g} mm), opening at ({c}) mm, "
                     f"{d['shift_along_axis_m'] * 1e3:+.4g} mm along the axis from the declared centre")
    return "\n".join(lines)
