#!/usr/bin/env python
# SPDX-License-Identifier: GPL-3.0-or-later
"""Coupling cost per particle per exchange (locate + interpolate + drag, and the deposit), with its
breakdown, against baselines measured in the same run, and against one CFD step of the same grid.

Goal (issue 5): at most 10 ns per particle per exchange, < 1 % of a coupled step at 1e4 particles.

Baselines in the same run: (a) the same exchange written with numpy (searchsorted + gather of the 8
lattice values per component, vectorised); (b) optionally the previous compiled kernel, built as a
separate module ``_coupling_ref`` from an older revision (``--reference-dir``, see README.md).
One-thread figures are thread CPU time (other processes on a shared machine inflate it less than
wall time), best of ``--repeat``. Grid: the default case's (72 x 72 x 104 = 539k cells, 0.25 mm,
uniform). Two particle layouts: ``stream`` (three jets converging to the focus as in the default
nozzle, in insertion order: what the driver hands over) and ``random`` (uniform over the whole box:
worst case for the caches).

    PYTHONPATH=src .venv/bin/python benchmarks/coupling/bench_exchange.py [--particles N ...]
        [--reference-dir DIR] [--out FILE]
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

from powderstream._core import _common
from powderstream.coupling import Coupler, ExchangeResult


def numpy_exchange(faces, u, v, w, pos, vel, d, rho, mu):
    """Vectorised numpy reference of the same interpolation + Schiller-Naumann drag (interior points)."""
    out = np.empty_like(pos)
    for comp, fld in enumerate((u, v, w)):
        idx, wt = [], []
        for a in range(3):
            f = faces[a]
            nodes = f if a == comp else 0.5 * (f[1:] + f[:-1])
            i = np.clip(np.searchsorted(nodes, pos[:, a]) - 1, 0, len(nodes) - 2)
            t = (pos[:, a] - nodes[i]) / (nodes[i + 1] - nodes[i])
            idx.append(i)
            wt.append(t)
        val = 0.0
        for qz in (0, 1):
            for qy in (0, 1):
                for qx in (0, 1):
                    c = ((wt[0] if qx else 1 - wt[0]) * (wt[1] if qy else 1 - wt[1])
                         * (wt[2] if qz else 1 - wt[2]))
                    val = val + c * fld[idx[2] + qz, idx[1] + qy, idx[0] + qx]
        out[:, comp] = val
    rel = out - vel
    re = rho * np.linalg.norm(rel, axis=1) * d / mu
    k = 3 * np.pi * mu * d * (1 + 0.15 * re**0.687)
    return k[:, None] * rel


CLOCK = time.thread_time


def best(fn, repeat):
    """Fastest of `repeat` calls (CLOCK: thread CPU time for one thread, wall for two)."""
    t = []
    for _ in range(repeat):
        t0 = CLOCK()
        fn()
        t.append(CLOCK() - t0)
    return min(t)


def stream_positions(n, rng):
    """Particles of the default nozzle's stream: three jets at 25 deg from the axis, outlets on a
    5.6 mm radius at z = 0, converging to the focus at z = 12 mm and diverging beyond, spread
    0.3 mm + 3 % of z (1 sigma); z uniform over the 20 mm below the tip; in insertion order
    (the DEM array order: oldest, i.e. lowest, first; jets interleaved)."""
    z = np.sort(rng.uniform(0.0, 20e-3, n))[::-1]
    phi = 2 * np.pi * rng.integers(0, 3, n) / 3
    r = 5.6e-3 * (1 - z / 12e-3)
    sig = 0.3e-3 + 0.03 * z
    x = r * np.cos(phi) + sig * rng.normal(size=n)
    y = r * np.sin(phi) + sig * rng.normal(size=n)
    return np.column_stack([x, y, z])


def random_positions(n, rng):
    return np.column_stack([rng.uniform(-9e-3, 9e-3, n), rng.uniform(-9e-3, 9e-3, n),
                            rng.uniform(-6e-3, 20e-3, n)])


def cfd_step_time(steps):
    """[s] thread CPU time of one PISO step of the default case's gas solver (one thread), median
    of `steps` steps after 3 warm-up steps from rest."""
    from powderstream.case import Case
    from powderstream.cfd import FlowSolver
    from powderstream.nozzle import Nozzle

    case = Case.default()
    flow = FlowSolver.from_case(case, Nozzle.from_case(case))
    dt = flow.dt
    for _ in range(3):
        flow.step(dt)
    t = []
    for _ in range(steps):
        t0 = time.thread_time()
        flow.step(dt)
        t.append(time.thread_time() - t0)
    return float(np.median(t)), int(flow.grid.cells)


def main():
    global CLOCK
    ap = argparse.ArgumentParser()
    ap.add_argument("--particles", type=int, nargs="*", default=[1000, 10000, 100000])
    ap.add_argument("--repeat", type=int, default=30)
    ap.add_argument("--cfd-steps", type=int, default=5)
    ap.add_argument("--reference-dir", default=None,
                    help="folder holding a _coupling_ref module (the previous kernel) to compare with")
    ap.add_argument("--out", default=str(Path(__file__).with_name("results_exchange.json")))
    args = ap.parse_args()
    ref = None
    if args.reference_dir:
        sys.path.insert(0, args.reference_dir)
        ref = importlib.import_module("_coupling_ref")
    h = 0.25e-3
    faces = (-9e-3 + h * np.arange(73), -9e-3 + h * np.arange(73), -6e-3 + h * np.arange(105))
    rng = np.random.default_rng(0)
    nz, ny, nx = 104, 72, 72
    u = rng.normal(size=(nz, ny, nx + 1))
    v = rng.normal(size=(nz, ny + 1, nx))
    w = 10 + rng.normal(size=(nz + 1, ny, nx))
    results = {"command": "PYTHONPATH=src .venv/bin/python benchmarks/coupling/bench_exchange.py"
                          + (" --reference-dir DIR" if ref else ""),
               "machine": platform.processor() or platform.machine(), "grid_cells": nx * ny * nz,
               "load_average_start": os.getloadavg(), "clock": "thread CPU time (1 thread), wall (2 threads)",
               "cases": []}
    _common.set_threads(1)
    cps = {law: Coupler(*faces, density=1.66, viscosity=2.23e-5, drag=law) for law in ("stokes", "schiller_naumann")}
    cpt = Coupler(*faces, density=1.66, viscosity=2.23e-5, deposit="trilinear")
    cp = cps["schiller_naumann"]
    # per-call cost of the Python wrapper + binding (1 particle)
    p1 = np.array([[0.0, 0.0, 5e-3]])
    b1 = ExchangeResult(np.empty((1, 3)), np.empty(1), np.empty((1, 3)), None)
    call_us = 1e6 * best(lambda: cp.exchange_into(u, v, w, p1, p1, np.full(1, 6e-5), b1), 200)
    results["python_call_overhead_us"] = call_us
    print(f"python call overhead {call_us:.2f} us", flush=True)
    if ref is not None:
        rm = ref.MeshRef(*faces, (1,) * 6, None)
    for threads in (1, 2):
        _common.set_threads(threads)
        CLOCK = time.thread_time if threads == 1 else time.perf_counter
        for layout, gen in (("stream", stream_positions), ("random", random_positions)):
            for n in args.particles:
                if threads == 2 and (layout == "random" or n < 100000):
                    continue  # below kParallelMin the kernels run one thread anyway
                pos = gen(n, rng)
                vel = rng.normal(size=(n, 3)) + [0, 0, 5]
                d = rng.uniform(45e-6, 106e-6, n)
                buf = ExchangeResult(np.empty((n, 3)), np.empty(n), np.empty((n, 3)), None)
                rec = {"threads": threads, "layout": layout, "particles": n}
                rep = max(3, args.repeat if n <= 10000 else args.repeat // 3)
                for law, c in cps.items():
                    rec[f"exchange_{law}_ns"] = 1e9 * best(
                        lambda: c.exchange_into(u, v, w, pos, vel, d, buf), rep) / n
                rec["exchange_no_fluid_velocity_ns"] = 1e9 * best(
                    lambda: cp.exchange_into(u, v, w, pos, vel, d,
                                             ExchangeResult(buf.force, buf.re, None, None)), rep) / n
                gbuf = ExchangeResult(buf.force, buf.re, buf.fluid_velocity, np.empty((n, 3, 3)))
                rec["exchange_with_gradient_ns"] = 1e9 * best(
                    lambda: cp.exchange_into(u, v, w, pos, vel, d, gbuf), rep) / n
                force = buf.force.copy()
                for name, c in (("cell", cp), ("trilinear", cpt)):
                    bf = np.zeros((nz, ny, nx, 3))

                    def dep_clear(c=c, bf=bf):
                        c.deposit(pos, force, bf)
                        c.clear(bf)
                    rec[f"deposit_{name}_plus_clear_ns"] = 1e9 * best(dep_clear, rep) / n
                # the exchange of one CFD step as the driver does it: interpolation + drag, two
                # deposits (trapezoid: start and end positions), one clear
                bf = np.zeros((nz, ny, nx, 3))
                half = np.full(n, 0.5)

                def step_cost():
                    cp.exchange_into(u, v, w, pos, vel, d, buf)
                    cp.clear(bf)
                    cp.deposit(pos, buf.force, bf, scale=half)
                    cp.deposit(pos, buf.force, bf, scale=half)
                rec["per_step_total_ns"] = 1e9 * best(step_cost, rep) / n
                if ref is not None and threads == 1:
                    f2, r2, u2 = np.empty((n, 3)), np.empty(n), np.empty((n, 3))
                    rec["reference_kernel_exchange_sn_ns"] = 1e9 * best(
                        lambda: rm.exchange(u, v, w, pos, vel, d, 1.66, 2.23e-5, "schiller_naumann", f2, r2, u2, None),
                        rep) / n
                    rbf = np.zeros((nz, ny, nx, 3))

                    def ref_dep():
                        rm.deposit(pos, force, rbf, 1.66, "cell", None)
                        rm.clear(rbf)
                    rec["reference_kernel_deposit_cell_plus_clear_ns"] = 1e9 * best(ref_dep, rep) / n
                    rec["speedup_vs_reference_exchange"] = (rec["reference_kernel_exchange_sn_ns"]
                                                            / rec["exchange_schiller_naumann_ns"])
                    rec["speedup_vs_reference_deposit"] = (rec["reference_kernel_deposit_cell_plus_clear_ns"]
                                                           / rec["deposit_cell_plus_clear_ns"])
                if threads == 1 and n <= 10000 or (threads == 1 and layout == "stream"):
                    rec["numpy_baseline_ns"] = 1e9 * best(
                        lambda: numpy_exchange(faces, u, v, w, pos, vel, d, 1.66, 2.23e-5), 3) / n
                    rec["speedup_vs_numpy"] = rec["numpy_baseline_ns"] / rec["exchange_schiller_naumann_ns"]
                results["cases"].append(rec)
                print(json.dumps(rec), flush=True)
    _common.set_threads(1)
    t_cfd, cells = cfd_step_time(args.cfd_steps)
    results["cfd_step_s"] = t_cfd
    results["cfd_grid_cells"] = cells
    for rec in results["cases"]:
        if rec["threads"] == 1 and rec["particles"] == 10000 and rec["layout"] == "stream":
            c = rec["per_step_total_ns"] * 1e-9 * rec["particles"]
            results["fraction_of_coupled_step_1e4"] = c / (c + t_cfd)
    results["load_average_end"] = os.getloadavg()
    print(json.dumps({k: v for k, v in results.items() if k != "cases"}), flush=True)
    Path(args.out).write_text(json.dumps(results, indent=2) + "\n")


if __name__ == "__main__":
    main()
