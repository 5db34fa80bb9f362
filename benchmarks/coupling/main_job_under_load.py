#!/usr/bin/env python
# SPDX-License-Identifier: GPL-3.0-or-later
"""The README's main job (built-in default case: steady gas start, then 10 ms four_way) on a quiet
machine and beside ``--load`` busy processes (``yes > /dev/null``, one per core by default,
started 5 s before the run and stopped after it), each a fresh process, one after the other:

    quiet   the default thread policy (run.threads = 0: the cores other processes leave free)
    loaded  the same, beside the busy processes
    loaded  each fixed count of ``--fixed`` (e.g. 2 1), beside the busy processes

Recorded per run: wall and CPU time (user + system of the run and its threads), the steady gas
start and the coupled stream (summary.json), the wall time at each thread count, and the stream
figures (focus standoff and D4sigma, particles in flight) to show the results do not change.
Ratios are against the quiet run of the same sitting.

    .venv/bin/python benchmarks/coupling/main_job_under_load.py [--end-time 10e-3] [--load 2]
        [--fixed 2 1] [--record benchmarks/coupling/results/main_job_under_load.md]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
sys.path.insert(0, str(ROOT / "src"))


def one_run(out: Path, end_time: float, threads: int, env: dict | None = None) -> dict:
    cmd = [str(Path(sys.executable).parent / "powderstream"), "run", "-o", str(out), "--force", "--threads",
           str(threads), "--end-time", f"{end_time} s"]
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    p = subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
    wall = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    if p.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed with status {p.returncode}")
    s = json.loads((out / "summary.json").read_text())
    run = s["run"]
    setup = run["setup_time"]
    focus = s.get("stream", {}).get("focus", {}).get("d4sigma", {})
    return {"threads_arg": threads, "wall_s": wall,
            "cpu_s": (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime),
            "gas_start_s": _value(setup.get("gas_steady")), "stream_s": _value(run["wall_time"]),
            "thread_wall_time": _per_count(run.get("thread_wall_time")),
            "policy": run.get("threads_policy"), "simd_path": run.get("simd_path"),
            "focus_standoff_mm": _value(focus.get("standoff")), "focus_d4sigma_mm": _value(focus.get("diameter")),
            "in_flight": s.get("mass_balance", {}).get("in_flight")}


def _per_count(rec) -> dict:
    """summary.json's run.thread_wall_time as {thread count: wall time [s]}."""
    if not rec:
        return {}
    return {str(n): t for n, t in zip(rec["threads"], _value(rec["wall_time"]))}


def _value(q):
    if isinstance(q, dict) and "value" in q:
        return q["value"]
    return q


def busy(n: int) -> list[subprocess.Popen]:
    return [subprocess.Popen(["yes"], stdout=subprocess.DEVNULL) for _ in range(n)]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--end-time", type=float, default=10e-3, help="[s] simulated time of each run")
    ap.add_argument("--load", type=int, default=os.cpu_count() or 2, help="busy processes beside the loaded runs")
    ap.add_argument("--fixed", type=int, nargs="*", default=[2, 1], help="fixed thread counts of the loaded runs")
    ap.add_argument("--record", type=Path, default=None)
    a = ap.parse_args()
    from powderstream.simulation.provenance import machine_summary

    machine = machine_summary()
    rows = []
    tmp = Path(tempfile.mkdtemp(prefix="main_job_load_"))
    plan = [("quiet", 0)] + [("loaded", 0)] + [("loaded", n) for n in a.fixed]
    for load, threads in plan:
        procs = busy(a.load) if load == "loaded" else []
        la0 = os.getloadavg()[0]
        try:
            if procs:
                time.sleep(5.0)
            r = one_run(tmp / f"{load}_{threads}", a.end_time, threads)
        finally:
            for p in procs:
                p.kill()
                p.wait()
        r.update(load=load, load_average_start=la0, load_average_end=os.getloadavg()[0])
        rows.append(r)
        print(json.dumps(r), flush=True)
        if load == "loaded":
            time.sleep(20.0)  # the load average and the caches settle before the next run
    quiet = rows[0]["wall_s"]
    lines = ["# The main job quiet and under load: the default thread policy against fixed counts", "",
             "```", "python " + " ".join([str(Path(sys.argv[0]))] + sys.argv[1:]), "```", "",
             f"CPU: {machine['cpu']}; SIMD flags: {' '.join(machine['simd_flags'])}; "
             f"{machine['logical_cores']} logical cores; SIMD path: {rows[0]['simd_path']}.",
             f"Loaded runs: {a.load} `yes > /dev/null` beside the run (started 5 s before it, stopped after it). "
             f"Simulated time {a.end_time * 1e3:g} ms after the steady gas start. Ratios against the quiet run.", "",
             "| load | threads | whole command [s] | / quiet | steady gas start [s] | coupled [s] | CPU [s] | "
             "wall time per thread count [s] | focus standoff / D4σ [mm] | in flight | load avg start/end |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        th = "0 (free cores)" if r["threads_arg"] == 0 else str(r["threads_arg"])
        per = ", ".join(f"{k}: {v:.1f}" for k, v in r["thread_wall_time"].items())
        lines.append(f"| {r['load']} | {th} | {r['wall_s']:.1f} | {r['wall_s'] / quiet:.2f} | "
                     f"{r['gas_start_s']:.1f} | {r['stream_s']:.1f} | {r['cpu_s']:.1f} | {per} | "
                     f"{r['focus_standoff_mm']} / {r['focus_d4sigma_mm']} | {r['in_flight']} | "
                     f"{r['load_average_start']:.2f} / {r['load_average_end']:.2f} |")
    text = "\n".join(lines) + "\n"
    print(text)
    if a.record:
        a.record.write_text(text, encoding="utf-8")
        a.record.with_suffix(".json").write_text(json.dumps({"machine": machine, "rows": rows}, indent=1) + "\n")


if __name__ == "__main__":
    main()
