# SPDX-License-Identifier: GPL-3.0-or-later
"""Cross-check and benchmark of the yade-openfoam backend (issue 7), one sitting, same machine.

1. Single sphere relaxing in uniform flow (Stokes and Schiller-Naumann), on 1 and 2 fluid
   ranks: error against the analytic law / the explicit-exchange recursion. The native backend's
   coupled single-particle driver is called through the hook ``native_single_sphere`` when it
   exists (else the record says so).
2. A small jet (the default nozzle and powder on a coarse graded grid) for ``--jet-time``: wall
   time per simulated millisecond, the DEM / CFD / exchange split, 1 vs 2 fluid ranks, plane and
   mass-balance figures; the native backend on the same case in the same sitting when its
   coupled driver runs (ratio native / yade-openfoam).

Writes ``results/crosscheck_yade_openfoam.json`` and ``.md`` next to this script.
Run:  PYTHONPATH=src .venv/bin/python benchmarks/backends/crosscheck_yade_openfoam.py
      [--jet-time 1e-3] [--skip-jet] [--skip-native]
"""

from __future__ import annotations

import argparse
import json
import platform
import shutil
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

warnings.filterwarnings("ignore", module="foamlib")
HERE = Path(__file__).resolve().parent


def small_jet_case(end_time: float):
    from powderstream.case import Case

    return Case.model_validate({
        "run": {"end_time": end_time},
        # Gas from rest on both backends (no steady start), so both simulate the same thing.
        "cfd": {"steady_max_steps": 0},
        "domain": {"z_max": "14 mm", "substrate": {"enabled": False, "standoff": "14 mm"},
                   # 0.3 mm: the native backend needs >= 4 of its cells across a 1.5 mm outlet
                   "grid": {"spacing": "0.3 mm", "grading": "graded",
                            "coarse_spacing": "1 mm", "growth": 1.2}},
        "outputs": {"planes": ["2 mm", "4 mm", "6 mm", "8 mm", "10 mm", "12 mm"]},
    })


def native_single_sphere(setup) -> dict:
    """Hook for the native backend's coupled single-particle run (simulation/coupling issue).
    Returns {"trace": (n, 2) t, u_x} or raises with the reason it cannot run yet."""
    from powderstream.simulation import coupled  # noqa: F401  (raises if absent)

    raise NotImplementedError("no public single-particle entry point in powderstream.simulation "
                              "yet; connect it here")


def sphere_block(stack, base: Path) -> dict:
    from powderstream.backends.yade_openfoam.verification import SphereSetup, run_sphere

    out = {}
    for law in ("stokes", "schiller_naumann"):
        setup = SphereSetup(drag_law=law)
        for k in (1, 2):
            t0 = time.perf_counter()
            r = run_sphere(stack, setup, base / f"sphere-{law}-{k}", k)
            tr = r["trace"]
            t, u = tr[:, 0], tr[:, 5]
            entry = {
                "fluid_ranks": k, "tau_p_s": setup.tau, "dt_cfd_s": setup.dt_cfd,
                "steps": setup.steps, "wall_s": r["wall_s"],
                "total_s": time.perf_counter() - t0,
                "max_err_vs_explicit_recursion_m_s": float(np.max(np.abs(u - setup.explicit(t)))),
                "max_err_vs_reference_m_s": float(np.max(np.abs(u - setup.reference(t)))),
                "openfoam_timing": r["openfoam"],
            }
            if law == "stokes":
                entry["max_err_vs_analytic_m_s"] = float(np.max(np.abs(u - setup.analytic(t))))
            out[f"{law}/K{k}"] = entry
            if k == 2:
                prev = np.load(base / f"sphere-{law}-1" / "yade_out" / "records.npz")["trace"]
                entry["max_diff_K2_vs_K1_m_s"] = float(np.max(np.abs(prev[:, 5:8] - tr[:, 5:8])))
    try:
        native = native_single_sphere(SphereSetup())
        out["native"] = native
    except Exception as e:  # the hook is allowed to be missing
        out["native"] = {"available": False, "reason": f"{type(e).__name__}: {e}"}
    return out


