# SPDX-License-Identifier: GPL-3.0-or-later
"""Verification record of the stream metrics and the analytical model (measured errors).

Re-measures, with the fixed seeds of tests/post, the errors that the tests bound, plus a pull
calibration over many independent samples (too slow for CI), and writes
``benchmarks/post/results/verification.{json,md}`` with the command line:

    PYTHONPATH=src .venv/bin/python benchmarks/post/verify_post.py [--samples 200]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tests"))

from post.synth import ballistic_stream, gaussian_plane, waist_stream  # noqa: E402

from powderstream.post.focus import focus_from_profile, stream_focus  # noqa: E402
from powderstream.post.gaussian_model import FractionSpec, GaussianStreamModel  # noqa: E402
from powderstream.post.metrics import all_plane_stats, catchment_efficiency, plane_stats  # noqa: E402

RHO, SIGMA, T, DEG = 7980.0, 0.4e-3, (0.0, 0.01), math.pi / 180


def gaussian_truth(pc):
    w = 2 * SIGMA
    L = np.sum(pc.mass(RHO) / pc.vz) / 0.01
    return dict(d4sigma=4 * SIGMA, d_1e2=2 * w, fwhm=w * math.sqrt(2 * math.log(2)),
                peak_concentration=2 * L / (math.pi * w * w))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--samples", type=int, default=200)
    a = ap.parse_args()
    out: dict = {"command": " ".join(["PYTHONPATH=src", ".venv/bin/python"] + sys.argv)}

    # 1. one Gaussian plane, N = 40 000 (the seed of tests/post/test_metrics.py)
    pc = gaussian_plane(np.random.default_rng(20261213), 40_000, SIGMA, t_window=T)
    s = plane_stats(pc, 0, RHO, T)
    tr = gaussian_truth(pc)
    g = {}
    for k in tr:
        e = getattr(s, k + "_err")
        g[k] = dict(relative_error=getattr(s, k) / tr[k] - 1, pull=(getattr(s, k) - tr[k]) / e, relative_se=e / tr[k])
    radii = np.array([0.2, 0.5, 1.0, 1.5]) * 1e-3
    c = catchment_efficiency(pc, 0, RHO, radii, T)
    eta = 1 - np.exp(-2 * radii**2 / (2 * SIGMA) ** 2)
    g["catchment"] = dict(radius_mm=(radii * 1e3).tolist(), abs_error=(c["efficiency"] - eta).tolist(),
                          pull=((c["efficiency"] - eta) / c["efficiency_err"]).tolist())
    out["gaussian_plane_N40000"] = g

    # 2. pull calibration over independent samples, N = 5000
    rng = np.random.default_rng(99)
    pulls = {k: [] for k in tr}
    for _ in range(a.samples):
        p = gaussian_plane(rng, 5000, SIGMA, t_window=T)
        st = plane_stats(p, 0, RHO, T)
        t = gaussian_truth(p)
        for k in t:
            pulls[k].append((getattr(st, k) - t[k]) / getattr(st, k + "_err"))
    out["pull_calibration_N5000"] = {k: dict(mean=float(np.mean(v)), std=float(np.std(v, ddof=1)), n=len(v))
                                     for k, v in pulls.items()}

    # 3. focus: refinement bias on the exact caustic, and the Monte-Carlo waist stream
    Z = np.arange(1, 19) * 1e-3
    worst_z, worst_d = 0.0, 0.0
    for zf in np.linspace(11.0e-3, 12.0e-3, 101):
        d = 4 * np.sqrt(0.3e-3**2 + 0.1**2 * (Z - zf) ** 2)
        f = focus_from_profile(Z, d)
        worst_z = max(worst_z, abs(f["standoff"] - zf))
        worst_d = max(worst_d, abs(f["diameter"] / 1.2e-3 - 1))
    w = waist_stream(np.random.default_rng(42), 20_000, Z, z_focus=11.6e-3, sigma0=0.3e-3, theta=0.1)
    f = stream_focus(w, RHO, T)
    out["focus"] = dict(caustic_refinement_worst_standoff_um=worst_z * 1e6, caustic_refinement_worst_diameter_rel=worst_d,
                        mc_standoff_error_um=(f["standoff"] - 11.6e-3) * 1e6, mc_standoff_err_um=f["standoff_err"] * 1e6,
                        mc_diameter_rel_error=f["diameter"] / 1.2e-3 - 1)

    # 4. analytical model vs ballistic Monte-Carlo (D4sigma on 18 planes)
    ds = [50e-6, 85e-6]
    sh = np.array(ds) ** 3 / np.sum(np.array(ds) ** 3)
    fr = [FractionSpec.from_laws(float(sh[j]), sp, ss, polar_law="folded_normal", sigma=1.5 * DEG)
          for j, (sp, ss) in enumerate([(8.0, 0.8), (6.5, 0.7)])]
    res = {}
    for g_ in (0.0, 9.81, 9.81 * 20):
        m = GaussianStreamModel.discrete(jets=3, ring_radius=12e-3 * math.tan(25 * DEG), jet_angle=25 * DEG,
                                         outlet_diameter=1.5e-3, fractions=fr, mass_flow=20e-3 / 60,
                                         gravity=(0, 0, g_))
        mc = ballistic_stream(np.random.default_rng(17), jets=m.jets, diameters=ds, speeds=[8.0, 6.5],
                              speed_std=[0.8, 0.7], polar_law="folded_normal", polar_value=1.5 * DEG, planes_z=Z,
                              n_per_jet=20_000, outlet_diameter=1.5e-3, gravity=(0, 0, g_))
        st = all_plane_stats(mc, RHO, T, fit=False)
        d_mc = np.array([x.d4sigma for x in st])
        e_mc = np.array([x.d4sigma_err for x in st])
        d_m = m.d4sigma(Z)
        fm = m.focus(0, 0.02)
        fs = focus_from_profile(Z, d_mc, e_mc)
        res[f"g={g_:g}"] = dict(max_rel_dev=float(np.max(np.abs(d_mc / d_m - 1))),
                                max_pull=float(np.max(np.abs(d_mc - d_m) / e_mc)),
                                model_focus_mm=fm["standoff"] * 1e3, mc_focus_mm=fs["standoff"] * 1e3,
                                model_focus_d_mm=fm["diameter"] * 1e3, mc_focus_d_mm=fs["diameter"] * 1e3)
    out["model_vs_monte_carlo_d4sigma"] = res

    dst = Path(__file__).parent / "results"
    dst.mkdir(parents=True, exist_ok=True)
    (dst / "verification.json").write_text(json.dumps(out, indent=2) + "\n")
    L = ["# Post-processing verification record", "", f"Command: `{out['command']}`", "",
         "## Axisymmetric Gaussian plane, N = 40 000 (sigma = 0.4 mm, random masses and vz)", "",
         "| figure | relative error | pull (error / reported 1-sigma) | reported relative 1-sigma |", "|---|---|---|---|"]
    for k in tr:
        v = g[k]
        L.append(f"| {k} | {v['relative_error']:+.2e} | {v['pull']:+.2f} | {v['relative_se']:.2e} |")
    L += ["", "Catchment 1 - exp(-2 r^2/w^2): r [mm] " + ", ".join(f"{r:g}" for r in g["catchment"]["radius_mm"])
          + "; absolute errors " + ", ".join(f"{e:+.1e}" for e in g["catchment"]["abs_error"])
          + "; pulls " + ", ".join(f"{p:+.2f}" for p in g["catchment"]["pull"]), "",
          f"## Pull calibration, {a.samples} independent samples of N = 5000", "", "| figure | mean pull | std of pulls |",
          "|---|---|---|"]
    for k, v in out["pull_calibration_N5000"].items():
        L.append(f"| {k} | {v['mean']:+.3f} | {v['std']:.3f} |")
    fo = out["focus"]
    L += ["", "## Focus", "",
          f"- parabolic refinement on the exact caustic (planes 1 mm, b = 3 mm), worst over 101 focus positions: "
          f"standoff {fo['caustic_refinement_worst_standoff_um']:.2f} um, diameter {fo['caustic_refinement_worst_diameter_rel']:.1e}",
          f"- Monte-Carlo waist stream (20 000 particles): standoff error {fo['mc_standoff_error_um']:+.1f} um "
          f"(reported 1-sigma {fo['mc_standoff_err_um']:.1f} um), diameter {fo['mc_diameter_rel_error']:+.2e}", "",
          "## Analytical model vs ballistic Monte-Carlo (3 jets, 60 000 particles, 18 planes)", "",
          "| gravity | max relative D4sigma deviation | max pull | focus model / MC [mm] | focus D4sigma model / MC [mm] |",
          "|---|---|---|---|---|"]
    for k, v in res.items():
        L.append(f"| {k} m/s^2 | {v['max_rel_dev']:.2e} | {v['max_pull']:.2f} | {v['model_focus_mm']:.3f} / "
                 f"{v['mc_focus_mm']:.3f} | {v['model_focus_d_mm']:.4f} / {v['mc_focus_d_mm']:.4f} |")
    (dst / "verification.md").write_text("\n".join(L) + "\n")
    print("\n".join(L))


if __name__ == "__main__":
    main()
