# SPDX-License-Identifier: GPL-3.0-or-later
"""Microgravity (gravity = 0, DED in space) against 1 g: what gravity changes in the stream.

    python examples/microgravity/run.py [--smoke] [--output DIR]

Runs case.toml (head.gravity = 0) and the same case at 9.81 m/s^2, with the same seed (the same
particles leave the nozzle: the differences are the effect of gravity alone). Prints the focus and
the mean axial particle velocity per plane for both, and the ballistic estimate of the velocity
gained from gravity, g t with t the flight time to the plane.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import numpy as np

import powderstream as ps
from powderstream.simulation import run_case

HERE = Path(__file__).resolve().parent


def smoke_settings(case: ps.Case) -> None:
    """A tiny end time (used by CI, tests/test_examples.py)."""
    case.run.end_time = "0.05 ms"
    case.cfd.steady_max_steps = 0
    case.outputs.figures = False
    case.run.threads = 1


def value(q) -> str:
    v = q["value"]
    return "not measured" if v is None else f"{v:.4g} {q['unit']}"


def series(q) -> np.ndarray:
    return np.array([np.nan if v is None else v for v in q["value"]], dtype=float)


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--smoke", action="store_true", default=os.environ.get("POWDERSTREAM_SMOKE") == "1",
                    help="tiny end time (CI smoke run)")
    ap.add_argument("--output", type=Path, default=HERE / "out", help="results folder")
    args = ap.parse_args(argv)

    space = ps.Case.load(HERE / "case.toml")
    if args.smoke:
        smoke_settings(space)
    earth = space.model_copy(deep=True)
    earth.head.gravity = 9.81  # [m/s^2]

    out = {}
    for name, case in (("0 g", space), ("1 g", earth)):
        d = args.output / name.replace(" ", "")
        s = run_case(case, d, force=True)
        f = s["stream"]["focus"]["d4sigma"]
        vel = s["stream"]["velocity"]
        z = series(vel["z"])
        vz = series(vel["by_fraction"]["all"]["vz_mean"])
        out[name] = dict(z=z, vz=vz, focus=f)
        print(f"{name}: focus standoff {value(f['standoff'])}, diameter {value(f['diameter'])}, "
              f"collision fraction {s['collisions']['collision_fraction']}")

    z, vz0, vz1 = out["0 g"]["z"], out["0 g"]["vz"], out["1 g"]["vz"]
    # Ballistic estimate of the axial velocity gained from gravity: g t, t = z / vz [s].
    gain = 9.81 * (z * 1e-3) / np.where(np.isfinite(vz0) & (vz0 > 0), vz0, np.nan)
    print("\n  z [mm]   vz 0 g [m/s]   vz 1 g [m/s]   difference [mm/s]   g t estimate [mm/s]")
    for zi, a, b, e in zip(z, vz0, vz1, gain):
        print(f"  {zi:6.1f}   {a:12.4f}   {b:12.4f}   {(b - a) * 1e3:17.2f}   {e * 1e3:19.2f}")
    return {k: {"z": v["z"].tolist(), "vz": v["vz"].tolist()} for k, v in out.items()}


if __name__ == "__main__":
    main()
