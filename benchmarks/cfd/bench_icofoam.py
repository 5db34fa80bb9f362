# SPDX-License-Identifier: GPL-3.0-or-later
"""Benchmark: powderstream's gas solver against OpenFOAM v1912 icoFoam, same problem, same run.

Problem (/work/shared/peers/README.md, "CFD"): 3-D lid-driven cavity, cube of side 0.1 m, n^3
uniform cells, lid (y = 0.1 m) at 1 m/s along x, nu = 0.01 m^2/s (Re = 10), dt = 5e-4 s, 10
steps from rest, PISO with 2 correctors; icoFoam: p by GAMG (GaussSeidel) tolerance 1e-6 relTol
0.05 (pFinal relTol 0), U by smoothSolver symGaussSeidel 1e-5; ours: pressure MG-PCG to a
relative residual of 1e-6 per corrector. Both on one core, one after the other.

Also: the 7-point stencil sweep of the peers' roofline (/work/shared/peers/roofline/stencil.c,
compiled and run here) against our pressure-operator sweep, and the default nozzle's gas flow.

Writes benchmarks/cfd/results/icofoam.json and .md. Run:
    PYTHONPATH=src .venv/bin/python benchmarks/cfd/bench_icofoam.py [--sizes 64 100]
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "src"))

from powderstream._core import _cfd, _common  # noqa: E402
from powderstream.cfd import FlowSolver, Grid  # noqa: E402

HEADER = """FoamFile
{{
    version     2.0;
    format      ascii;
    class       {cls};
    object      {obj};
}}
"""

L, U_LID, DT, STEPS = 0.1, 1.0, 5e-4, 10
NU = 0.01  # the peers' case (Re 10); --nu 1e-4 gives Re 1000, the convective regime of DED


def foam_case(d: Path, n: int) -> None:
    (d / "system").mkdir(parents=True)
    (d / "constant").mkdir()
    (d / "0").mkdir()
    (d / "system/blockMeshDict").write_text(HEADER.format(cls="dictionary", obj="blockMeshDict") + f"""
scale {L};
vertices ((0 0 0) (1 0 0) (1 1 0) (0 1 0) (0 0 1) (1 0 1) (1 1 1) (0 1 1));
blocks (hex (0 1 2 3 4 5 6 7) ({n} {n} {n}) simpleGrading (1 1 1));
edges ();
boundary
(
    movingWall {{ type wall; faces ((3 7 6 2)); }}
    fixedWalls {{ type wall; faces ((0 4 7 3) (2 6 5 1) (1 5 4 0) (0 3 2 1) (4 5 6 7)); }}
);
mergePatchPairs ();
""")
    (d / "system/controlDict").write_text(HEADER.format(cls="dictionary", obj="controlDict") + f"""
application icoFoam; startFrom startTime; startTime 0; stopAt endTime; endTime {DT * STEPS:g};
deltaT {DT:g}; writeControl timeStep; writeInterval {STEPS}; purgeWrite 0; writeFormat ascii;
writePrecision 12; writeCompression off; timeFormat general; timePrecision 6; runTimeModifiable false;
""")
    (d / "system/fvSchemes").write_text(HEADER.format(cls="dictionary", obj="fvSchemes") + """
ddtSchemes { default Euler; }
gradSchemes { default Gauss linear; }
divSchemes { default none; div(phi,U) Gauss linear; }
laplacianSchemes { default Gauss linear orthogonal; }
interpolationSchemes { default linear; }
snGradSchemes { default orthogonal; }
""")
    (d / "system/fvSolution").write_text(HEADER.format(cls="dictionary", obj="fvSolution") + """
solvers
{
    p { solver GAMG; smoother GaussSeidel; tolerance 1e-06; relTol 0.05; }
    pFinal { $p; relTol 0; }
    U { solver smoothSolver; smoother symGaussSeidel; tolerance 1e-05; relTol 0; }
}
PISO { nCorrectors 2; nNonOrthogonalCorrectors 0; pRefCell 0; pRefValue 0; }
""")
    (d / "constant/transportProperties").write_text(
        HEADER.format(cls="dictionary", obj="transportProperties") + f"\nnu {NU:g};\n"
    )
    (d / "0/U").write_text(HEADER.format(cls="volVectorField", obj="U") + f"""
