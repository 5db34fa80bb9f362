# SPDX-License-Identifier: GPL-3.0-or-later
"""Which of the solvers' hot loops the compiler vectorises, on every SIMD path.

Every loop of the gas solver's row kernels and of the DEM's time integration that the sources
mark `#pragma omp simd` (the momentum sweep, the face forces, the right-hand side, the
correction, the pressure smoother, restriction, prolongation and CG passes, the species
transport; the DEM's drift and kick passes), and the DEM's batched contact pass (vectorised by the
compiler without the mark, see cpp/dem/forces.cpp), is meant to run on vectors. Whether it does is
the compiler's decision, and it differs between targets: a select left as a branch vectorises
only with AVX-512's masks, a conditional load or a whole-struct copy in the loop keeps it scalar
on NEON. The bit-identity tests cannot see that (a scalar loop gives the same bits), and a timing
needs the machine. This script compiles `cpp/cfd/flow.cpp`, `poisson.cpp`,
`scalar_transport.cpp` and `cpp/dem/stepping.cpp`, `multirate.cpp`, `forces.cpp` with the
product's flags (the DEM module's with -fno-math-errno, CMakeLists.txt) for each path (x86-64 baseline, avx2 =
x86-64-v3, avx512 = x86-64-v4, and aarch64 NEON = armv8-a with the cross compiler where it is
installed), reads GCC's `-fopt-info-vec-all` report, and lists per loop the
vector width it got, or "scalar", and whether another compiled version of it (a template, a
generic lambda) stayed scalar. No timing: the table is the same on any host and under any load.

    .venv/bin/python benchmarks/build/vector_loops.py [--record benchmarks/build/results/vector_loops.md]

tests/test_vectorised_loops.py asserts that every one of these loops is vectorised on avx2,
avx512 and aarch64. On the x86 baseline (SSE2 without AVX) the selects stay plain `?:` by design
(cpp/common/blend.hpp), and some of those loops are scalar there; the table shows which.
"""

from __future__ import annotations

import argparse
import os
import platform
import re
import shutil
import subprocess
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
# each source with the flags its module adds (CMakeLists.txt)
SOURCES = {"cpp/cfd/flow.cpp": [], "cpp/cfd/poisson.cpp": [], "cpp/cfd/scalar_transport.cpp": [],
           "cpp/dem/stepping.cpp": ["-fno-math-errno"], "cpp/dem/multirate.cpp": ["-fno-math-errno"],
           "cpp/dem/forces.cpp": ["-fno-math-errno"]}
# Loops the compiler vectorises without the mark (omp simd would block it there): the source and
# the text of the loop's first line, which must occur once in it
UNMARKED = [("cpp/dem/forces.cpp", "for (int m = 0; m < nt; ++m) {")]
# the product's flags (CMakeLists.txt: POWDERSTREAM_CXX_FLAGS less the warnings) and OpenMP
FLAGS = ["-std=c++20", "-O3", "-ffp-contract=off", "-fno-trapping-math", "-fopenmp"]
TARGETS = {"baseline": ("g++", "-march=x86-64"), "avx2": ("g++", "-march=x86-64-v3"),
           "avx512": ("g++", "-march=x86-64-v4"), "aarch64": ("aarch64-linux-gnu-g++", "-march=armv8-a")}
# A marked loop's report names a line of the loop (the compiler's choice: the loop statement, a
# statement of its body, or the pragma with the loop inlined from a lambda): the lines from the
# pragma on, up to the next pragma and at most this many.
SPAN = 8
REPORT = re.compile(r"(?P<file>[\w./-]+\.cpp):(?P<line>\d+):(?P<col>\d+): optimized: loop vectorized using (?P<bytes>\d+) byte vectors")
# A loop compiled more than once (a template, a generic lambda, an unswitched condition) has one
# report per version at the same line and column; a version left scalar says why there.
MISSED = re.compile(r"(?P<file>[\w./-]+\.cpp):(?P<line>\d+):(?P<col>\d+): missed: not vectorized: (?P<why>.*)")


