# SPDX-License-Identifier: GPL-3.0-or-later
"""The outlet-BC pipeline end to end: synthetic two-camera images -> outlet BC file -> a run that uses it.

    python examples/bc_pipeline/run.py [--smoke] [--output DIR]

1. render synthetic image pairs for two sieve fractions (45-63 um at 9 m/s, 63-106 um at 7.5 m/s),
   as the two synchronised cameras of the paper's set-up would record them (powderstream bc synth);
2. measure them: traces, pairing, 3-D trajectories, fitted laws per fraction (powderstream bc
   process), written as ``bc.toml`` with ``bc.measurement.toml`` beside it;
3. run case.toml, whose ``powder.outlet_bc = "bc.toml"`` reads that file.

Everything is written into the output folder (case.toml is copied there, next to its bc.toml).
"""

from __future__ import annotations

import argparse
import math
import os
import shutil
from pathlib import Path

import powderstream as ps
from powderstream.bc import SynthConfig, fit_fraction, generate, process_folder, write_outlet_bc
from powderstream.simulation import run_case

HERE = Path(__file__).resolve().parent
#: the synthetic "truth" of each sieve fraction: (d_min [m], d_max [m], mean speed [m/s], polar sigma [deg])
FRACTIONS = ((45e-6, 63e-6, 9.0, 1.5), (63e-6, 106e-6, 7.5, 1.5))


def smoke_settings(case: ps.Case) -> None:
    """A tiny end time (used by CI, tests/test_examples.py)."""
    case.run.end_time = "0.05 ms"
    case.cfd.steady_max_steps = 0
    case.outputs.figures = False
    case.run.threads = 1


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--smoke", action="store_true", default=os.environ.get("POWDERSTREAM_SMOKE") == "1",
                    help="one image pair per fraction and a tiny end time (CI smoke run)")
    ap.add_argument("--output", type=Path, default=HERE / "out", help="results folder")
    args = ap.parse_args(argv)
    out = args.output
    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True)

    # 1. images (one folder per size fraction, the layout `powderstream bc process` reads)
    results, fits = [], []
    for k, (d0, d1, speed, sigma_deg) in enumerate(FRACTIONS):
        folder = out / "images" / f"{d0 * 1e6:.0f}-{d1 * 1e6:.0f}um"
        cfg = SynthConfig(size_fraction=(d0, d1), speed_mean=speed, speed_std=0.1 * speed,
                          polar_value=math.radians(sigma_deg), pairs=1 if args.smoke else 6,
                          traces_per_image=20 if args.smoke else 30, seed=100 + k)
        generate(cfg, folder)
        # 2. measurement
        r = process_folder(folder)
        f = fit_fraction(r, rng_seed=0)
        results.append(r)
        fits.append(f)
        sp = f["speed"].params
        print(f"{folder.name}: {f['n']} trajectories; speed {f['speed'].law} mean {sp['mean']:.3f} m/s "
              f"(truth {speed}), std {sp['std']:.3f} m/s (truth {0.1 * speed:.2f}); "
              f"polar law {f['polar'].law}, azimuth law {f['azimuth'].law}")
    bc_file = out / "bc.toml"
    write_outlet_bc(results, fits, bc_file)
    print(f"wrote {bc_file}")

    # 3. the run, with the case next to its measured BC file
    shutil.copy(HERE / "case.toml", out / "case.toml")
    case = ps.Case.load(out / "case.toml")
    if args.smoke:
        smoke_settings(case)
    for fr in case.powder.outlet_bc.fractions:
        print(f"case outlet BC {fr.d_min * 1e6:.0f}-{fr.d_max * 1e6:.0f} um: speed {fr.speed.law} "
              f"{fr.speed.mean:.3f} +- {fr.speed.std:.3f} m/s, polar {fr.polar_angle.law}")
    s = run_case(case, out / "run", force=True)
    f = s["stream"]["focus"]["d4sigma"]
    print(f"focus with the measured BC: standoff {f['standoff']['value']} mm, diameter {f['diameter']['value']} mm")
    return s


if __name__ == "__main__":
    main()