def jet_block(base: Path, end_time: float, skip_native: bool) -> dict:
    from powderstream.backends import yade_openfoam

    out = {}
    case = small_jet_case(end_time)
    for k in (1, 2):
        t0 = time.perf_counter()
        # Gas from rest (cfd.steady_max_steps = 0): the timing compares the coupled loop.
        s = yade_openfoam.run(case, base / f"jet-K{k}", fluid_ranks=k, progress=False,
                              timeout=3000, force=True)
        total = time.perf_counter() - t0
        of, yd = s["timing"]["openfoam"], s["timing"]["yade"]
        eng = yd.get("engines", {})
        fc = eng.get("FoamCoupling", 0.0)
        dem = sum(v for n, v in eng.items() if n != "FoamCoupling")
        out[f"K{k}"] = {
            "fluid_ranks": k, "simulated_s": s["time"]["simulated_s"], "wall_s": s["wall_s"],
            "cpu_s": {"yade": s["timing"].get("yade_cpu_s"), "openfoam_rank0": of.get("cpu_s_rank0")},
            "wall_s_per_simulated_ms": s["wall_s"] / (end_time * 1e3),
            "prepare_and_mesh_s": total - s["wall_s"],
            "cells": s["mesh"]["cells"], "dem_iterations": s["time"]["dem_iterations"],
            "dt_dem_s": s["time"]["dt_dem_s"], "cfd_steps": s["time"]["cfd_steps"],
            "split_yade_side_s": {"dem_engines_and_python": dem,
                                  "foamcoupling_exchange_incl_wait": fc},
            "split_openfoam_side_s": {"cfd": of.get("cfd_s"), "write": of.get("write_s"),
                                      "exchange_wait_receive": of.get("exchange_receive_s"),
                                      "exchange_locate_interp": of.get("exchange_locate_s"),
                                      "exchange_owner_allreduce_send": of.get("exchange_owners_s"),
                                      "exchange_deltat": of.get("exchange_deltat_s")},
            "particles_max": of.get("particles_max"),
            "particles_outside_mesh_exchanges": of.get("particles_outside_mesh"),
            "mass_balance": s["mass_balance"], "collisions": s["collisions"],
            "planes": s["planes"], "complete": s["complete"],
        }
    if skip_native:
        out["native"] = {"available": False, "reason": "--skip-native"}
    else:
        # In a subprocess with a time limit: the native coupled driver is being written.
        import subprocess

        code = ("import sys, time, warnings; warnings.filterwarnings('ignore');"
                f"sys.path.insert(0, {str(HERE)!r});"
                "from crosscheck_yade_openfoam import small_jet_case;"
                "from powderstream.simulation import run_case;"
                f"t0 = time.perf_counter(); run_case(small_jet_case({end_time!r}), "
                f"{str(base / 'jet-native')!r}, force=True);"
                "print('NATIVE-WALL', time.perf_counter() - t0, time.process_time())")
        native_dir = base / "jet-native"
        try:
            r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                               timeout=900)
            line = [ln for ln in r.stdout.splitlines() if ln.startswith("NATIVE-WALL")]
            if r.returncode == 0 and line:
                wall, cpu = (float(v) for v in line[0].split()[1:3])
                out["native"] = {"available": True, "wall_s": wall, "cpu_s": cpu,
                                 "wall_s_per_simulated_ms": wall / (end_time * 1e3),
                                 "ratio_yade_openfoam_K1_over_native_wall":
                                     out["K1"]["wall_s"] / wall}
                f = native_dir / "summary.json"
                if f.is_file():
                    out["native"]["summary"] = json.loads(f.read_text())
            else:
                out["native"] = {"available": False,
                                 "reason": (r.stderr.strip().splitlines() or ["?"])[-1][:400]}
        except subprocess.TimeoutExpired:
            out["native"] = {"available": False, "reason": "native run exceeded 900 s"}
    return out


def k2k1(e: dict) -> str:
    v = e.get("max_diff_K2_vs_K1_m_s")
    return "-" if v is None else f"{v:.1e}"


def plane_comparison(jet: dict) -> list[str]:
    """Native vs yade-openfoam per plane (crossings, mean axial speed, centroid, D4sigma)."""
    native = jet.get("native", {}).get("summary")
    if not native:
        return []
    try:
        npl = native["stream"]["planes"]
        nvel = native["stream"]["velocity"]["by_fraction"]["all"]
        z = npl["z"]["value"]
    except (KeyError, TypeError):
        return ["(native summary has no stream.planes)"]
    lines = ["| z [mm] | crossings native / Y-O K1 | mean v_z [m/s] native / Y-O | centroid x [mm] "
             "native / Y-O | D4sigma_x [mm] native / Y-O |", "|---|---|---|---|---|"]
    yo = {round(p["z_m"] * 1e3, 6): p for p in jet["K1"]["planes"]}

    def f(v, scale=1.0):
        return "-" if v is None else f"{v * scale:.3g}"

    for i, zz in enumerate(z):
        y = yo.get(round(zz, 6), {})
        lines.append(
            f"| {zz:g} | {npl['n_crossings']['value'][i]} / {y.get('crossings', '-')} "
            f"| {f(nvel['vz_mean']['value'][i])} / {f(y.get('mean_axial_speed_m_s'))} "
            f"| {f(npl['centroid_x']['value'][i])} / {f((y.get('centroid_m') or [None])[0], 1e3)} "
            f"| {f(npl['d4sigma_x']['value'][i])} / {f((y.get('d4sigma_m') or [None])[0], 1e3)} |")
    nm, ym = native.get("mass_balance", {}), jet["K1"]["mass_balance"]
    nc, yc = native.get("collisions", {}), jet["K1"]["collisions"]
    lines += ["", f"Mass balance: native injected {nm.get('injected')}, in flight "
              f"{nm.get('in_flight')}; yade-openfoam injected {ym['injected']} + "
              f"{ym['not_yet_inserted']} events after its last exchange, in flight "
              f"{ym['in_flight']}. Particle-particle collisions: native "
              f"{nc.get('particle_particle_events')}, yade-openfoam {yc['events']}. "
              f"Native grid {native.get('gas', {}).get('cells')} cells, "
              f"{native.get('dem', {}).get('steps')} DEM steps (multi-rate); yade-openfoam "
              f"{jet['K1']['cells']} cells, {jet['K1']['dem_iterations']} DEM steps (global)."]
    return lines


