# SPDX-License-Identifier: GPL-3.0-or-later
"""Verification record of the gas solver (the slow figures behind tests/cfd): lid-driven cavity
on 129^2 at Re 100 and 1000 against Ghia, Ghia & Shin (1982), plane Poiseuille (force- and
pressure-driven) and the square duct convergence, Taylor-Green spatial order.

Writes benchmarks/cfd/results/verification.json and .md. Run:
    PYTHONPATH=src .venv/bin/python benchmarks/cfd/verify.py
"""

from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "src"))

from powderstream._core import _common  # noqa: E402
from powderstream.cfd import verification as V  # noqa: E402


def main() -> None:
    _common.set_threads(1)
    rec = {"command": "PYTHONPATH=src .venv/bin/python benchmarks/cfd/verify.py", "cavity": {}}
    for re_ in (100, 1000):
        t0 = time.perf_counter()
        s = V.cavity(129, re_, tolerance=1e-7, max_steps=400000)
        err = V.cavity_errors(s, re_)
        rec["cavity"][f"Re{re_}_129"] = dict(err, steps=s.steps, converged=s.steady_result.converged,
                                              wall_s=time.perf_counter() - t0)
        print(re_, rec["cavity"][f"Re{re_}_129"], flush=True)
    for drv in ("force", "pressure"):
        e = [V.channel_profile_error(n, drv)[0] for n in (8, 16, 32)]
        rec[f"poiseuille_{drv}"] = {"n": [8, 16, 32], "max_rel_error": e,
                                    "order": [math.log2(e[i] / e[i + 1]) for i in range(2)]}
    e = [V.taylor_green_error(n, dt=0.0025) for n in (16, 32, 64, 128)]
    rec["taylor_green"] = {"n": [16, 32, 64, 128], "max_error_u": e, "order": [math.log2(e[i] / e[i + 1]) for i in range(3)]}
    out = ROOT / "benchmarks/cfd/results"
    out.mkdir(parents=True, exist_ok=True)
    (out / "verification.json").write_text(json.dumps(rec, indent=2))
    lines = ["# Gas solver verification record", "", f"Command: `{rec['command']}`", "",
             "| case | RMS u | RMS v | max u | max v | steps |", "|---|---|---|---|---|---|"]
    for k, r in rec["cavity"].items():
        lines.append(f"| cavity {k} vs Ghia et al. 1982 | {r['rms_u']:.2e} | {r['rms_v']:.2e} | {r['max_u']:.2e} | "
                     f"{r['max_v']:.2e} | {r['steps']} |")
    for k in ("poiseuille_force", "poiseuille_pressure", "taylor_green"):
        r = rec[k]
        errs = r.get("max_rel_error", r.get("max_error_u"))
        lines.append(f"\n{k}: n = {r['n']}, errors = {[f'{x:.3e}' for x in errs]}, observed orders = "
                     f"{[round(o, 3) for o in r['order']]}")
    (out / "verification.md").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
