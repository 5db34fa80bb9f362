#!/usr/bin/env python
# SPDX-License-Identifier: GPL-3.0-or-later
"""The gas solver's kernels per instruction set: the momentum sweep (van Leer limited), the face
forces, the pressure right-hand side, the velocity correction and the pressure solve (its CG
operator passes, vector passes and V-cycle), in GB/s against the one-core STREAM bandwidth and
as ratios between builds, all measured in one run.

Builds, each compiled here from its sources with ``-O3 -ffp-contract=off -fno-trapping-math -fopenmp`` (the
product's flags, kernels_simd.cpp driving the solver's own flow.cpp and poisson.cpp):
  new/avx2      this tree, ``-march=x86-64-v3`` (AVX2 + FMA: the avx2 path of the product)
  new/baseline  this tree, ``-march=x86-64`` (SSE2: the baseline path)
  old/avx2      ``--base`` commit (default d03c92e, before the kernels were vectorised), x86-64-v3
  old/baseline  the same commit, x86-64
  (and new/avx512, old/avx512 with ``--avx512`` where the CPU has AVX-512)
Cases: the default nozzle's gas flow (the default case's grid, state after ``--warm`` steps from
rest, written once by this script) and the lid-driven cube (``--cavity`` N^3, Re 1000, van
Leer). Each binary runs on one thread (OMP_NUM_THREADS=1); times are the thread's CPU time per
step of each phase, best of the driver's sittings, best over ``--rounds`` rounds in which the
builds run alternately (a change of machine load hits all of them). STREAM
(``/work/shared/peers/roofline/stream.c`` or ``--stream``, gcc -O3 -fopenmp, 1 thread) runs in
the same run; its triad rate is the bandwidth of reference.

Byte model (what a kernel must move, counted as STREAM counts: each array element read or
written once, no write-allocate):
  momentum sweep, per solved face: u of the own component, the two transverse components
  (transport velocities), u^n/dt + f, 1/a_P read, U~ written: 6 x 8 = 48 B (the flags of the
  runs with mirror faces, 1 B, not counted); per face it copies (fixed, free, duplicate): 16 B.
  face forces, per face: u^n and the cell force read, u^n/dt + f written, flag: 25 B.
  right-hand side, per cell: U~ of three faces, the solid flag, b written: 33 B.
  correction, per face: U~, p, 1/a_P, flag read, u written: 33 B (3 per step).
Each build's final fields are hashed: equal hashes = the same bits from both instruction sets.

    .venv/bin/python benchmarks/cfd/kernels_simd.py [--base d03c92e] [--rounds 2] [--avx512]
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
DRIVER = HERE / "kernels_simd.cpp"
# the product's arithmetic flags (CMakeLists.txt: POWDERSTREAM_CXX_FLAGS less the warnings)
PRODUCT_FLAGS = ["-O3", "-ffp-contract=off", "-fno-trapping-math"]
MARCH = {"baseline": "-march=x86-64", "avx2": "-march=x86-64-v3", "avx512": "-march=x86-64-v4"}
BYTES = {"momentum": None, "face_forces": 25, "rhs": 33, "correct": 33}


def sh(cmd, **kw) -> str:
    return subprocess.run(cmd, check=True, capture_output=True, text=True, **kw).stdout


def cpu_info() -> dict:
    model, flags = "", ""
    for line in Path("/proc/cpuinfo").read_text().splitlines():
        if line.startswith("model name") and not model:
            model = line.split(":", 1)[1].strip()
        if line.startswith("flags") and not flags:
            flags = line.split(":", 1)[1]
    simd = [f for f in ("sse2", "avx", "avx2", "fma", "avx512f", "avx512vl") if f in flags.split()]
    return {"cpu": model, "simd_flags": simd, "cores": os.cpu_count(), "uptime": sh(["uptime"]).strip(),
            "compiler": sh(["g++", "--version"]).splitlines()[0]}


def sources(base: str, cache: Path) -> dict[str, Path]:
    """The source trees: this one, and the base commit's cpp/ extracted from git."""
    old = cache / f"src-{base}"
    if not (old / "cpp" / "cfd" / "flow.cpp").exists():
        old.mkdir(parents=True, exist_ok=True)
        tar = subprocess.run(["git", "-C", str(ROOT), "archive", base, "cpp"], check=True, capture_output=True).stdout
        subprocess.run(["tar", "-x", "-C", str(old)], input=tar, check=True)
    return {"new": ROOT, "old": old}


