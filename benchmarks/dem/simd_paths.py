# SPDX-License-Identifier: GPL-3.0-or-later
"""The DEM on each SIMD path of one build: every path this CPU runs (``POWDERSTREAM_SIMD``), one
thread, in interleaved rounds (the order of the paths reversed every other round), on

* the contact bed of ``contact_bed.py`` (50,000 spheres, Hertz-Mindlin with friction and damping,
  ~2.6 contacts per particle, 2000 global steps from the same settled state): the batched contact
  pass, whose contact law is vectorised over the touching pairs;
* the dilute lattice of ``peers_throughput.py`` (8000 spheres, Hertz-Mindlin, no contact, its
  skin of 10 um): the global step without contacts (kick, drift, the lists' distance test and
  their rebuilds).

Per path: particle-steps/s (best of the rounds), the median over the rounds of the path's rate
over the baseline path's in the same round, and whether the end state has the bits of the
baseline path's (SHA-256 of positions, velocities and angular velocities, in id order).

    cd benchmarks/dem && ../../.venv/bin/python simd_paths.py [--rounds 5] [--tag T]
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from _common import HERE, git_rev, write

import contact_bed


def state_hash(x: np.ndarray, v: np.ndarray, w: np.ndarray) -> str:
    h = hashlib.sha256()
    for a in (x, v, w):
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()


def lattice_worker(steps: int) -> None:
    """One timed lattice run in this process (its path), printed as JSON."""
    from peers_throughput import lattice

    from powderstream._core import _common as core_common
    from powderstream._core import simd_path

    core_common.set_threads(1)
    s = lattice("hertz_mindlin")
    s.advance_steps(100, multirate=False)  # warm-up: the first list build, pages, caches
    r0 = s.stats()["rebuilds"]
    t = time.perf_counter()
    s.advance_steps(steps, multirate=False)
    wall = time.perf_counter() - t
    o = np.argsort(s.ids())
    print(json.dumps({"path": simd_path(), "particle_steps_per_s": s.n * steps / wall, "wall_s": wall,
                      "rebuilds": s.stats()["rebuilds"] - r0,
                      "hash": state_hash(s.positions()[o], s.velocities()[o], s.angular_velocities()[o])}))


def lattice_run(path: str, steps: int) -> dict:
    env = {**os.environ, "POWDERSTREAM_SIMD": path}
    out = subprocess.run([sys.executable, str(Path(__file__).resolve()), "--lattice-worker", str(steps)],
                         capture_output=True, text=True, env=env, timeout=1800, cwd=HERE)
    if out.returncode:
        raise SystemExit(f"lattice on {path}: {out.stderr[-1500:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def bed_run(path: str, state: Path, steps: int) -> dict:
    r = contact_bed.ours(state, steps, 1, f"path_{path}", None, env_extra={"POWDERSTREAM_SIMD": path})
    if "error" in r:
        raise SystemExit(f"contact bed on {path}: {r['error']}")
    e = np.load(r["end"])
    r["hash"] = state_hash(e["x"], e["v"], e["w"])
    return r


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--bed-steps", type=int, default=2000)
    ap.add_argument("--lattice-steps", type=int, default=5000)
    ap.add_argument("--work", type=Path, default=Path("/tmp/powderstream_contact_bed"))
    ap.add_argument("--tag", default="")
    ap.add_argument("--md-from", type=Path, default=None, help="only render the record of this JSON again")
    ap.add_argument("--lattice-worker", type=int, default=None, help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.md_from is not None:
        data = json.loads(a.md_from.read_text())
        md = f"# {a.md_from.stem}\n\nCommand: `{data['command']}`\n\nMachine: {data['machine']}\n\n{table(data)}\n"
        a.md_from.with_suffix(".md").write_text(md)
        return
    if a.lattice_worker is not None:
        lattice_worker(a.lattice_worker)
        return
    from powderstream import _core  # (sets the package's OpenMP wait default, which the workers inherit)

    p = _core.simd_paths()
    paths = [x for x in p["built"] if x in p["supported"]]
    if len(paths) < 2:
        raise SystemExit(f"this CPU runs one path only ({paths}): nothing to compare")
    a.work.mkdir(parents=True, exist_ok=True)
    b = contact_bed.bed(50000, 75e-6, 1, a.work, 3.7)
    state = a.work / "contact_bed_state.npz"
    np.savez(state, x=b["x"], v=b["v"], w=b["w"], r=b["r"], L=b["L"])
    runs: dict = {"bed": {x: [] for x in paths}, "lattice": {x: [] for x in paths}}
    for rnd in range(a.rounds):
        order = paths if rnd % 2 == 0 else paths[::-1]
        for path in order:
            runs["bed"][path].append(bed_run(path, state, a.bed_steps))
            runs["lattice"][path].append(lattice_run(path, a.lattice_steps))
            print(rnd, path, f"bed {runs['bed'][path][-1]['particle_steps_per_s']:.3g}",
                  f"lattice {runs['lattice'][path][-1]['particle_steps_per_s']:.3g}", flush=True)
    data = {"git": git_rev(), "paths": paths, "built": p["built"], "supported": p["supported"], "rounds_n": a.rounds,
            "omp_wait": _core.wait_policy(), "load_end": os.getloadavg(),
            "rounds": {f"{kernel}_{path}": [{k: r[k] for k in ("particle_steps_per_s", "wall_s", "hash")} for r in by[path]]
                       for kernel, by in runs.items() for path in paths}}
    write("simd_paths" + (f"_{a.tag}" if a.tag else ""), data, table(data))


def table(data: dict) -> str:
    paths, R = data["paths"], data["rounds"]
    lines = [f"Build: git {data['git']}, one installation carrying {', '.join(data['built'])}; CPU supports "
             f"{', '.join(data['supported'])}. One thread, {data['rounds_n']} rounds, the paths' order reversed every "
             f"other round; OMP wait: {data['omp_wait']}.", "",
             "| kernel | path | particle-steps/s (best) | per round | best / baseline's best | / baseline path, median "
             "of the rounds | same bits as baseline |", "|---|---|---|---|---|---|---|"]
    for kernel in ("bed", "lattice"):
        base = R[f"{kernel}_baseline"]
        for path in paths:
            rs = R[f"{kernel}_{path}"]
            rates = [r["particle_steps_per_s"] for r in rs]
            best = max(rates) / max(q["particle_steps_per_s"] for q in base)
            ratio = statistics.median(r["particle_steps_per_s"] / q["particle_steps_per_s"] for r, q in zip(rs, base))
            same = all(r["hash"] == base[0]["hash"] for r in rs)
            lines.append(f"| {kernel} | {path} | {max(rates):.3g} | {', '.join(f'{x:.3g}' for x in rates)} | "
                         f"{best:.2f} | {ratio:.2f} | {'yes' if same else '**no**'} |")
    lines += ["", "bed: the contact bed of contact_bed.py, 2000 steps of 2e-9 s from its settled state (the first "
              "step, with the set-up, untimed); lattice: 8000 spheres of peers_throughput.py, Hertz-Mindlin, "
              "no contact, 5000 steps of 1e-8 s after 100 untimed, the lists rebuilt as they expire. Load average at "
              f"the end: {tuple(round(x, 2) for x in data['load_end'])}."]
    return "\n".join(lines)


if __name__ == "__main__":
    main()
