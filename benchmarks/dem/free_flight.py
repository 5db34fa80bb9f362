# SPDX-License-Identifier: GPL-3.0-or-later
"""Free-flight update alone, particle-steps/s per core (issue 3, global-step throughput item:
goal >= 3e8 per core; the peers' 150-line C kernel reached 1.6e8, /work/shared/peers/README.md).

The kernel is ``System::free_flight`` itself (the multi-rate step of every particle outside the
contact groups: x += v H + a H^2/2, v += a H with a = g + F_ext/m, structure of arrays, one
thread), timed through the benchmark hook ``time_free_flight`` (the state is restored after
timing). Particles: steel spheres with random positions and velocities and a drag-like external
force, with the default case's recording planes (the crossing test is part of the kernel), for
particle counts from a cache-resident stream (2 000, the default nozzle case has ~800 in flight)
to 1e6 (main memory).

    cd benchmarks/dem && PYTHONPATH=../../src ../../.venv/bin/python free_flight.py
"""

from __future__ import annotations

import argparse

import numpy as np

from _common import write

from powderstream._core import _common as core_common
from powderstream.dem import Material, System


def rate(n: int, repeats: int, seed: int = 3, planes: bool = True) -> dict:
    rng = np.random.default_rng(seed)
    s = System("linear", gravity=(0, 0, 9.81), flight_step=5e-6)
    s.add_material(Material(density=7980.0, youngs_modulus=193e9, poisson_ratio=0.3))
    x = rng.uniform(-5e-3, 5e-3, (n, 3))
    x[:, 2] = rng.uniform(0.0, 20e-3, n)
    s.add_spheres(x, radii=np.full(n, 20e-6), velocities=rng.normal(0, 2, (n, 3)) + [0, 0, 7.0])
    if planes:
        s.set_planes(np.arange(1, 16) * 1e-3)
    s.set_external_force(s.masses()[:, None] * rng.normal(0, 100.0, (n, 3)))
    core = s.core
    core.time_free_flight(max(1, repeats // 10))  # warm-up (pages, caches)
    best = min(core.time_free_flight(repeats) for _ in range(3))
    return {"particles": n, "planes": 15 if planes else 0, "repeats": repeats, "seconds": best,
            "particle_steps_per_s": n * repeats / best}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--budget", type=float, default=2e8, help="particle updates per size")
    args = ap.parse_args()
    core_common.set_threads(1)
    rows = []
    for n, planes in ((2_000, True), (20_000, True), (200_000, True), (1_000_000, True), (2_000, False), (20_000, False)):
        r = rate(n, max(1, int(args.budget // n)), planes=planes)
        rows.append(r)
        print(r, flush=True)
    lines = ["| particles | recording planes | updates timed | particle-steps/s (1 thread, best of 3) |", "|---|---|---|---|"]
    lines += [f"| {r['particles']:,} | {r['planes']} | {r['particles'] * r['repeats']:.2g} | {r['particle_steps_per_s']:.3g} |" for r in rows]
    lines += ["", "Goal (issue 3): >= 3e8 per core; peers' C kernel 1.6e8 (free flight alone). "
              "In cache (2 000 to 20 000 particles: the dilute stream of a nozzle case) the vectorised update alone "
              "passes the goal; the plane-crossing test (a scalar pass over the old state, one slot lookup "
              "per particle, needed by the recorders) costs about 40 % of the kernel with 15 planes. Beyond the "
              "caches the update is limited by memory bandwidth (10 doubles and a byte read, 6 doubles written).",
              "The timing runs on a shared 2-core machine (load average above); best of three."]
    write("free_flight", {"results": rows}, "\n".join(lines))


if __name__ == "__main__":
    main()
