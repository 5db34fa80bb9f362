#!/usr/bin/env python
# SPDX-License-Identifier: GPL-3.0-or-later
"""Coupling cost per particle per exchange (locate + interpolate + drag, and the deposit).

Goal (issue 5): at most 10 ns per particle per exchange, < 1 % of a coupled step at 1e4 particles.
Baseline measured in the same run: the same exchange written with numpy (searchsorted + gather of
the 8 lattice values per component, vectorised), so the result is a ratio, not absolute seconds.
One-thread figures are thread CPU time (robust on a shared machine), two-thread figures wall time.
Grid: the default case's finest spacing over its box (72 x 72 x 104 = 539k cells, 0.25 mm).

    PYTHONPATH=src .venv/bin/python benchmarks/coupling/bench_exchange.py [--particles N] [--out FILE]
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import numpy as np

from powderstream._core import _common
from powderstream.coupling import Coupler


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


CLOCK = time.perf_counter


def best(fn, repeat):
    """Fastest of `repeat` calls. One-thread runs use the thread's CPU time (time.thread_time), so
    that other processes on a shared machine do not inflate the figure; 2-thread runs wall time."""
    t = []
    for _ in range(repeat):
        t0 = CLOCK()
        fn()
        t.append(CLOCK() - t0)
    return min(t)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--particles", type=int, nargs="*", default=[1000, 10000, 100000])
    ap.add_argument("--repeat", type=int, default=20)
    ap.add_argument("--out", default=str(Path(__file__).with_name("results_exchange.json")))
    args = ap.parse_args()
    h = 0.25e-3
    faces = (np.arange(-36, 37) * h, np.arange(-36, 37) * h, -6e-3 + np.arange(105) * h)
    rng = np.random.default_rng(0)
    nz, ny, nx = 104, 72, 72
    u = rng.normal(size=(nz, ny, nx + 1))
    v = rng.normal(size=(nz, ny + 1, nx))
    w = 10 + rng.normal(size=(nz + 1, ny, nx))
    results = {"command": "PYTHONPATH=src .venv/bin/python benchmarks/coupling/bench_exchange.py",
               "machine": platform.processor() or platform.machine(), "grid_cells": nx * ny * nz,
               "cases": []}
    global CLOCK
    for threads in (1, 2):
        _common.set_threads(threads)
        CLOCK = time.thread_time if threads == 1 else time.perf_counter
        for n in args.particles:
            pos = np.column_stack([rng.uniform(-8e-3, 8e-3, n), rng.uniform(-8e-3, 8e-3, n),
                                   rng.uniform(-5e-3, 19e-3, n)])
            vel = rng.normal(size=(n, 3)) + [0, 0, 5]
            d = rng.uniform(45e-6, 106e-6, n)
            rec = {"threads": threads, "particles": n}
            for mode in ("cell", "trilinear"):
                cp = Coupler(*faces, density=1.66, viscosity=2.23e-5, deposit=mode)
                bf = np.zeros((nz, ny, nx, 3))
                r = cp.exchange(u, v, w, pos, vel, d)
                if mode == "cell":
                    rec["exchange_ns"] = 1e9 * best(lambda: cp.exchange(u, v, w, pos, vel, d), args.repeat) / n
                    rec["exchange_gradient_ns"] = 1e9 * best(
                        lambda: cp.exchange(u, v, w, pos, vel, d, gradient=True), args.repeat) / n
                rec[f"deposit_{mode}_ns"] = 1e9 * best(lambda: cp.deposit(pos, r.force, bf), args.repeat) / n
            if threads == 1:
                rec["numpy_baseline_ns"] = 1e9 * best(
                    lambda: numpy_exchange(faces, u, v, w, pos, vel, d, 1.66, 2.23e-5), max(3, args.repeat // 5)) / n
                rec["speedup_vs_numpy"] = rec["numpy_baseline_ns"] / rec["exchange_ns"]
            rec["total_cell_ns"] = rec["exchange_ns"] + rec["deposit_cell_ns"]
            results["cases"].append(rec)
            print(json.dumps(rec))
    Path(args.out).write_text(json.dumps(results, indent=2) + "\n")


if __name__ == "__main__":
    main()
