#!/usr/bin/env python
# SPDX-License-Identifier: GPL-3.0-or-later
"""Verification record of the coupling (issue 5), written to verification.md + PNG figures:

1. Stokes relaxation in uniform flow vs u_f + (u_p0 - u_f) exp(-t/tau_p): max error per dt and
   the first-order convergence of the explicit exchange;
2. Schiller-Naumann terminal settling velocity: relative error;
3. two-way sanity on the small nozzle case: gas velocity gain along the jets vs mass flow
   (10, 20, 50 g/min) relative to one_way (figure);
4. four-way vs two-way: collision fraction vs mass flow (figure).

    PYTHONPATH=src .venv/bin/python benchmarks/coupling/verify_coupling.py
"""

from __future__ import annotations

import json
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parents[1] / "tests" / "simulation"))

from coupled_helpers import MU, RHO_F, RHO_P, toy_case  # noqa: E402
from test_coupled_case import _jet_gain  # noqa: E402
from test_relaxation import _relax, _terminal  # noqa: E402

from powderstream._core import _common  # noqa: E402
from powderstream.simulation.coupled_run import CoupledSimulation, prepare_output  # noqa: E402


def relaxation():
    d = 20e-6
    tau = RHO_P * d**2 / (18 * MU)
    u_f, u_p0 = np.array([1.0, -2.0, 10.0]), np.array([0.0, 3.0, 0.5])
    rows = []
    for dt in (8e-5, 4e-5, 2e-5, 1e-5):
        t, v = _relax(dt, 3 * tau, d, u_f, u_p0)
        exact = u_f + (u_p0 - u_f) * np.exp(-t / tau)[:, None]
        err = float(np.abs(v - exact).max())
        bound = float(np.abs(u_p0 - u_f).max() * (dt / tau) * (1 + dt / tau) / (2 * math.e))
        rows.append({"dt_s": dt, "dt_over_tau": dt / tau, "max_error_m_s": err, "bound_m_s": bound})
    return {"tau_s": tau, "rows": rows}


def settling():
    from coupled_helpers import make_dem, make_periodic_flow

    from powderstream.coupling import Coupler, schiller_naumann
    from powderstream.simulation.coupled import CoupledStepper

    out = []
    for d in (30e-6, 60e-6, 100e-6):
        flow = make_periodic_flow((0.0, 0.0, 0.0), max_dt=2e-4)
        dem = make_dem([[2e-3] * 3], [[0.0] * 3], [d / 2], gravity=(0, 0, 9.81), h=2e-6, nflight=100)
        st = CoupledStepper(dem, flow, Coupler.from_solver(flow, density=RHO_F, viscosity=MU), mode="one_way")
        vt = _terminal("schiller_naumann", d, 9.81)
        tau = RHO_P * d**2 / (18 * MU) / float(schiller_naumann(RHO_F * vt * d / MU))
        while dem.time < 14 * tau:
            st.step(100)
        v = float(dem.velocities()[0, 2])
        out.append({"d_um": d * 1e6, "v_terminal_sn_m_s": vt, "v_stokes_m_s": _terminal("stokes", d, 9.81),
                    "re_p": RHO_F * vt * d / MU, "simulated_m_s": v, "rel_error": v / vt - 1})
    return out


def nozzle_runs(tmp: Path):
    steady_dir = tmp / "steady"
    steady_dir.mkdir()
    sim = CoupledSimulation(toy_case(), steady_dir, progress=False)
    sim.start_gas()
    steady = steady_dir / "gas_steady.npz"
    sims = {}
    for mode, mf in [("one_way", 20), ("two_way", 10), ("two_way", 20), ("two_way", 50),
                     ("four_way", 10), ("four_way", 20), ("four_way", 50)]:
        out = tmp / f"{mode}_{mf}"
        case = toy_case(coupling__mode=mode, powder__mass_flow=mf / 6e4)
        prepare_output(out, force=True, resume=False)
        s = CoupledSimulation(case, out, progress=False, steady_state=steady)
        s.start_gas()
        s.run(case.run.end_time)
        s.rec.read_dem(s.system)
        sims[(mode, mf)] = (s, s.write_results(status="completed"))
    ref = sims[("one_way", 20)][0]
    gains = {mf: _jet_gain(sims[("two_way", mf)][0], ref) for mf in (10, 20, 50)}
    cf = {(m, mf): sims[(m, mf)][1]["collisions"]["collision_fraction"] for m in ("two_way", "four_way")
          for mf in (10, 20, 50)}
    return gains, cf