def build(src: Path, isa: str, cache: Path) -> Path:
    files = [DRIVER, src / "cpp/cfd/flow.cpp", src / "cpp/cfd/poisson.cpp"]
    h = hashlib.sha256((MARCH[isa] + " ".join(PRODUCT_FLAGS)).encode())
    for f in files + sorted((src / "cpp/cfd").glob("*.hpp")) + sorted((src / "cpp/common").glob("*.hpp")):
        h.update(f.read_bytes())
    exe = cache / f"kernels-{h.hexdigest()[:16]}"
    if not exe.exists():
        print(f"compiling {src} {isa} ...", flush=True)
        sh(["g++", "-std=c++20", *PRODUCT_FLAGS, MARCH[isa], "-fopenmp", f"-I{src / 'cpp'}",
            *map(str, files), "-o", str(exe)])
    return exe


def nozzle_state(cache: Path, warm: int) -> Path:
    """The default case's gas flow after `warm` steps from rest, in the driver's layout."""
    path = cache / f"nozzle-state-{warm}.bin"
    if path.exists():
        return path
    from powderstream._core import _common
    from powderstream.case import Case
    from powderstream.cfd import FlowSolver
    from powderstream.cfd.solver import _KIND, CONVECTION, SIDES

    _common.set_threads(1)
    s = FlowSolver.from_case(Case.model_validate({}))
    print(f"nozzle state: {s.grid.nx} x {s.grid.ny} x {s.grid.nz}, {warm} steps ...", flush=True)
    for _ in range(warm):
        s.step()
    g, f, p = s.grid, s._flow, s.params
    with open(path, "wb") as out:
        out.write(np.array([g.nx, g.ny, g.nz], np.int32).tobytes())
        for a in (g.x_faces, g.y_faces, g.z_faces):
            out.write(np.asarray(a, np.float64).tobytes())
        out.write(np.array(g.periodic, np.int32).tobytes())
        out.write(np.array([_KIND[s.boundaries[x]] for x in SIDES], np.int32).tobytes())
        out.write(np.array([s.wall_velocity[x] for x in SIDES], np.float64).tobytes())
        prm = [p.nu, p.courant, p.max_dt, p.correctors, p.p_tol, p.p_rel_tol, p.p_max_iter, *p.p0,
               p.speed_limit, CONVECTION[s.convection], f.current_dt]
        out.write(np.array(prm, np.float64).tobytes())
        out.write(np.ascontiguousarray(s.solid, np.uint8).tobytes())
        for name in ("u", "v", "w", "p"):
            out.write(np.ascontiguousarray(f.raw(name), np.float64).tobytes())
    return path


def stream(src: Path, cache: Path) -> dict:
    exe = cache / "stream"
    if not exe.exists():
        sh(["gcc", "-O3", "-fopenmp", str(src), "-o", str(exe)])
    line = sh([str(exe)], env={**os.environ, "OMP_NUM_THREADS": "1"}).strip()
    w = line.split()
    return {"line": line, "copy_GBs": float(w[w.index("copy") + 1]), "triad_GBs": float(w[w.index("triad") + 1])}


def gbs(r: dict) -> dict:
    """GB/s of the kernels of one driver result (byte model in the module docstring)."""
    t = r["seconds_per_step"]
    faces = r["faces_solved"] + r["faces_other"]
    out = {"momentum": (48 * r["faces_solved"] + 16 * r["faces_other"]) * r["sweeps_per_step"] / t["momentum"] / 1e9,
           "face_forces": 25 * faces / t["face_forces"] / 1e9,
           # one right-hand side per corrector (sweeps_per_step - 1 of them)
           "rhs": 33 * r["cells"] * (r["sweeps_per_step"] - 1) / t["rhs"] / 1e9,
           "correct": 33 * faces * r["sweeps_per_step"] / t["correct"] / 1e9}
    return out


