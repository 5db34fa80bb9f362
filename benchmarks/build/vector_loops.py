# SPDX-License-Identifier: GPL-3.0-or-later
"""Which of the solvers' hot loops the compiler vectorises, on every SIMD path.

Every loop of the gas solver's row kernels and of the DEM's time integration that the sources
mark `#pragma omp simd` (the momentum sweep, the face forces, the right-hand side, the
correction, the pressure smoother, restriction, prolongation and CG passes, the species
transport, and the fixed-order sums of cpp/cfd/lanes.hpp for the CG dot products and norms, in
every source that inlines them; the DEM's drift and kick passes), and the loops that the compiler vectorises without
the mark (UNMARKED: the DEM's batched contact pass, see cpp/dem/forces.cpp, and the coupling's
drag, exchange and deposit passes per particle, cpp/coupling/exchange.hpp), is meant to run on
vectors. Whether it does is the compiler's decision, and it differs between targets: a select
left as a branch vectorises only with AVX-512's masks, a conditional load or a whole-struct copy
in the loop keeps it scalar on NEON. The bit-identity tests cannot see that (a scalar loop gives
the same bits), and a timing needs the machine. This script compiles `cpp/cfd/flow.cpp`,
`poisson.cpp`, `scalar_transport.cpp`, `cpp/dem/stepping.cpp`, `multirate.cpp`, `forces.cpp` and
`cpp/coupling/exchange.hpp` (through a unit that emits the coupling module's entry points) with
the product's flags (the DEM's and the coupling's modules add -fno-math-errno, the coupling's
avx512 module -mprefer-vector-width=512: CMakeLists.txt) for each path (x86-64 baseline, avx2 =
x86-64-v3, avx512 = x86-64-v4, and aarch64 NEON = armv8-a with the cross compiler where it is
installed), reads GCC's vectoriser dump (`-fdump-tree-vect-details`, from a pipe), and lists
per loop the vector width it got, or "scalar", and whether another compiled version of it (a
template, a generic lambda, a clone GCC made) stayed scalar. The dump, not the shorter
`-fopt-info-vec` report: that one also names the small loops that the lowering of an `omp simd`
reduction adds at the loop's line, and their "vectorized" hides a scalar loop beside them. No
timing: the table is the same on any host and under any load.

    .venv/bin/python benchmarks/build/vector_loops.py [--record benchmarks/build/results/vector_loops.md]

tests/test_vectorised_loops.py asserts that every one of these loops is vectorised on avx2,
avx512 and aarch64, in every compiled version, but those of KNOWN_SCALAR. On the x86 baseline (SSE2 without AVX) the selects stay plain `?:` by design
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
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
# each source with the flags its module adds (CMakeLists.txt)
SOURCES = {"cpp/cfd/flow.cpp": [], "cpp/cfd/poisson.cpp": [], "cpp/cfd/scalar_transport.cpp": [],
           "cpp/dem/stepping.cpp": ["-fno-math-errno"], "cpp/dem/multirate.cpp": ["-fno-math-errno"],
           "cpp/dem/forces.cpp": ["-fno-math-errno"], "cpp/coupling/exchange.hpp": ["-fno-math-errno"]}
# the flags a module adds on one path only (CMakeLists.txt: _coupling_avx512)
PATH_FLAGS = {("cpp/coupling/exchange.hpp", "avx512"): ["-mprefer-vector-width=512"]}
# A header is compiled through a unit that emits what the module calls: the coupling module's
# two entry points (cpp/bindings/coupling_module.cpp, without its Python binding), and with them
# every loop they reach, one instantiation per drag law.
HEADER_UNITS = {"cpp/coupling/exchange.hpp": (
    '#include "coupling/exchange.hpp"\n'
    "auto* exchange_entry = &powderstream::coupling::exchange;\n"
    "auto* deposit_entry = &powderstream::coupling::deposit;\n")}
# Headers whose marked loops are compiled only where the sources inline them (the gas solver's
# fixed-order sums, lane_loop: the CG dot products and norms, the right-hand side's floor): their
# rows gather the reports of every instance from those sources' compilations.
INLINED_INTO = {"cpp/cfd/lanes.hpp": ["cpp/cfd/flow.cpp", "cpp/cfd/poisson.cpp"]}
# Loops the compiler vectorises without the mark (omp simd would block it there): the source and
# a line that occurs once in it, the loop's own or the first of its body. An unmarked loop counts
# by the reports at its own line only: its span would hold the loops nested in it.
UNMARKED = [("cpp/dem/forces.cpp", "const int32_t i = B.ti[m], j = B.tj[m];"),
            # the coupling, per particle: the drag law (drag_rows: slip, Re_p; the law; the force)
            ("cpp/coupling/exchange.hpp", "const double rx = uf0[b] - vp[3 * b], ry = uf1[b] - vp[3 * b + 1], rz = uf2[b] - vp[3 * b + 2];"),
            ("cpp/coupling/exchange.hpp", "for (std::size_t b = 0; b < nb; ++b) fac[b] = drag_factor_t<law>(reo[b]);"),
            ("cpp/coupling/exchange.hpp", "const double rx = rel[0][b], ry = rel[1][b], rz = rel[2][b];"),
            # the exchange on a uniform grid (the default case): the inside test, the interior
            # interpolation, the interpolation with every boundary rule
            ("cpp/coupling/exchange.hpp", "const double sx = axis_coordinate(AX.x0, AX.ih, p[3 * b]),"),
            ("cpp/coupling/exchange.hpp", "const InteriorPoint X = interior_point(AX.x0, AX.ih, p[3 * b]);"),
            ("cpp/coupling/exchange.hpp", "const AxisPoint X = uniform_point(AX, p[3 * b]);"),
            # the deposit: host cells, coefficients and forces per particle (cell_block_t)
            ("cpp/coupling/exchange.hpp", "int i, j, k;")]
# Loops known to stay scalar on a path, and why (source, the UNMARKED line, path): the test
# accepts these, the table shows them
KNOWN_SCALAR = {("cpp/coupling/exchange.hpp", "const InteriorPoint X = interior_point(AX.x0, AX.ih, p[3 * b]);",
                 "aarch64"): "its 24 corner loads are gathers, which NEON has no instruction for (GCC 12: "
                             "\"more than one data ref in stmt\"); the exchange is under 1 % of the main job"}
# Loops that an `#if` on the instruction set compiles on some paths only (another form of the
# same kernel runs on the others): (source, a text of the loop's first three lines) -> those
# paths. The test asserts them there, and that they are absent elsewhere (the table: "not compiled").
PATH_ONLY = {("cpp/cfd/poisson.cpp", "g[i] = gs_value(x, b, cx, cy, cz, id, Q + i, sy, sz);"): ("avx2",),
             ("cpp/cfd/poisson.cpp", "xr[i] = blend((i & 1) == pc"): ("avx2",),
             ("cpp/cfd/poisson.cpp", "const long P = Q + 2 * q;"): ("baseline", "avx512", "aarch64")}
# the product's flags (CMakeLists.txt: POWDERSTREAM_CXX_FLAGS less the warnings) and OpenMP
FLAGS = ["-std=c++20", "-O3", "-ffp-contract=off", "-fno-trapping-math", "-fopenmp"]
TARGETS = {"baseline": ("g++", "-march=x86-64"), "avx2": ("g++", "-march=x86-64-v3"),
           "avx512": ("g++", "-march=x86-64-v4"), "aarch64": ("aarch64-linux-gnu-g++", "-march=armv8-a")}
# A marked loop's report names a line of the loop (the compiler's choice: the loop statement, a
# statement of its body, or the pragma with the loop inlined from a lambda): the lines from the
# pragma on, up to the next pragma and at most this many.
SPAN = 8
# GCC's vectoriser dump (-fdump-tree-vect-details), read line by line: one block per loop analysed,
# with its data references and its outcome at a line and column of the source.
LOOP = re.compile(r"^Analyzing loop at (?P<file>\S+):(?P<line>\d+)$")
DATAREF = re.compile(r"^Creating dr for (?P<ref>.+)$")
STEP = re.compile(r"^\tstep: ?(?P<step>.*)$")
VECTORISED = re.compile(r"^(?P<file>[\w./-]+\.[ch]pp):(?P<line>\d+):(?P<col>\d+): optimized: loop vectorized using (?P<bytes>\d+) byte vectors")
SCALAR = re.compile(r"^(?P<file>[\w./-]+\.[ch]pp):(?P<line>\d+):(?P<col>\d+): missed: couldn't vectorize loop$")
WHY = re.compile(r"^[\w./-]+\.[ch]pp:\d+:\d+: missed:\s+not vectorized: (?P<why>.*)$")
# The lowering of an `omp simd` loop with a reduction adds small loops over its per-lane arrays
# (the arrays GCC names D.<number>: set to the reduction's identity, then combined), and reports
# them at the loop's own line. They touch nothing else (at most the reduction's result, at a fixed
# address), so a loop counts as one of them when every data reference is such an array or has
# step 0; the hot loop itself reads the solver's arrays.
LANE_ARRAY = re.compile(r"^D\.\d+\[")


def available(target: str) -> bool:
    compiler, _ = TARGETS[target]
    if shutil.which(compiler) is None:
        return False
    # the x86 targets need an x86-64 compiler (the host's g++)
    machine = subprocess.run([compiler, "-dumpmachine"], capture_output=True, text=True).stdout
    return machine.startswith("aarch64") if target == "aarch64" else machine.startswith("x86_64")


def marked_loops(source: str, lines: list[str]) -> list[tuple[int, str]]:
    """(line of the pragma, the loop statement) of every `#pragma omp simd` of a source (its
    lines), and (its line, the statement) of each UNMARKED loop of it, in line order."""
    loops = [(k + 1, lines[k + 1].strip() if k + 1 < len(lines) else "")
             for k, text in enumerate(lines) if text.strip().startswith("#pragma omp simd")]
    for src, text in UNMARKED:
        if src == source:
            at = [k for k, t in enumerate(lines) if t.strip() == text]
            if len(at) != 1:
                raise ValueError(f"{source}: the line `{text}` occurs {len(at)} times")
            k = at[0] if text.startswith("for (") else at[0] - 1
            if not lines[k].strip().startswith("for ("):
                raise ValueError(f"{source}: `{text}` is neither a loop nor the first line of one")
            loops.append((k + 1, lines[k].strip()))
    return sorted(loops)


def next_loop(lines: list[str], at: int) -> int:
    """The line of the first loop statement after the loop statement at line `at` (1-based) that
    is not nested in it (at most as indented): where that loop's span ends."""
    indent = len(lines[at - 1]) - len(lines[at - 1].lstrip())
    for k in range(at, len(lines)):
        t = lines[k]
        if t.strip().startswith("for (") and len(t) - len(t.lstrip()) <= indent:
            return k + 1
    return len(lines) + 1


