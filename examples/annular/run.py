# SPDX-License-Identifier: GPL-3.0-or-later
"""An annular (continuous-slit) nozzle: the stream it forms, beside the three-jet nozzle's.

    python examples/annular/run.py [--smoke] [--output DIR]

The case runs in ``coupling.mode = "ballistic"`` (no gas; see README.md for why), so the stream
figures are computed here from the plane crossings (add_stream).
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import powderstream as ps
from powderstream.outputs.planes import PlaneCrossings
from powderstream.outputs.summary import quantity, write_summary
from powderstream.post import GaussianStreamModel, stream_summary, write_figures
from powderstream.simulation import run_case

HERE = Path(__file__).resolve().parent


def smoke_settings(case: ps.Case) -> None:
    """A tiny end time (used by CI, tests/test_examples.py)."""
    case.run.end_time = "0.3 ms"
    case.cfd.steady_max_steps = 0
    case.outputs.figures = False
    case.run.threads = 1


def value(q) -> str:
    v = q["value"]
    return "not measured" if v is None else f"{v:.4g} {q['unit']}"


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

    case = ps.Case.load(HERE / "case.toml")
    if args.smoke:
        smoke_settings(case)
    from powderstream.nozzle import Nozzle

    for o in Nozzle.from_case(case).outlets:
        print(f"outlet {o.name}: kind {o.kind}, area {o.area * 1e6:.3g} mm^2, "
              f"gas {o.volumetric_flow * 6e4:.3g} L/min, powder {o.carries_powder}")
    s = run_case(case, args.output, force=True)

    # The analytical model of an annulus is a sum of many Gaussian jets (about half a minute to
    # evaluate): skipped in a smoke run.
    s = add_stream(case, args.output, s, model=not args.smoke)
    stream = s["stream"]
    f = stream["focus"]["d4sigma"]
    print(f"annular nozzle, focus (D4sigma): standoff {value(f['standoff'])}, diameter {value(f['diameter'])}")
    if "analytical_model" in stream:
        m = stream["analytical_model"]["focus"]
        print(f"Gaussian model: standoff {value(m['standoff'])}, diameter {value(m['diameter'])}")
    print(f"collision fraction {s['collisions']['collision_fraction']}")
    return s


if __name__ == "__main__":
    main()
