#!/usr/bin/env python
# SPDX-License-Identifier: GPL-3.0-or-later
"""A change of the gas solver against a base commit, both builds stepped in turn in one process.

kernels_simd.py times builds in separate processes, round after round. On a host whose other
tenants change the load within seconds that scatters by more than a kernel change moves (the
records of the last sittings: a one-core probe between 7 and 20 ms). Here both builds live in
one process (paired_builds.cpp: the base's solver compiled under another namespace), load the
same state and take PISO steps in turn, in alternating order; each step's phase times are
divided by those of the other build's step next to it, and the median of these paired ratios
is the figure. A null pair (this tree against itself) runs in the same sitting: its ratios show
the resolution (what the process layout alone gives, e.g. which build's arrays came first).

Phases (CPU time of the thread per step, one thread): the momentum sweeps, the pressure solves
and, within them, their V-cycles, the corrections, the whole step. The builds' fields are hashed
after their last step: "same bits" when the change keeps the arithmetic.

    .venv/bin/python benchmarks/cfd/paired_builds.py --base f864453 [--isa avx2 baseline avx512]
        [--rounds 40] [--case nozzle|cavity:64] [--record benchmarks/cfd/results/paired_builds.md]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from kernels_simd import MARCH, PRODUCT_FLAGS, ROOT, cpu_info, nozzle_state, sources  # noqa: E402

DRIVER = Path(__file__).resolve().parent / "paired_builds.cpp"
PHASES = ["momentum", "pressure", "vcycle", "correct", "total"]


def build(a: Path, b: Path, isa: str, out: Path, work: Path) -> Path:
    """One executable holding build A (tree a) and build B (tree b), both for `isa`."""
    flags = ["-std=c++20", *PRODUCT_FLAGS, MARCH[isa], "-fopenmp"]
    jobs = []
    for tag, src in (("A", a), ("B", b)):
        for f in (DRIVER, src / "cpp/cfd/flow.cpp", src / "cpp/cfd/poisson.cpp"):
            obj = work / f"{tag}-{f.stem}.o"
            jobs.append(["g++", *flags, f"-Dpowderstream=ps_{tag}", f"-DPAIRED_TAG={tag}",
                         f"-I{src / 'cpp'}", f"-I{DRIVER.parent}", "-c", str(f), "-o", str(obj)])
    with ThreadPoolExecutor(2) as pool:
        for r in pool.map(lambda c: subprocess.run(c, capture_output=True, text=True), jobs):
            if r.returncode:
                raise SystemExit(r.stderr)
    objs = sorted(str(p) for p in work.glob("[AB]-*.o"))
    subprocess.run(["g++", *flags, "-DPAIRED_MAIN", str(DRIVER), *objs, "-o", str(out)], check=True)
    for p in work.glob("[AB]-*.o"):
        p.unlink()
    return out


def run(exe: Path, case: str, rounds: int) -> dict:
    env = {"OMP_NUM_THREADS": "1", "PATH": "/usr/bin:/bin"}
    out = subprocess.run([str(exe), case, str(rounds)], check=True, capture_output=True, text=True, env=env).stdout
    return json.loads(out.strip().splitlines()[-1])


def render(rec: dict) -> str:
    L = ["# A change of the gas solver against its base, both builds stepped in turn in one process", "",
         f"Command: `{rec['command']}` (started {rec['started']}).", "",
         f"CPU: {rec['cpu']}, SIMD flags {', '.join(rec['simd_flags'])}, {rec['cores']} cores; {rec['compiler']}. "
         f"Load (`uptime`) before: {rec['uptime']}; after: {rec['uptime_after']}.", "",
         f"Case: {rec['case']}, {rec['rounds']} steps per build after 2 warm-up steps, one thread. Pairs: "
         f"`new` = this tree, `base` = commit {rec['base']}; `null` = this tree against itself. Each cell: the median of "
         "the per-step ratios new / base (below 1: the new build is faster), and their quartiles.", ""]
    L += ["| path | pair | same bits | " + " | ".join(PHASES) + " |", "|---|---|---|" + "---|" * len(PHASES)]
    for isa, pairs in rec["results"].items():
        for pair, r in pairs.items():
            cells = [f"{r[p]['ratio_median']:.3f} ({r[p]['ratio_p25']:.3f}-{r[p]['ratio_p75']:.3f})" for p in PHASES]
            L.append(f"| {isa} | {pair} | {'yes' if r['same_bits'] else 'no'} | " + " | ".join(cells) + " |")
    L += ["", "Best step of each build [ms] (new / base):", "",
          "| path | pair | " + " | ".join(PHASES) + " |", "|---|---|" + "---|" * len(PHASES)]
    for isa, pairs in rec["results"].items():
        for pair, r in pairs.items():
            cells = [f"{r[p]['a_min'] * 1e3:.2f} / {r[p]['b_min'] * 1e3:.2f}" for p in PHASES]
            L.append(f"| {isa} | {pair} | " + " | ".join(cells) + " |")
    return "\n".join(L) + "\n"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--base", required=True, help="commit of the base build")
    ap.add_argument("--isa", nargs="+", default=["avx2", "baseline"], choices=list(MARCH))
    ap.add_argument("--rounds", type=int, default=40)
    ap.add_argument("--case", default="nozzle", help="nozzle (the default case's gas flow) or cavity:N")
    ap.add_argument("--cache", default=str(Path(tempfile.gettempdir()) / "powderstream-kernels-simd"))
    ap.add_argument("--record", type=Path, help="write the Markdown record here (and the JSON beside it)")
    a = ap.parse_args()
    cache = Path(a.cache)
    cache.mkdir(parents=True, exist_ok=True)
    case = str(nozzle_state(cache, 20)) if a.case == "nozzle" else a.case
    trees = sources(a.base, cache)
    rec = {"command": "python benchmarks/cfd/paired_builds.py " + " ".join(sys.argv[1:]),
           "started": time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()), **cpu_info(), "base": a.base,
           "case": "the default nozzle's gas flow (539136 cells, after 20 steps from rest)" if a.case == "nozzle" else a.case,
           "rounds": a.rounds, "results": {}}
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        for isa in a.isa:
            exes = {"new/base": build(trees["new"], trees["old"], isa, work / f"pair-{isa}", work),
                    "null": build(trees["new"], trees["new"], isa, work / f"null-{isa}", work)}
            rec["results"][isa] = {}
            for pair, exe in exes.items():
                r = run(exe, case, a.rounds)
                rec["results"][isa][pair] = r
                print(isa, pair, {p: r[p]["ratio_median"] for p in PHASES}, "same bits" if r["same_bits"] else "DIFFERENT",
                      flush=True)
    rec["uptime_after"] = subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()
    if a.record:
        a.record.with_suffix(".json").write_text(json.dumps(rec, indent=1) + "\n")
        old = a.record.read_text() if a.record.exists() else ""
        reading = old[old.index("## Reading"):] if "## Reading" in old else ""
        a.record.write_text(render(rec) + ("\n" + reading if reading else ""))
    print(render(rec))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
