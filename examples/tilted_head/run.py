# SPDX-License-Identifier: GPL-3.0-or-later
"""A head tilted by 45 deg: how far gravity pulls the powder stream sideways (the sag).

    python examples/tilted_head/run.py [--smoke] [--output DIR]

Runs the case twice with the same seed: tilted (case.toml, head.tilt = 45 deg) and upright
(head.tilt = 0). Same seed means the same particles leave the nozzle at the same times with the same
velocities, so the difference of the two streams is the effect of the tilt, with far less
statistical noise than either stream's own scatter (common random numbers). The simulated
centroid shift is plotted against the analytical Gaussian stream model's ballistic prediction.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import numpy as np

import powderstream as ps
from powderstream.post import GaussianStreamModel
from powderstream.simulation import run_case

HERE = Path(__file__).resolve().parent


def smoke_settings(case: ps.Case) -> None:
    """A tiny end time (used by CI, tests/test_examples.py)."""
    case.run.end_time = "0.05 ms"
    case.cfd.steady_max_steps = 0
    case.outputs.figures = False
    case.run.threads = 1


def centroid_x(summary: dict) -> tuple[np.ndarray, np.ndarray]:
    """Plane standoffs [mm] and the stream's centroid x [mm] from a run summary (NaN if unmeasured)."""
    planes = summary["stream"]["planes"]
    z = np.array(planes["z"]["value"], dtype=float)
    cx = np.array([np.nan if v is None else v for v in planes["centroid_x"]["value"]], dtype=float)
    return z, cx


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--smoke", action="store_true", default=os.environ.get("POWDERSTREAM_SMOKE") == "1",
                    help="tiny end time (CI smoke run)")
    ap.add_argument("--output", type=Path, default=HERE / "out", help="results folder")
    args = ap.parse_args(argv)

    tilted = ps.Case.load(HERE / "case.toml")
    if args.smoke:
        smoke_settings(tilted)
    upright = tilted.model_copy(deep=True)
    upright.head.tilt = 0.0
    print(f"gravity in the nozzle frame [m/s^2]: tilted {tilted.head.gravity_vector}, "
          f"upright {upright.head.gravity_vector}")

    runs = {}
    for name, case in (("upright", upright), ("tilted", tilted)):
        runs[name] = run_case(case, args.output / name, force=True)

    z, cx_up = centroid_x(runs["upright"])
    _, cx_tilt = centroid_x(runs["tilted"])
    shift = cx_tilt - cx_up  # [mm] simulated sag, paired by the common seed
    # The analytical model: ballistic flight with each case's gravity vector, no drag.
    zm = z * 1e-3
    model = (GaussianStreamModel.from_case(tilted).moments(zm)["centroid"][:, 0]
             - GaussianStreamModel.from_case(upright).moments(zm)["centroid"][:, 0]) * 1e3  # [mm]
    print("\n  z [mm]   sag simulated [um]   sag ballistic model [um]")
    for zi, s, m in zip(z, shift, model):
        print(f"  {zi:6.1f}   {s * 1e3:18.2f}   {m * 1e3:22.2f}")

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(z, shift * 1e3, "o-", label="simulated (tilted - upright, same seed)")
    ax.plot(z, model * 1e3, "k--", label="ballistic Gaussian model")
    ax.set_xlabel("standoff z [mm]")
    ax.set_ylabel("centroid shift along x [um]")
    ax.set_title(f"stream sag, head tilted {np.degrees(tilted.head.tilt):.0f} deg")
    ax.legend()
    fig.tight_layout()
    png = args.output / "sag.png"
    fig.savefig(png, dpi=120)
    print(f"\nfigure: {png}")
    return {"z_mm": z.tolist(), "sag_mm": shift.tolist(), "model_mm": model.tolist()}


if __name__ == "__main__":
    main()