dimensions [0 1 -1 0 0 0 0];
internalField uniform (0 0 0);
boundaryField
{{
    movingWall {{ type fixedValue; value uniform ({U_LID:g} 0 0); }}
    fixedWalls {{ type noSlip; }}
}}
""")
    (d / "0/p").write_text(HEADER.format(cls="volScalarField", obj="p") + """
dimensions [0 2 -2 0 0 0 0];
internalField uniform 0;
boundaryField
{
    movingWall { type zeroGradient; }
    fixedWalls { type zeroGradient; }
}
""")


def read_foam_vectors(path: Path, n_cells: int) -> np.ndarray:
    text = path.read_text()
    i = text.index("internalField")
    body = text[i:]
    start = body.index("(", body.index(str(n_cells)))
    vals = re.findall(r"\(([^()]*)\)", body[start + 1 :], flags=re.S)[:n_cells]
    return np.array([[float(x) for x in v.split()] for v in vals])


def run_icofoam(n: int, work: Path) -> dict:
    d = work / f"cavity{n}_nu{NU:g}"
    foam_case(d, n)
    env = dict(os.environ, WM_PROJECT_DIR="/usr/share/openfoam", OMP_NUM_THREADS="1")
    subprocess.run(["blockMesh", "-case", str(d)], check=True, capture_output=True, env=env)
    t0 = time.perf_counter()
    out = subprocess.run(["icoFoam", "-case", str(d)], check=True, capture_output=True, text=True, env=env)
    wall = time.perf_counter() - t0
    times = [float(x) for x in re.findall(r"^ExecutionTime = ([0-9.eE+-]+) s", out.stdout, flags=re.M)]
    # ExecutionTime is the process CPU time: steps 2..10 (start-up and first step excluded)
    per_step = (times[-1] - times[0]) / (len(times) - 1)
    p_iters = [int(x) for x in re.findall(r"Solving for p, .*No Iterations (\d+)", out.stdout)]
    u = read_foam_vectors(d / f"{DT * STEPS:g}" / "U", n**3)
    return {
        "seconds_per_step": per_step,
        "cell_steps_per_s": n**3 / per_step,
        "wall_total_s": wall,
        "p_iterations_mean": float(np.mean(p_iters)),
        "U": u,
    }


def run_ours(n: int) -> dict:
    g = Grid.uniform((0, 0, 0), (L, L, L), (n, n, n))
    s = FlowSolver(g, NU, wall_velocity={"y+": (U_LID, 0.0, 0.0)}, max_timestep=DT, courant=1.0, convection="linear",
                   pressure_tolerance=1e-6)
    s.step(DT)  # first step (not timed, like icoFoam's first step)
    # CPU time of this process, like icoFoam's ExecutionTime (the machine is shared: wall time
    # would count the waits for a core); one thread, so CPU time = compute time.
    t0 = time.process_time()
    w0 = time.perf_counter()
    its = []
    for _ in range(STEPS - 1):
        info = s.step(DT)
        its += list(info.iterations)
    per_step = (time.process_time() - t0) / (STEPS - 1)
    wall_per_step = (time.perf_counter() - w0) / (STEPS - 1)
    return {
        "seconds_per_step": per_step,
        "wall_seconds_per_step": wall_per_step,
        "cell_steps_per_s": n**3 / per_step,
        "p_iterations_mean": float(np.mean(its)),
        "bytes_per_cell": s.memory_bytes() / g.cells,
        "U": s.cell_velocity().reshape(-1, 3),
    }


def run_nozzle() -> dict:
    from powderstream.case import Case

    case = Case.default()
    s = FlowSolver.from_case(case)
    s.step()
    t0 = time.process_time()
    k = 5
    its = []
    for _ in range(k):
        info = s.step()
        its += list(info.iterations)
    per_step = (time.process_time() - t0) / k
    return {"cells": s.grid.cells, "seconds_per_step": per_step, "cell_steps_per_s": s.grid.cells / per_step,
            "p_iterations_mean": float(np.mean(its)), "dt": info.dt, "bytes_per_cell": s.memory_bytes() / s.grid.cells}


def stencil_roofline(work: Path) -> dict:
    exe = work / "stencil"
    subprocess.run(["gcc", "-O3", "-fopenmp", "-march=native", "/work/shared/peers/roofline/stencil.c", "-o", str(exe)],
                   check=True)
    env = dict(os.environ, OMP_NUM_THREADS="1")
    res = {}
    for n, it in ((64, 50), (200, 5)):
        out = subprocess.run([str(exe), str(n), str(it)], check=True, capture_output=True, text=True, env=env).stdout
        peer = float(re.search(r"([0-9.]+) Mcell-updates/s", out).group(1)) * 1e6
        ours = _cfd.stencil_rate(n, it)
        res[str(n)] = {"roofline_cell_updates_per_s": peer, "ours_cell_updates_per_s": ours, "fraction": ours / peer}
    return res


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", type=int, nargs="+", default=[64, 100])
    ap.add_argument("--no-nozzle", action="store_true")
    ap.add_argument("--nu", type=float, nargs="+", default=[0.01, 1e-4],
                    help="kinematic viscosities [m^2/s] to run (0.01 = the peers' Re 10 case)")
    args = ap.parse_args()
    global NU
    _common.set_threads(1)
    work = Path(tempfile.mkdtemp(prefix="ps-bench-cfd-"))
    result = {"command": "PYTHONPATH=src .venv/bin/python benchmarks/cfd/bench_icofoam.py " + " ".join(sys.argv[1:]),
              "machine_load_1min": os.getloadavg()[0], "cavity": {}}
    try:
        for nu in args.nu:
            NU = nu
            for n in args.sizes:
                foam = run_icofoam(n, work)
                ours = run_ours(n)
                diff = np.abs(ours.pop("U") - foam.pop("U")).max() / U_LID
                key = f"{n}^3, nu={nu:g} (Re {U_LID * L / nu:g})"
                result["cavity"][key] = {
                    "n": n, "nu": nu, "viscous_number": nu * DT * 3 * 4 / (L / n) ** 2,
                    "icofoam": foam, "ours": ours, "speedup": ours["cell_steps_per_s"] / foam["cell_steps_per_s"],
                    "max_velocity_difference_over_lid": float(diff),
                }
                print(key, json.dumps(result["cavity"][key]), flush=True)
        result["stencil"] = stencil_roofline(work)
        print(json.dumps(result["stencil"]), flush=True)
        if not args.no_nozzle:
            result["nozzle_default"] = run_nozzle()
            print(json.dumps(result["nozzle_default"]), flush=True)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    out = ROOT / "benchmarks/cfd/results"
    out.mkdir(parents=True, exist_ok=True)
    (out / "icofoam.json").write_text(json.dumps(result, indent=2))
    lines = ["# Gas solver vs OpenFOAM v1912 icoFoam (one core each, same run, CPU time per step)", "",
             f"Command: `{result['command']}`; 1-min load average at start {result['machine_load_1min']:.1f} "
             "(shared 2-core machine: absolute numbers are noisy, the ratio is measured in the same sitting).", "",
             "| cavity | nu dt sum 4/h^2 | icoFoam cell-steps/s | ours cell-steps/s | speed-up | p iterations (foam / ours) | max abs(u - u_foam) / U |",
             "|---|---|---|---|---|---|---|"]
    for n, r in result["cavity"].items():
        lines.append(f"| {n} | {r['viscous_number']:.3g} | {r['icofoam']['cell_steps_per_s']:.3g} | {r['ours']['cell_steps_per_s']:.3g} | "
                     f"{r['speedup']:.1f}x | {r['icofoam']['p_iterations_mean']:.1f} / {r['ours']['p_iterations_mean']:.1f} | "
                     f"{r['max_velocity_difference_over_lid']:.2e} |")
    lines += ["", "| stencil n | roofline (stencil.c) cell-updates/s | ours (pressure operator) | fraction |", "|---|---|---|---|"]
    for n, r in result["stencil"].items():
        lines.append(f"| {n}^3 | {r['roofline_cell_updates_per_s']:.3g} | {r['ours_cell_updates_per_s']:.3g} | {r['fraction']:.2f} |")
    if "nozzle_default" in result:
        z = result["nozzle_default"]
        lines += ["", f"Default nozzle gas flow: {z['cells']} cells, {z['cell_steps_per_s']:.3g} cell-steps/s "
                  f"(dt {z['dt']:.3g} s, {z['p_iterations_mean']:.1f} CG iterations per corrector, "
                  f"{z['bytes_per_cell']:.0f} bytes per cell)."]
    (out / "icofoam.md").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