def main():
    _common.set_threads(1)
    t0 = time.time()
    rel = relaxation()
    sett = settling()
    with tempfile.TemporaryDirectory() as tmp:
        gains, cf = nozzle_runs(Path(tmp))
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    mfs = [10, 20, 50]
    fig, ax = plt.subplots(1, 2, figsize=(9, 3.6))
    ax[0].plot(mfs, [gains[m] for m in mfs], "o-")
    ax[0].set(xlabel="powder mass flow [g/min]", ylabel="gas speed gain along jets [m/s]",
              title="two_way vs one_way (4 ms)")
    ax[1].plot(mfs, [cf[("four_way", m)] for m in mfs], "o-", label="four_way")
    ax[1].plot(mfs, [cf[("two_way", m)] for m in mfs], "s--", label="two_way")
    ax[1].set(xlabel="powder mass flow [g/min]", ylabel="collision fraction [-]", title="collisions (4 ms)")
    ax[1].legend()
    fig.tight_layout()
    fig.savefig(HERE / "verification_two_four_way.png", dpi=120)
    res = {"command": "PYTHONPATH=src .venv/bin/python benchmarks/coupling/verify_coupling.py",
           "relaxation": rel, "settling": sett, "two_way_gain_m_s": gains,
           "collision_fraction": {f"{m}_{mf}": v for (m, mf), v in cf.items()}, "wall_s": time.time() - t0}
    (HERE / "verification.json").write_text(json.dumps(res, indent=2) + "\n")
    lines = ["# Coupling verification record", "", f"Command: `{res['command']}` (one thread).", "",
             f"## Stokes relaxation (d = 20 um 316L in argon, tau_p = {rel['tau_s'] * 1e3:.3f} ms, 3 tau)", "",
             "| dt [s] | dt/tau | max error [m/s] | bound [m/s] |", "|---|---|---|---|"]
    lines += [f"| {r['dt_s']:.0e} | {r['dt_over_tau']:.2e} | {r['max_error_m_s']:.3e} | {r['bound_m_s']:.3e} |"
              for r in rel["rows"]]
    lines += ["", "## Schiller-Naumann terminal settling (g = 9.81 m/s^2, 14 response times)", "",
              "| d [um] | Re_p | v_t SN [m/s] | v_t Stokes [m/s] | simulated [m/s] | rel. error |",
              "|---|---|---|---|---|---|"]
    lines += [f"| {r['d_um']:.0f} | {r['re_p']:.2f} | {r['v_terminal_sn_m_s']:.5f} | {r['v_stokes_m_s']:.5f} | "
              f"{r['simulated_m_s']:.5f} | {r['rel_error']:.1e} |" for r in sett]
    lines += ["", "## Two-way and four-way on the small nozzle case (tests/simulation/coupled_helpers.toy_case, 4 ms)",
              "", "| mass flow [g/min] | gas gain along jets [m/s] | collision fraction four_way | two_way |",
              "|---|---|---|---|"]
    lines += [f"| {m} | {gains[m]:.4f} | {cf[('four_way', m)]:.4f} | {cf[('two_way', m)]:.4f} |" for m in mfs]
    lines += ["", "![two-way gain and collision fraction](verification_two_four_way.png)", "",
              f"Wall time of this script: {res['wall_s']:.0f} s.", ""]
    (HERE / "verification.md").write_text("\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
