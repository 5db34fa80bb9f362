# SPDX-License-Identifier: GPL-3.0-or-later
"""DEM time per simulated millisecond vs powder mass flow, ballistic default case, multi-rate
(issue 3 c): 10, 20 and 50 g/min; the cost should grow about linearly with the particles in
flight. Reported: DEM engine wall time per simulated ms, particles in flight at the end, and the
cost per particle in flight relative to 20 g/min.

    PYTHONPATH=src .venv/bin/python benchmarks/dem/scaling.py [--window 0.01]
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from _common import write

from powderstream._core import _common as core_common
from powderstream.case import Case
from powderstream.simulation import run_case


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--window", type=float, default=10e-3)
    args = ap.parse_args()
    core_common.set_threads(1)
    res = {}
    with tempfile.TemporaryDirectory() as tmp:
        for g in (10, 20, 50):
            case = Case.default()
            case.coupling.mode = "ballistic"
            case.powder.mass_flow = f"{g} g/min"
            s = run_case(case, Path(tmp) / f"m{g}", end_time=args.window, force=True)
            dem = s["run"]["timers"]["DEMEngine"]["value"]
            res[g] = {"dem_s_per_ms": dem / (args.window * 1e3), "in_flight": s["mass_balance"]["in_flight"],
                      "injected": s["mass_balance"]["injected"],
                      "pp_events": s["collisions"]["particle_particle_events"],
                      "collision_fraction": s["collisions"]["collision_fraction"]}
    base = res[20]["dem_s_per_ms"] / res[20]["in_flight"]
    lines = ["| mass flow | in flight | DEM s per simulated ms | per particle, rel. to 20 g/min | pp events | collision fraction |",
             "|---|---|---|---|---|---|"]
    for g, r in res.items():
        r["per_particle_rel"] = r["dem_s_per_ms"] / r["in_flight"] / base
        lines.append(f"| {g} g/min | {r['in_flight']} | {r['dem_s_per_ms']:.3g} | {r['per_particle_rel']:.2f} | "
                     f"{r['pp_events']} | {r['collision_fraction']:.3f} |")
    write("scaling", {"window_s": args.window, "results": {str(k): v for k, v in res.items()}}, "\n".join(lines))


if __name__ == "__main__":
    main()
