#!/usr/bin/env python
# SPDX-License-Identifier: GPL-3.0-or-later
"""OpenMP wait policy, each policy in a fresh process (the OpenMP runtime reads its settings once,
when it loads), on a quiet machine and under load (``--load`` busy loops, ``yes >/dev/null``,
beside the run). Two jobs:

* ``--job short`` (default): one short coupled run (the default nozzle on a graded grid: a steady
  gas start of ``--steady-steps`` PISO steps, then ``--time`` of four-way coupled stream, two
  threads) with ACTIVE, PASSIVE, a bounded spin count and libgomp's own default;
* ``--job main``: the README's main job (``powderstream run`` of the built-in default case, its
  steady gas start, then ``--end-time`` of coupled stream) with the package's default thread count
  (``--threads 0``: the cores other processes leave free), the policies in ``--rounds`` rounds,
  every other round in the reverse order, the ratios taken within a round.

Wall time and the run's CPU time (all its threads) are recorded, and each as a ratio to PASSIVE in
the same sitting (block or round).

    .venv/bin/python benchmarks/build/wait_policy.py [--steady-steps 300] [--time 3e-4] [--load 2]
        [--record benchmarks/build/results/wait_policy.md]
    .venv/bin/python benchmarks/build/wait_policy.py --job main --end-time 2e-3 --rounds 3
        --policies PASSIVE "GOMP_SPINCOUNT=3000 (default)" --record benchmarks/build/results/wait_policy_main_job.md
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shlex
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from powderstream._core import SPIN_COUNT  # (loads no compiled code)

HERE = Path(__file__).resolve().parent
DEFAULT = f"GOMP_SPINCOUNT={SPIN_COUNT} (default)"
sys.path.insert(0, str(HERE.parent / "coupling"))
from main_job_under_load import one_run  # noqa: E402  (the main job, its phases and figures)

#: name -> environment of the run (the package sets its bounded spin only where neither variable
#: is set: the run's environment is cleared of both first)
POLICIES = {
    DEFAULT: {},
    "PASSIVE": {"OMP_WAIT_POLICY": "PASSIVE"},
    "ACTIVE": {"OMP_WAIT_POLICY": "ACTIVE"},
    "GOMP_SPINCOUNT=10000": {"GOMP_SPINCOUNT": "10000"},
    "GOMP_SPINCOUNT=30000": {"GOMP_SPINCOUNT": "30000"},
    "libgomp default (GOMP_SPINCOUNT=300000)": {"GOMP_SPINCOUNT": "300000"},
}
SHORT_POLICIES = ["PASSIVE", DEFAULT, "ACTIVE", "GOMP_SPINCOUNT=10000",
                  "libgomp default (GOMP_SPINCOUNT=300000)"]

_RUN = r"""
import json, sys, time
from powderstream.case import Case
from powderstream.simulation import Simulation
from powderstream.simulation.output_folder import prepare_output
steady_steps, end_time, threads, out = int(sys.argv[1]), float(sys.argv[2]), int(sys.argv[3]), sys.argv[4]
d = Case.default().model_dump()
d["domain"]["grid"].update(spacing=0.37e-3, grading="graded", coarse_spacing=1e-3, growth=1.2)
d["cfd"].update(steady_max_steps=steady_steps, steady_tolerance=1e-5, steady_start_coarsening=1.0)
d["run"].update(end_time=end_time, threads=threads)
d["outputs"].update(checkpoint_interval=1.0, figures=False, snapshot_interval=1.0, field_interval=1.0)
case = Case.model_validate(d)
prepare_output(out, force=True, resume=False)
sim = Simulation.from_case(case, out, progress=False)
t0 = time.perf_counter()
sim.start()
t1 = time.perf_counter()
sim.run(end_time)
t2 = time.perf_counter()
from powderstream import _core
print(json.dumps({"gas_start_s": t1 - t0, "stream_s": t2 - t1, "cells": int(sim.scene.flow.grid.cells), "simd_path": _core.simd_path(),
                  "wait": _core.wait_policy()}))