def markdown(rec: dict) -> str:
    lines = ["# yade-openfoam backend: cross-check and benchmark", "",
             f"Command: `{rec['command']}`  ", f"Date: {rec['date']}; machine: {rec['machine']}",
             "", "## Single sphere in uniform flow (u_f = 1 m/s, d = 50 um, rho_p = 1000 kg/m^3)",
             "", "| law / ranks | max err vs analytic or ODE [m/s] | vs explicit recursion [m/s] "
             "| K2 vs K1 [m/s] | wall [s] |", "|---|---|---|---|---|"]
    for key, e in rec["sphere"].items():
        if key == "native":
            continue
        lines.append(f"| {key} | {e.get('max_err_vs_analytic_m_s', e['max_err_vs_reference_m_s']):.2e} "
                     f"| {e['max_err_vs_explicit_recursion_m_s']:.2e} "
                     f"| {k2k1(e)} | {e['wall_s']:.1f} |")
    lines += ["", f"Native backend: {json.dumps(rec['sphere']['native'])}", ""]
    if "jet" in rec:
        j = rec["jet"]
        lines += ["## Small jet (default nozzle and powder, graded 0.3-1 mm grid, gas from rest)", "",
                  "| fluid ranks | cells | simulated [ms] | wall [s] | wall per sim. ms [s] "
                  "| YADE DEM [s] | YADE in FoamCoupling [s] | OpenFOAM CFD [s] | OF locate+owners [s] "
                  "| injected | in flight | balanced |", "|---|---|---|---|---|---|---|---|---|---|---|---|"]
        for k in ("K1", "K2"):
            e = j[k]
            y, o = e["split_yade_side_s"], e["split_openfoam_side_s"]
            mb = e["mass_balance"]
            lines.append(
                f"| {e['fluid_ranks']} | {e['cells']} | {e['simulated_s'] * 1e3:.3f} | {e['wall_s']:.1f} "
                f"| {e['wall_s_per_simulated_ms']:.1f} | {y['dem_engines_and_python']:.1f} "
                f"| {y['foamcoupling_exchange_incl_wait']:.1f} | {o['cfd']:.1f} "
                f"| {o['exchange_locate_interp'] + o['exchange_owner_allreduce_send']:.2f} "
                f"| {mb['injected']} | {mb['in_flight']} | {mb['balanced']} |")
        lines += ["", f"K2/K1 wall-time ratio: {j['K2']['wall_s'] / j['K1']['wall_s']:.2f}", "",
                  f"Native backend: {json.dumps({k: v for k, v in j['native'].items() if k != 'summary'})[:600]}",
                  "", "### Native vs yade-openfoam, same case, same sitting", ""]
        lines += plane_comparison(j) + [""]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--jet-time", type=float, default=1e-3, help="simulated time of the jet [s]")
    ap.add_argument("--skip-jet", action="store_true")
    ap.add_argument("--skip-native", action="store_true")
    ap.add_argument("--keep", type=Path, default=None, help="keep the run folders here")
    args = ap.parse_args(argv)

    from powderstream.backends.yade_openfoam import find_stack

    stack = find_stack()
    base = args.keep or Path(tempfile.mkdtemp(prefix="yof-bench-"))
    rec = {"command": "PYTHONPATH=src .venv/bin/python benchmarks/backends/"
                      "crosscheck_yade_openfoam.py " + " ".join(argv if argv is not None else sys.argv[1:]),
           "date": time.strftime("%Y-%m-%d %H:%M:%S %Z"),
           "machine": f"{platform.node()} {platform.processor() or platform.machine()}, "
                      f"{__import__('os').cpu_count()} cores (shared)",
           "versions": {"openfoam": stack.openfoam_version, "yade": stack.yade_version}}
    rec["sphere"] = sphere_block(stack, base)
    if not args.skip_jet:
        rec["jet"] = jet_block(base, args.jet_time, args.skip_native)
    res = HERE / "results"
    res.mkdir(exist_ok=True)
    (res / "crosscheck_yade_openfoam.json").write_text(json.dumps(rec, indent=1, default=float))
    (res / "crosscheck_yade_openfoam.md").write_text(markdown(rec))
    print(markdown(rec))
    if args.keep is None:
        shutil.rmtree(base, ignore_errors=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