def function_of(lines: list[str], line: int) -> str:
    """The function a line (1-based) of a source's lines lies in: the last definition line above
    it that starts in column 0."""
    for k in range(line - 1, -1, -1):
        t = lines[k]
        if t and not t[0].isspace() and "(" in t and not t.startswith(("//", "#", "}")):
            t = re.sub(r"__attribute__\(\(\w+\)\)", "", t.replace("POWDERSTREAM_FLAG_SELECT_SIMD", ""))
            m = re.search(r"([\w:~]+)\s*\(", t)
            return m.group(1) if m else t.strip()
    return ""


def analysed_loops(lines) -> list[dict]:
    """The loops of one vectoriser dump: file, line and column of the outcome, the widest vector
    (bytes; 0 if scalar), why not (the first reason given) and whether it is a per-lane loop of a
    reduction (LANE_ARRAY)."""
    loops: list[dict] = []
    cur = None
    for raw in lines:
        line = raw.rstrip("\n")
        if line.startswith(";; Function") or LOOP.match(line):
            cur = {"refs": [], "bytes": 0, "why": "", "at": None} if LOOP.match(line) else None
            if cur is not None:
                loops.append(cur)
            continue
        if cur is None:
            continue
        # (references only up to the loop's outcome: what follows it in the block is the
        # basic-block vectoriser's analysis of the function)
        if (m := DATAREF.match(line)) and cur["at"] is None:
            cur["refs"].append([m["ref"], None])
        elif (m := STEP.match(line)) and cur["at"] is None and cur["refs"] and cur["refs"][-1][1] is None:
            cur["refs"][-1][1] = m["step"].strip()
        elif m := VECTORISED.match(line):
            cur["bytes"] = max(cur["bytes"], int(m["bytes"]))
            cur["at"] = cur["at"] or (m["file"], int(m["line"]), int(m["col"]))
        elif m := SCALAR.match(line):
            cur["at"] = cur["at"] or (m["file"], int(m["line"]), int(m["col"]))
        elif (m := WHY.match(line)) and not cur["why"]:
            cur["why"] = m["why"].strip()
    for lp in loops:
        lp["lanes"] = bool(lp["refs"]) and all(LANE_ARRAY.match(r) or step == "0" for r, step in lp["refs"])
        del lp["refs"]
    return [lp for lp in loops if lp["at"] is not None]


