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
from powderstream.outputs.planes import PlaneCrossings
from powderstream.outputs.summary import quantity, write_summary
from powderstream.post import GaussianStreamModel, stream_summary, write_figures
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


def add_stream(case: ps.Case, out_dir: Path, summary: dict, model: bool = True) -> dict:
    """The stream figures of a run. A coupled run writes them into summary.json itself; a
    ``ballistic`` run does not, so they are computed here from its plane crossings
    (powderstream.post.stream_summary, the same ``stream`` group) over the window a coupled run
    uses: from the transit time of the slowest particles to the last plane (at most the second
    half of the run) to the end. ``model``: add the analytical Gaussian stream model."""
    if "stream" in summary:
        return summary
    pc = PlaneCrossings.load(out_dir / "crossings.h5")
    t_end = float(pc.meta["t_end"])
    v_slow = min(max(f.speed.mean - 2 * f.speed.std, 0.25 * f.speed.mean)
                 for f in case.powder.outlet_bc.fractions)  # [m/s]
    window = (min(float(max(case.plane_positions)) / v_slow, 0.5 * t_end), t_end)  # [s]
    summary["stream_window"] = {"t_start": quantity(window[0], "ms"), "t_end": quantity(window[1], "ms")}
    summary["stream"] = stream_summary(pc, case, window, model=model, injected_mass_flow=case.powder.mass_flow)
    write_summary(out_dir / "summary.json", summary)
    if case.outputs.figures:
        write_figures(out_dir, pc, case.powder.material.density, window,
                      model=GaussianStreamModel.from_case(case) if model else None)
    return summary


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
        runs[name] = add_stream(case, args.output / name, run_case(case, args.output / name, force=True),
                                model=False)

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