def available(target: str) -> bool:
    compiler, _ = TARGETS[target]
    if shutil.which(compiler) is None:
        return False
    # the x86 targets need an x86-64 compiler (the host's g++)
    machine = subprocess.run([compiler, "-dumpmachine"], capture_output=True, text=True).stdout
    return machine.startswith("aarch64") if target == "aarch64" else machine.startswith("x86_64")


def marked_loops(source: str) -> list[tuple[int, str]]:
    """(line of the pragma, the loop statement) of every `#pragma omp simd` of a source, and (its
    line, the statement) of each UNMARKED loop of it, in line order."""
    lines = (ROOT / source).read_text().splitlines()
    loops = [(k + 1, lines[k + 1].strip() if k + 1 < len(lines) else "")
             for k, text in enumerate(lines) if text.strip().startswith("#pragma omp simd")]
    for src, text in UNMARKED:
        if src == source:
            at = [k + 1 for k, t in enumerate(lines) if t.strip() == text]
            if len(at) != 1:
                raise ValueError(f"{source}: the loop `{text}` occurs {len(at)} times")
            loops.append((at[0], text))
    return sorted(loops)


def function_of(source: str, line: int) -> str:
    """The function a line lies in: the last definition line above it that starts in column 0."""
    lines = (ROOT / source).read_text().splitlines()
    for k in range(line - 1, -1, -1):
        t = lines[k]
        if t and not t[0].isspace() and "(" in t and not t.startswith(("//", "#", "}")):
            m = re.search(r"([\w:~]+)\s*\(", t.replace("POWDERSTREAM_FLAG_SELECT_SIMD", ""))
            return m.group(1) if m else t.strip()
    return ""


def vector_report(target: str, source: str, work: Path) -> tuple[dict[int, int], dict[int, str]]:
    """For one source and target: line -> widest vector (bytes) of the loops GCC vectorised, and
    line -> why another version of such a loop (the same line and column) stayed scalar."""
    compiler, march = TARGETS[target]
    out = work / f"{target}-{Path(source).stem}.txt"
    # (one report file: GCC writes only one of several -fopt-info files)
    subprocess.run([compiler, *FLAGS, *SOURCES.get(source, []), march, f"-I{ROOT / 'cpp'}", "-c", str(ROOT / source),
                    "-o", "/dev/null", f"-fopt-info-vec-all={out}"], check=True, capture_output=True)
    text = out.read_text()
    mine = lambda m: Path(m["file"]).name == Path(source).name  # noqa: E731
    found: dict[int, int] = {}
    at = set()
    for m in filter(mine, REPORT.finditer(text)):
        found[int(m["line"])] = max(found.get(int(m["line"]), 0), int(m["bytes"]))
        at.add((m["line"], m["col"]))
    scalar = {int(m["line"]): m["why"] for m in filter(mine, MISSED.finditer(text)) if (m["line"], m["col"]) in at}
    return found, scalar


def loop_widths(targets: list[str], jobs: int = 2) -> list[dict]:
    """Per marked loop: source, line, function, statement and the vector bytes per target (0: scalar)."""
    with tempfile.TemporaryDirectory() as tmp, ThreadPoolExecutor(jobs) as pool:
        work = Path(tmp)
        futures = {(t, s): pool.submit(vector_report, t, s, work) for t in targets for s in SOURCES}
        reports = {key: f.result() for key, f in futures.items()}
    rows = []
    for s in SOURCES:
        loops = marked_loops(s)
        for k, (line, stmt) in enumerate(loops):
            end = min(loops[k + 1][0] if k + 1 < len(loops) else line + SPAN, line + SPAN)
            widths = {t: max([b for ln, b in reports[(t, s)][0].items() if line <= ln < end], default=0)
                      for t in targets}
            scalar = {t: next((why for ln, why in reports[(t, s)][1].items() if line <= ln < end), "")
                      for t in targets}
            rows.append({"source": s, "line": line, "function": function_of(s, line), "loop": stmt,
                         "bytes": widths, "scalar_version": scalar})
    return rows