def vector_report(target: str, source: str) -> list[dict]:
    """For one source and target: the loops GCC analysed in it (analysed_loops), less the
    per-lane loops of reductions, each with its line and column in the source."""
    compiler, march = TARGETS[target]
    unit = HEADER_UNITS.get(source)
    # the dump is ~100 MB for flow.cpp: read from the pipe, never written to disk
    cmd = [compiler, *FLAGS, *SOURCES.get(source, []), *PATH_FLAGS.get((source, target), []), march,
           f"-I{ROOT / 'cpp'}", "-c", *(["-x", "c++", "-"] if unit else [str(ROOT / source)]),
           "-o", "/dev/null", "-fdump-tree-vect-details=/dev/stdout"]
    with subprocess.Popen(cmd, stdin=subprocess.PIPE if unit else subprocess.DEVNULL, stdout=subprocess.PIPE,
                          stderr=subprocess.DEVNULL, text=True) as proc:
        if unit:
            proc.stdin.write(unit)
            proc.stdin.close()
        loops = analysed_loops(proc.stdout)
    if proc.returncode:
        raise subprocess.CalledProcessError(proc.returncode, cmd)
    return [{"file": Path(lp["at"][0]).name, "line": lp["at"][1], "col": lp["at"][2], "bytes": lp["bytes"],
             "why": lp["why"]} for lp in loops if not lp["lanes"]]