"""


def _clean_env(env_extra: dict) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("OMP_WAIT_POLICY", "GOMP_SPINCOUNT")}
    env.update(env_extra)
    return env


def run_one(env_extra: dict, args) -> dict:
    """The short job: wall and CPU time, its two phases, the grid and the wait settings it ran with."""
    with tempfile.TemporaryDirectory(prefix="wait_policy_") as out:
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        t = time.perf_counter()
        r = subprocess.run([sys.executable, "-c", _RUN, str(args.steady_steps), str(args.time), str(args.threads), out],
                           capture_output=True, text=True, env=_clean_env(env_extra))
        wall = time.perf_counter() - t
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if r.returncode != 0:
        raise SystemExit(f"run failed ({env_extra}):\n{r.stderr[-3000:]}")
    info = json.loads(r.stdout.strip().splitlines()[-1])
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return {"wall_s": wall, "cpu_s": cpu, **info}


def run_main(env_extra: dict, args) -> dict:
    """The README's main job (`powderstream run`, the built-in default case; the run of
    main_job_under_load.py), and the wait settings it ran with (run.json)."""
    with tempfile.TemporaryDirectory(prefix="wait_policy_") as tmp:
        out = Path(tmp) / "out"
        res = one_run(out, args.end_time, args.threads, env=_clean_env(env_extra))
        res["wait"] = json.loads((out / "run.json").read_text())["parts"][-1].get("omp_wait")
    return res


def start_load(n: int) -> list[subprocess.Popen]:
    procs = [subprocess.Popen(["yes"], stdout=subprocess.DEVNULL) for _ in range(n)]
    if procs:
        time.sleep(5.0)  # (the thread policy's first measurement then sees them)
    return procs


def stop_load(procs: list[subprocess.Popen]) -> None:
    for p in procs:
        p.terminate()
    for p in procs:
        p.wait()


def machine() -> dict:
    from powderstream.simulation.provenance import machine_summary

    m = machine_summary()
    return {"cpu": m["cpu"], "simd_flags": m["simd_flags"], "cores": m["logical_cores"],
            "uptime": subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()}


def _median(xs: list[float]) -> float:
    xs = sorted(xs)
    n = len(xs)
    return xs[n // 2] if n % 2 else 0.5 * (xs[n // 2 - 1] + xs[n // 2])


def _fmt(x, digits: int) -> str:
    return "-" if x is None else f"{x:.{digits}f}"


def short_table(rows: list[dict], args) -> list[str]:
    lines = [f"Run: the default nozzle, graded 0.37 mm / 1 mm grid ({rows[0]['cells']} cells), steady gas start of at most {args.steady_steps} PISO steps (tolerance 1e-5) "
             f"then {args.time * 1e3:g} ms of four-way coupled stream, {args.threads} threads; loaded: "
             f"{args.load} `yes >/dev/null` beside it. CPU = the run's user + system time (all threads). "
             "Ratios against PASSIVE in the same block.", "",
             "| load | policy | wall [s] | CPU [s] | wall / PASSIVE | CPU / PASSIVE | gas start [s] | stream [s] |",
             "|---|---|---|---|---|---|---|---|"]
    for loaded in (False, True):
        block = [r for r in rows if r["loaded"] == loaded]
        if not block:
            continue
        ref = next((r for r in block if r["policy"].startswith("PASSIVE")), block[0])
        for r in block:
            lines.append(f"| {'loaded' if loaded else 'quiet'} | {r['policy']} | {r['wall_s']:.1f} | {r['cpu_s']:.1f} | "
                         f"{r['wall_s'] / ref['wall_s']:.2f} | {r['cpu_s'] / ref['cpu_s']:.2f} | "
                         f"{r['gas_start_s']:.1f} | {r['stream_s']:.1f} |")
    return lines


def main_table(rows: list[dict], args) -> list[str]:
    lines = [f"Run: `powderstream run` of the built-in default case (its steady gas start, then "
             f"{args.end_time * 1e3:g} ms of four-way coupled stream), `--threads {args.threads}`"
             f"{' (the cores other processes leave free)' if args.threads == 0 else ''}; loaded: {args.load} "
             "`yes >/dev/null` beside it (started 5 s before the run). CPU = the run's user + system time (all "
             "threads). Each round runs every policy once, every other round in the reverse order; "
             "the ratios are taken within a round.", "",
             "| load | round | policy | wall [s] | CPU [s] | wall / PASSIVE | gas start [s] | stream [s] | wall per thread count [s] | focus standoff / D4σ [mm] | in flight |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    summary = ["", "| load | policy | wall / PASSIVE: median of the rounds (each round) | CPU / PASSIVE: median | best wall [s] |",
               "|---|---|---|---|---|"]
    for loaded in (False, True):
        block = [r for r in rows if r["loaded"] == loaded]
        if not block:
            continue
        ratios: dict[str, list[tuple[float, float]]] = {}
        for rnd in sorted({r["round"] for r in block}):
            here = [r for r in block if r["round"] == rnd]
            ref = next((r for r in here if r["policy"] == "PASSIVE"), None)
            for r in here:
                rw = r["wall_s"] / ref["wall_s"] if ref else float("nan")
                rc = r["cpu_s"] / ref["cpu_s"] if ref else float("nan")
                ratios.setdefault(r["policy"], []).append((rw, rc))
                per = ", ".join(f"{n}: {x:.1f}" for n, x in r["thread_wall_time"].items())
                lines.append(f"| {'loaded' if loaded else 'quiet'} | {rnd} | {r['policy']} | {r['wall_s']:.1f} | {r['cpu_s']:.1f} | "
                             f"{rw:.3f} | {r['gas_start_s']:.1f} | {r['stream_s']:.1f} | {per} | "
                             f"{_fmt(r['focus_standoff_mm'], 5)} / {_fmt(r['focus_d4sigma_mm'], 6)} | {r['in_flight']} |")
        for pol, rs in ratios.items():
            best = min(r["wall_s"] for r in block if r["policy"] == pol)
            summary.append(f"| {'loaded' if loaded else 'quiet'} | {pol} | {_median([w for w, _ in rs]):.3f} "
                           f"({', '.join(f'{w:.3f}' for w, _ in rs)}) | {_median([c for _, c in rs]):.3f} | {best:.1f} |")
    return lines + summary


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--job", choices=("short", "main"), default="short")
    ap.add_argument("--steady-steps", type=int, default=300, help="short job: PISO steps of the steady gas start")
    ap.add_argument("--time", type=float, default=3e-4, help="short job: coupled stream time after the start [s]")
    ap.add_argument("--end-time", type=float, default=2e-3, help="main job: simulated coupled time [s]")
    ap.add_argument("--threads", type=int, default=None, help="thread count (default: 2 short, 0 main)")
    ap.add_argument("--rounds", type=int, default=1, help="main job: rounds of every policy")
    ap.add_argument("--load", type=int, default=2, help="busy loops beside the loaded runs (0: no loaded block)")
    ap.add_argument("--policies", nargs="*", default=None, help="subset of: " + "; ".join(POLICIES))
    ap.add_argument("--record", type=Path, default=None, help="write the markdown record here")
    ap.add_argument("--rows", type=Path, default=None,
                    help="render the record from the JSON lines a run printed (no measurement)")
    args = ap.parse_args()
    if args.threads is None:
        args.threads = 2 if args.job == "short" else 0
    policies = args.policies or (SHORT_POLICIES if args.job == "short" else ["PASSIVE", DEFAULT])
    unknown = [p for p in policies if p not in POLICIES]
    if unknown:
        raise SystemExit(f"--policies: unknown {unknown}; accepted: {list(POLICIES)}")
    m0 = machine()
    rows = [json.loads(x) for x in args.rows.read_text().splitlines() if x.startswith("{")] if args.rows else []
    blocks = () if args.rows else ((False, True) if args.load else (False,))
    for loaded in blocks:
        procs = start_load(args.load) if loaded else []
        try:
            for rnd in range(args.rounds if args.job == "main" else 1):
                for name in (policies if rnd % 2 == 0 else policies[::-1]):
                    res = (run_main if args.job == "main" else run_one)(POLICIES[name], args)
                    res.update(policy=name, loaded=loaded, round=rnd, load_avg=os.getloadavg())
                    rows.append(res)
                    print(json.dumps(res), flush=True)
        finally:
            stop_load(procs)
    m1 = machine()
    title = ("a short coupled run" if args.job == "short" else "the main job") + ", quiet and under load"
    lines = [f"# OpenMP wait policy: {title}", "",
             "```", shlex.join(["python", *sys.argv]), "```", "",
             f"CPU: {m0['cpu']}; SIMD flags: {' '.join(m0['simd_flags'])}; {m0['cores']} logical cores; "
             f"SIMD path: {rows[0]['simd_path']}.", f"Load at start: `{m0['uptime']}`; at end: `{m1['uptime']}`.", ""]
    lines += short_table(rows, args) if args.job == "short" else main_table(rows, args)
    text = "\n".join(lines) + "\n"
    print(text)
    if args.record:
        args.record.parent.mkdir(parents=True, exist_ok=True)
        args.record.write_text(text)


if __name__ == "__main__":
    main()