PHASES = ("momentum", "face_forces", "rhs", "correct", "pressure", "cg_apply", "cg_vector", "vcycle", "total")


def write_md(rec: dict, path: Path) -> None:
    """The record (Markdown) from the JSON of a run."""
    triad = max(rec["stream"]["triad_GBs"], rec["stream_after"]["triad_GBs"])
    L = ["# Gas-solver kernels per instruction set (momentum sweep, forces, rhs, correction, pressure)", "",
         f"Command: `{rec['command']}` (started {rec['started']}).", "",
         f"CPU: {rec['cpu']}, SIMD flags {', '.join(rec['simd_flags'])}, {rec['cores']} cores; {rec['compiler']}. "
         f"Load (`uptime`) before: {rec['uptime']}; after: {rec['uptime_after']}. Absolute figures "
         "depend on the machine's load; every ratio compares builds measured alternately in the same run.", "",
         f"One-core STREAM (`stream.c`, gcc -O3 -fopenmp, OMP_NUM_THREADS=1), before: {rec['stream']['line']}; "
         f"after: {rec['stream_after']['line']}. Reference: the better triad, {triad:.2f} GB/s.", "",
         "Builds: `new` = this tree, `old` = commit " + rec["base"]
         + (" (before the kernels were made to vectorise at 256 bits)" if rec["base"].startswith("d03c92e") else "")
         + "; `avx2` = `-march=x86-64-v3`, `baseline` = `-march=x86-64` (SSE2), `avx512` = `-march=x86-64-v4`, all `-O3 "
         "-ffp-contract=off -fno-trapping-math -fopenmp` (the product's arithmetic). One thread, CPU time of the thread per PISO step "
         "(3 momentum sweeps, 2 right-hand sides and pressure solves, 3 corrections), best over sittings and rounds. "
         "Byte model (STREAM's count, no write-allocate): momentum sweep 48 B per solved face (u, the two transport "
         "components, u^n/dt + f, 1/a_P read, U~ written) + 16 B per copied face; face forces 25 B per face; rhs 33 B "
         "per cell; correction 33 B per face.", ""]
    for c, s in rec["results"].items():
        b = s["builds"]
        L += [f"## {c} ({s['cells']} cells)", "",
              "| build | momentum ms/step | momentum GB/s | of STREAM triad | face forces GB/s | rhs GB/s | "
              "correct GB/s | pressure ms/step | step ms | CG it./solve | fields hash |",
              "|---|---|---|---|---|---|---|---|---|---|---|"]
        for n, x in b.items():
            t, g = x["seconds_per_step"], x["GBs"]
            L.append(f"| {n} | {t['momentum'] * 1e3:.2f} | {g['momentum']:.2f} | {x['momentum_of_stream_triad']:.0%} | "
                     f"{g['face_forces']:.2f} | {g['rhs']:.2f} | {g['correct']:.2f} | {t['pressure'] * 1e3:.2f} | "
                     f"{t['total'] * 1e3:.2f} | {x['cg_iterations_per_solve']:.2f} | `{x['hash']}` |")
        L += ["", "| phase | new avx2 vs old avx2 | best path vs baseline path (new avx2 vs new baseline) | "
              "old avx2 vs old baseline | new baseline vs old baseline |", "|---|---|---|---|---|"]
        for k, r in s["speedups"].items():
            L.append(f"| {k} | {r['new_avx2_vs_old_avx2']:.2f}x | {r['new_avx2_vs_new_baseline']:.2f}x | "
                     f"{r['old_avx2_vs_old_baseline']:.2f}x | {r['new_baseline_vs_old_baseline']:.2f}x |")
        if "new/avx512" in b and "old/avx512" in b:  # the AVX-512 paths: against the old build and the avx2 path
            tot = {n: {k: x["seconds_per_step"][k] for k in PHASES} for n, x in b.items()}
            L += ["", "| phase | new avx512 vs old avx512 | new avx512 vs new avx2 | old avx512 vs old avx2 |",
                  "|---|---|---|---|"]
            for k in PHASES:
                L.append(f"| {k} | {tot['old/avx512'][k] / tot['new/avx512'][k]:.2f}x | "
                         f"{tot['new/avx2'][k] / tot['new/avx512'][k]:.2f}x | "
                         f"{tot['old/avx2'][k] / tot['old/avx512'][k]:.2f}x |")
        rounds = s.get("momentum_per_round")
        if rounds and len(rounds["new/avx2"]) > 1:  # within a round the two builds ran one after the other
            L += ["", "| momentum sweep, old / new within each round | median | rounds |", "|---|---|---|"]
            for isa in [n.split("/")[1] for n in rounds if n.startswith("new/")]:
                q = [o / n for o, n in zip(rounds[f"old/{isa}"], rounds[f"new/{isa}"])]
                L.append(f"| {isa} | {statistics.median(q):.2f}x | {', '.join(f'{x:.2f}' for x in q)} |")
        L += ["", f"Same bits on every instruction set (equal field hashes): new {s['same_bits_new_across_isas']}, "
              f"old {s['same_bits_old_across_isas']}.", ""]
    if rec.get("note"):  # what a comparison against another base is about (added to the JSON by hand)
        L += ["## This comparison", "", rec["note"], ""]
    L += ["## How to read it", "",
          "- Why the old momentum sweep stayed scalar at 256 bits (`-fopt-info-vec-missed`: \"control flow in "
          "loop\"): its selects `c ? a : b` chose values computed only for them (`U + inc` of van Leer, the mirror "
          "values, `1 - theta`), which GCC sinks into a branch and, under `-ftrapping-math`, will not execute "
          "unconditionally; the conditional loads of the second upwind neighbours and `&&` conditions added "
          "branches. Only AVX-512's masked operations could vectorise that (hence \"only with 512-bit "
          "masks\"). Now: bit blends (`cpp/cfd/lanes.hpp`), unconditional loads, `&` conditions; the plain runs' "
          "row ends join the vectorised loop.",
          "- The same bits: the fields hash of each build after the same steps."
          + (" The old sources differ between SSE2 and AVX2 because their `omp simd` reductions (pressure CG, "
             "right-hand side floor) keep one partial sum per vector lane; the new ones sum through 8 partial sums "
             "fixed by the source." if not all(s["same_bits_old_across_isas"] for s in rec["results"].values())
             else " The new sources sum through 8 partial sums fixed by the source (lanes.hpp), whatever the "
             "vector width."),
          "- The correction, the face forces and the pressure solve's CG passes run near the STREAM rate (memory "
          "bound; their best-vs-baseline ratios are those of the bandwidth); the momentum sweep is compute bound "
          "(three van Leer values with a division each per face, 4 lanes), and so are the V-cycle's red-black "
          "half-sweeps (on AVX2 computed over every cell of a row and blended, since AVX2 has no cheap stride-2 "
          "store: `cpp/cfd/poisson.cpp`, gs_row).",
          "- The x86 baseline path keeps plain selects (a scalar bit blend is slow there), so it runs at the old "
          "baseline speed with the same results.", ""]
    path.write_text("\n".join(L) + "\n")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--base", default="d03c92e", help="commit of the unchanged kernels")
    ap.add_argument("--cavity", type=int, default=64, help="cells per side of the lid-driven cube")
    ap.add_argument("--warm", type=int, default=20, help="gas steps from rest before the nozzle state")
    ap.add_argument("--steps", type=int, default=4, help="steps per sitting (driver)")
    ap.add_argument("--sittings", type=int, default=2, help="sittings per driver run (best kept)")
    ap.add_argument("--rounds", type=int, default=2, help="rounds over all builds (best kept)")
    ap.add_argument("--avx512", action="store_true", help="also the x86-64-v4 builds (AVX-512 CPUs)")
    ap.add_argument("--stream", default="/work/shared/peers/roofline/stream.c")
    ap.add_argument("--cache", default=str(Path(tempfile.gettempdir()) / "powderstream-kernels-simd"))
    ap.add_argument("--out", default=str(HERE / "results" / "kernels_simd.json"))
    ap.add_argument("--md-from", default=None, help="only write the Markdown record of this JSON")
    a = ap.parse_args()
    if a.md_from:
        write_md(json.loads(Path(a.md_from).read_text()), Path(a.md_from).with_suffix(".md"))
        return 0
    cache = Path(a.cache)
    cache.mkdir(parents=True, exist_ok=True)
    rec = {"command": " ".join([Path(sys.executable).name, *sys.argv]), **cpu_info(),
           "base": a.base, "started": time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime())}
    isas = ["avx2", "baseline"] + (["avx512"] if a.avx512 else [])
    src = sources(a.base, cache)
    exes = {f"{v}/{isa}": build(src[v], isa, cache) for v in ("new", "old") for isa in isas}
    cases = {"nozzle": ["nozzle", str(nozzle_state(cache, a.warm))], "cavity": ["cavity", str(a.cavity)]}
    rec["stream"] = stream(Path(a.stream), cache)
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    res: dict = {c: {} for c in cases}
    per_round: dict = {c: {n: [] for n in exes} for c in cases}  # momentum [s/step] of each round
    for rnd in range(a.rounds):
        for c, args in cases.items():
            for name, exe in exes.items():
                out = json.loads(sh([str(exe), *args, str(a.steps), str(a.sittings)], env=env))
                per_round[c][name].append(out["seconds_per_step"]["momentum"])
                prev = res[c].get(name)
                if prev is not None:  # best per phase over the rounds; the hash must repeat
                    if prev["hash"] != out["hash"]:
                        raise SystemExit(f"{c} {name}: the hash changed between rounds (not deterministic)")
                    for k, v in out["seconds_per_step"].items():
                        prev["seconds_per_step"][k] = min(prev["seconds_per_step"][k], v)
                else:
                    res[c][name] = out
                print(f"round {rnd + 1} {c} {name}: momentum {out['seconds_per_step']['momentum'] * 1e3:.2f} ms/step",
                      flush=True)
    rec["stream_after"] = stream(Path(a.stream), cache)
    triad = max(rec["stream"]["triad_GBs"], rec["stream_after"]["triad_GBs"])
    rec["uptime_after"] = sh(["uptime"]).strip()
    summary = {}
    for c, builds in res.items():
        s = {"builds": {}}
        for name, r in builds.items():
            g = gbs(r)
            s["builds"][name] = {"hash": r["hash"], "seconds_per_step": r["seconds_per_step"], "GBs": g,
                                 "momentum_of_stream_triad": g["momentum"] / triad,
                                 "cg_iterations_per_solve": r["cg_iterations_per_solve"]}
        b = s["builds"]
        ratios = {}
        for k in PHASES:
            tt = {n: b[n]["seconds_per_step"][k] for n in b}
            ratios[k] = {"new_avx2_vs_old_avx2": tt["old/avx2"] / tt["new/avx2"],
                         "new_avx2_vs_new_baseline": tt["new/baseline"] / tt["new/avx2"],
                         "old_avx2_vs_old_baseline": tt["old/baseline"] / tt["old/avx2"],
                         "new_baseline_vs_old_baseline": tt["old/baseline"] / tt["new/baseline"]}
        s["speedups"] = ratios
        s["same_bits_new_across_isas"] = len({b[f"new/{i}"]["hash"] for i in isas}) == 1
        s["same_bits_old_across_isas"] = len({b[f"old/{i}"]["hash"] for i in isas}) == 1
        s["cells"] = next(iter(builds.values()))["cells"]
        s["momentum_per_round"] = per_round[c]
        summary[c] = s
    rec["results"] = summary
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(rec, indent=1) + "\n")
    write_md(rec, out.with_suffix(".md"))
    for c, s in summary.items():
        b = s["builds"]
        print(f"{c}: momentum new/avx2 {b['new/avx2']['GBs']['momentum']:.2f} GB/s = "
              f"{b['new/avx2']['momentum_of_stream_triad']:.0%} of STREAM triad {triad:.2f} GB/s "
              f"(old/avx2 {b['old/avx2']['momentum_of_stream_triad']:.0%}); same bits across ISAs: "
              f"new {s['same_bits_new_across_isas']}, old {s['same_bits_old_across_isas']}")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