def loop_widths(targets: list[str], jobs: int = 2) -> list[dict]:
    """Per marked loop: source, line, function, statement, the vector bytes per target (the widest
    of its compiled versions; 0: all scalar) and, per target, why a version of it stayed scalar
    ("" if none did), the targets that compile it (PATH_ONLY) and whether GCC reported it per target."""
    with ThreadPoolExecutor(jobs) as pool:
        futures = {(t, s): pool.submit(vector_report, t, s) for t in targets for s in SOURCES}
        reports = {key: f.result() for key, f in futures.items()}
    rows, matched = [], set()
    for s in [*SOURCES, *INLINED_INTO]:
        lines = (ROOT / s).read_text().splitlines()
        loops = marked_loops(s, lines)
        # (marked_loops gives a marked loop's pragma line, an unmarked loop's own)
        unmarked = {line for line, _ in loops if not lines[line - 1].strip().startswith("#pragma omp simd")}
        # the reports at this file's lines, from its own compilation or those of the sources that
        # inline it (a header's loop: one report per instance)
        found = {t: [lp for u in INLINED_INTO.get(s, [s]) for lp in reports[(t, u)] if lp["file"] == Path(s).name]
                 for t in targets}
        for k, (line, stmt) in enumerate(loops):
            following = loops[k + 1][0] if k + 1 < len(loops) else line + SPAN
            end = line + 1 if line in unmarked else min(following, line + SPAN, next_loop(lines, line + 1))
            mine = {t: [lp for lp in found[t] if line <= lp["line"] < end] for t in targets}
            widths = {t: max([lp["bytes"] for lp in mine[t]], default=0) for t in targets}
            # a version left scalar: reported at the line and column of a vectorised one (a loop
            # at another line of the span is another loop, e.g. the row ends' short loops)
            vec_at = {t: {(lp["line"], lp["col"]) for lp in mine[t] if lp["bytes"]} for t in targets}
            scalar = {t: next((lp["why"] or "couldn't vectorize loop" for lp in mine[t]
                               if not lp["bytes"] and (lp["line"], lp["col"]) in vec_at[t]), "") for t in targets}
            body = lines[line].strip() if line in unmarked else ""  # an unmarked loop's first body line
            known = {t: why for (src, key, t), why in KNOWN_SCALAR.items() if src == s and key in (stmt, body)}
            head = " ".join(x.strip() for x in lines[line - 1:line + 3])
            key = next((k for (src, k) in PATH_ONLY if src == s and k in head), None)
            compiled = [t for t in targets if key is None or t in PATH_ONLY[(s, key)]]
            if key is not None:
                matched.add((s, key))
            rows.append({"source": s, "line": line, "function": function_of(lines, line), "loop": stmt,
                         "bytes": widths, "scalar_version": scalar, "known_scalar": known,
                         "compiled_on": compiled, "reported": {t: bool(mine[t]) for t in targets}})
    # (a key that no loop matches any more would silently assert that loop on every path)
    unmatched = [key for (src, key) in PATH_ONLY if src in SOURCES and (src, key) not in matched]
    if unmatched:
        raise ValueError(f"PATH_ONLY: no marked loop matches {unmatched}")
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
         f"Flags: `{' '.join(FLAGS)}` (the product's; the DEM's and the coupling's sources also `-fno-math-errno`, the coupling's avx512 `-mprefer-vector-width=512`). The loops: every "
         "`#pragma omp simd` loop of the sources, and the unmarked loops of UNMARKED (the DEM's batched contact pass, the coupling's "
         "drag, exchange and deposit passes; `exchange.hpp` through the coupling module's two entry points, with its flags). A compiler report "
         "(GCC's vectoriser dump, less the per-lane loops that a reduction's lowering adds), not a timing: the same on any host and "
         "under any load. Each cell: the widest vector GCC used for the loop (bytes; 16 = SSE2 or NEON, 32 = AVX2, "
         "64 = AVX-512), or **scalar**; \"+ scalar\" where another compiled version of the loop (a template, a "
         "generic lambda, a clone GCC made) stayed scalar.", "",
         "| source | line | function | loop | " + " | ".join(targets) + " |",
         "|---|---|---|---|" + "---|" * len(targets)]
    for r in rows:
        cells = [(str(r["bytes"][t]) + (" + scalar" if r["scalar_version"][t] else "")) if r["bytes"][t]
                 else "not compiled" if t not in r["compiled_on"]
                 else "**scalar**" + (" (known)" if t in r["known_scalar"] else "") for t in targets]
        loop = r["loop"].replace("|", "\\|")
        if len(loop) > 60:
            loop = loop[:57] + "..."
        L.append(f"| `{Path(r['source']).name}` | {r['line']} | `{r['function']}` | `{loop}` | " + " | ".join(cells) + " |")
    counts = {t: sum(1 for r in rows if r["bytes"][t] and not r["scalar_version"][t]) for t in targets}
    compiled = {t: sum(1 for r in rows if t in r["compiled_on"]) for t in targets}
    L += ["", "Vectorised in every compiled version: " + ", ".join(f"{t} {counts[t]} of {compiled[t]}" for t in targets)
          + f" (of the {len(rows)} loops, those the path compiles: PATH_ONLY lists the loops that an `#if` on the "
          "instruction set compiles on some paths only)."]
    L += [f"Known scalar on {t}: `{Path(r['source']).name}` {r['line']} (`{r['function']}`): {r['known_scalar'][t]}."
          for r in rows for t in targets if t in r["known_scalar"] and not r["bytes"][t]]
    L += [""]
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