def compiler_versions(targets: list[str]) -> dict[str, str]:
    return {t: subprocess.run([TARGETS[t][0], "--version"], capture_output=True, text=True).stdout.splitlines()[0]
            for t in targets}


def host() -> str:
    model, flags = "", []
    info = Path("/proc/cpuinfo")
    for line in (info.read_text().splitlines() if info.exists() else []):
        if line.startswith("model name") and not model:
            model = line.split(":", 1)[1].strip()
        if line.startswith("flags") and not flags:
            have = line.split(":", 1)[1].split()
            flags = [f for f in ("sse2", "avx", "avx2", "fma", "avx512f") if f in have]
    load = ", ".join(f"{x:.2f}" for x in os.getloadavg())
    return (f"Host: {model or platform.machine()}, SIMD flags {' '.join(flags) or '-'}, {os.cpu_count()} cores, "
            f"load average {load}; the table depends on the compilers, not on the host.")


def render(rows: list[dict], targets: list[str], command: str) -> str:
    vers = compiler_versions(targets)
    L = ["# The solvers' hot loops: vectorised on which path?", "",
         f"Command: `{command}`", "", host(), "",
         "Compilers: " + "; ".join(f"{t}: {vers[t]} `{TARGETS[t][1]}`" for t in targets) + ". "
         f"Flags: `{' '.join(FLAGS)}` (the product's; the DEM's sources also `-fno-math-errno`). The loops: every "
         "`#pragma omp simd` loop of the sources, and the DEM's batched contact pass (`forces.cpp`, unmarked). A compiler report, not a timing: the same on any host and "
         "under any load. Each cell: the widest vector GCC used for the loop (bytes; 16 = SSE2 or NEON, 32 = AVX2, "
         "64 = AVX-512), or **scalar**; \"+ scalar\" where another compiled version of the loop (a template, a "
         "generic lambda) stayed scalar.", "",
         "| source | line | function | loop | " + " | ".join(targets) + " |",
         "|---|---|---|---|" + "---|" * len(targets)]
    for r in rows:
        cells = [(str(r["bytes"][t]) + (" + scalar" if r["scalar_version"][t] else "")) if r["bytes"][t]
                 else "**scalar**" for t in targets]
        loop = r["loop"].replace("|", "\\|")
        if len(loop) > 60:
            loop = loop[:57] + "..."
        L.append(f"| `{Path(r['source']).name}` | {r['line']} | `{r['function']}` | `{loop}` | " + " | ".join(cells) + " |")
    counts = {t: sum(1 for r in rows if r["bytes"][t] and not r["scalar_version"][t]) for t in targets}
    L += ["", "Vectorised in every compiled version: " + ", ".join(f"{t} {counts[t]} of {len(rows)}" for t in targets)
          + ".", ""]
    return "\n".join(L) + "\n"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--record", type=Path, help="write the Markdown table here")
    ap.add_argument("--targets", nargs="+", default=list(TARGETS), choices=list(TARGETS))
    a = ap.parse_args()
    targets = [t for t in a.targets if available(t)]
    missing = sorted(set(a.targets) - set(targets))
    if missing:
        print(f"vector_loops.py: no compiler for {', '.join(missing)} here (skipped)", file=sys.stderr)
    rows = loop_widths(targets)
    text = render(rows, targets, "python benchmarks/build/vector_loops.py" + (f" --record {a.record}" if a.record else ""))
    if a.record:
        old = a.record.read_text() if a.record.exists() else ""
        reading = old[old.index("## Reading"):] if "## Reading" in old else ""
        a.record.write_text(text + ("\n" + reading if reading else ""))
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
