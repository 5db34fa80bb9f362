# SPDX-License-Identifier: GPL-3.0-or-later
"""The exchange kernels per instruction set and against a reference revision, in one run.

Builds `exchange_phases.cpp` (the C++ breakdown of the exchange, deposit and driver step) four or
six times with the flags of the coupling module (`-O3 -ffp-contract=off -fno-math-errno
-fopenmp`, no -march=native): the working tree's kernel headers and those of a reference commit,
each for the baseline (`-march=x86-64`, SSE2), AVX2 (`-march=x86-64-v3`) and, where the CPU has
it, AVX-512 (`-march=x86-64-v4`) instruction sets. Then runs them alternately, several passes, on
the default grid for a stream and a random layout, on 1 thread (thread CPU time) and 2 threads
(wall time), and keeps each binary's best figure per pass set, beside the medians over the passes
of two ratios taken within a pass (SN / Stokes of one run, ref / new of two runs next to each
other), which a drift of a shared machine's speed moves less. Every binary prints a hash of all
its results: the script stops if two instruction-set builds of one revision differ, and reports
whether the two revisions give the same bits (they do unless the arithmetic was changed).

    .venv/bin/python benchmarks/coupling/isa_exchange.py [--reference d03c92e] [--passes 2]
        [--out benchmarks/coupling/results/exchange_isa.json] [--table-from RECORD.json]

Prints a Markdown table (ns per particle) and writes the JSON record.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SOURCE = ROOT / "benchmarks" / "coupling" / "exchange_phases.cpp"
FLAGS = ["-std=c++20", "-O3", "-DNDEBUG", "-ffp-contract=off", "-fno-math-errno", "-fopenmp"]
ISAS = {"baseline": "-march=x86-64", "avx2": "-march=x86-64-v3", "avx512": "-march=x86-64-v4"}
HEADERS = ("cpp/coupling/exchange.hpp", "cpp/coupling/drag_laws.hpp")
SETS = [("stream", 10000), ("stream", 100000), ("random", 100000)]
METRICS = [
    "exchange_stokes_ns",
    "exchange_schiller_naumann_ns",
    "exchange_schiller_naumann_gradient_ns",
    "block_passes_stokes_ns",
    "block_passes_schiller_naumann_ns",
    "schiller_naumann_factor_ns",
    "deposit_cell_plus_clear_ns",
    "deposit_trilinear_plus_clear_ns",
    "driver_step_ns",
]


def cpu_flags() -> set[str]:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("flags"):
                return set(line.split(":", 1)[1].split())
    except OSError:
        pass
    return set()


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def build(tmp: Path, reference: str, isas: list[str], cxx: str) -> dict[str, Path]:
    """The binaries {"new-<isa>", "ref-<isa>"}: the working tree's headers and the reference's."""
    ref_inc = tmp / "ref"
    (ref_inc / "coupling").mkdir(parents=True)
    for h in HEADERS:
        text = subprocess.run(["git", "show", f"{reference}:{h}"], cwd=ROOT, check=True,
                              capture_output=True, text=True).stdout
        (ref_inc / "coupling" / Path(h).name).write_text(text)
    jobs, bins = [], {}
    for rev, inc in (("new", []), ("ref", ["-I", str(ref_inc)])):
        for isa in isas:
            out = tmp / f"{rev}-{isa}"
            cmd = [cxx, *FLAGS, ISAS[isa], *inc, "-I", str(ROOT / "cpp"), str(SOURCE), "-o", str(out)]
            jobs.append(subprocess.Popen(cmd))
            bins[f"{rev}-{isa}"] = out
    for j in jobs:
        if j.wait() != 0:
            sys.exit(f"build failed: {j.args}")
    return bins


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--reference", default="d03c92e", help="commit of the reference kernel headers")
    ap.add_argument("--passes", type=int, default=2, help="alternating passes over all binaries")
    ap.add_argument("--threads", default="1,2")
    ap.add_argument("--cxx", default=os.environ.get("CXX", "g++"))
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks/coupling/results/exchange_isa.json")
    ap.add_argument("--table-from", type=Path, default=None, help="only print the tables of this JSON record")
    a = ap.parse_args()
    if a.table_from is not None:
        print(table(json.loads(a.table_from.read_text())))
        return
    flags = cpu_flags()
    isas = ["baseline", "avx2"] + (["avx512"] if "avx512f" in flags else [])
    record = {
        "command": " ".join(["benchmarks/coupling/isa_exchange.py", *sys.argv[1:]]),
        "cpu": cpu_model(),
        "simd_flags": sorted(f for f in flags if f.startswith(("sse4", "avx", "fma"))),
        "cores": os.cpu_count(),
        "load_start": load(),
        "start": time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()),
        "compiler": subprocess.run([a.cxx, "--version"], capture_output=True, text=True).stdout.splitlines()[0],
        "flags": " ".join(FLAGS),
        "isas": {k: ISAS[k] for k in isas},
        "reference": a.reference,
        "results": [],
    }
    with tempfile.TemporaryDirectory() as td:
        bins = build(Path(td), a.reference, isas, a.cxx)
        for threads in [int(t) for t in a.threads.split(",")]:
            env = dict(os.environ, OMP_NUM_THREADS=str(threads), OMP_PROC_BIND="false")
            clock = "cpu" if threads == 1 else "wall"
            for layout, n in SETS:
                best: dict[str, dict] = {}
                runs: dict[str, list[dict]] = {name: [] for name in bins}
                for k in range(a.passes):
                    # every other pass in the reverse order: a drift of the machine's speed within
                    # a pass does not favour one build
                    for name, path in (list(bins.items()) if k % 2 == 0 else list(bins.items())[::-1]):
                        out = subprocess.run([str(path), str(n), layout, clock], env=env, check=True,
                                             capture_output=True, text=True).stdout
                        r = json.loads(out)
                        runs[name].append(dict(r))
                        b = best.setdefault(name, r)
                        for m in METRICS:
                            b[m] = min(b[m], r[m])
                        if b["bits"] != r["bits"]:
                            sys.exit(f"{name}: results differ between passes ({b['bits']} != {r['bits']})")
                hashes = {name: r["bits"] for name, r in best.items()}
                per_rev = {rev: len({h for k, h in hashes.items() if k.startswith(rev + "-")}) == 1
                           for rev in ("new", "ref")}
                entry = {"threads": threads, "clock": clock, "layout": layout, "particles": n,
                         "load": load(), "same_bits_all_builds": len(set(hashes.values())) == 1,
                         "same_bits_across_isas": per_rev, "bits": hashes,
                         "ns": {name: {m: r[m] for m in METRICS} for name, r in best.items()},
                         # medians over the passes of ratios taken within one pass: SN / Stokes of
                         # each run (the two kernels timed one after the other in one process), and
                         # ref / new of each kernel and path (two runs next to each other)
                         "median_sn_over_stokes": {
                             name: statistics.median(r["exchange_schiller_naumann_ns"] / r["exchange_stokes_ns"]
                                                     for r in rs) for name, rs in runs.items()},
                         "median_ref_over_new": {
                             isa: {m: statistics.median(f[m] / g[m] for f, g in zip(runs[f"ref-{isa}"], runs[f"new-{isa}"]))
                                   for m in METRICS} for isa in isas}}
                record["results"].append(entry)
                print(json.dumps({k: entry[k] for k in ("threads", "layout", "particles", "load",
                                                        "same_bits_all_builds", "same_bits_across_isas")}),
                      flush=True)
                if not all(per_rev.values()):
                    sys.exit(f"the instruction sets give different bits: {hashes}")
    record["load_end"] = load()
    a.out.write_text(json.dumps(record, indent=1) + "\n")
    print(table(record))


def table(rec: dict) -> str:
    """Markdown: per set and path, Stokes and SN exchange and their ratio; then per kernel new / ref
    on each path and the best path against the baseline path."""
    paths = list(rec["isas"])[::-1]  # the widest first
    best = paths[0]
    lines = [
        f"| threads | layout | particles | build | exchange Stokes | exchange SN | SN / Stokes | "
        f"SN / Stokes (median within runs) | SN + gradient | deposit cell + clear | driver step |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for e in rec["results"]:
        for name in [f"{rev}-{p}" for p in paths for rev in ("new", "ref")]:
            ns = e["ns"][name]
            st, sn = ns["exchange_stokes_ns"], ns["exchange_schiller_naumann_ns"]
            med = e.get("median_sn_over_stokes", {}).get(name)
            lines.append(
                f"| {e['threads']} | {e['layout']} | {e['particles']} | {name} | {st:.1f} | {sn:.1f} | "
                f"{sn / st:.2f} | {'-' if med is None else f'{med:.2f}'} | "
                f"{ns['exchange_schiller_naumann_gradient_ns']:.1f} | "
                f"{ns['deposit_cell_plus_clear_ns']:.1f} | {ns['driver_step_ns']:.1f} |")
    lines += ["", "ref time / new time, best against best (in brackets: the median over the passes of "
              "the ratio within a pass); above 1: the new build is faster.", "",
              "| threads | layout | particles | kernel | "
              + " | ".join(f"ref / new ({p})" for p in paths)
              + f" | baseline / {best} (new) | baseline / {best} (ref) |",
              "|---|---|---|---|" + "---|" * (len(paths) + 2)]
    for e in rec["results"]:
        for m in ("exchange_stokes_ns", "exchange_schiller_naumann_ns", "exchange_schiller_naumann_gradient_ns",
                  "block_passes_schiller_naumann_ns", "deposit_cell_plus_clear_ns", "driver_step_ns"):
            ns = e["ns"]
            within = e.get("median_ref_over_new")
            cells = [f"{ns[f'ref-{p}'][m] / ns[f'new-{p}'][m]:.2f}x"
                     + ("" if within is None else f" ({within[p][m]:.2f}x)") for p in paths]
            cells += [f"{ns['new-baseline'][m] / ns[f'new-{best}'][m]:.2f}x",
                      f"{ns['ref-baseline'][m] / ns[f'ref-{best}'][m]:.2f}x"]
            lines.append(f"| {e['threads']} | {e['layout']} | {e['particles']} | {m[:-3]} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


if __name__ == "__main__":
    main()
