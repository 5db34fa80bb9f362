# SPDX-License-Identifier: GPL-3.0-or-later
"""The momentum sweep's vector loops under CPU models: llvm-mca's cycles per iteration.

The speed of the sweep on an AVX2 machine is an aim of its own, but the machine at hand may be
another one (an AVX-512 part, a shared host whose timings scatter). llvm-mca (LLVM's machine
code analyser) runs a loop's instructions through the scheduling model of a named CPU and
reports the cycles one iteration takes in the steady state: no timing, so the same figure on any
host and in any load. This script compiles `cpp/cfd/flow.cpp` for the avx2 path (the product's
flags with `-march=x86-64-v3`; `--isa avx512`: x86-64-v4) from this tree and from a base commit,
finds in each component's sweep (`Flow::hop_component<C, true>`, van Leer limited, the parallel
region that holds the plain runs' shared kernel, the x-flux pass and the runs with mirror flags)
every innermost loop with a vector division (each limited flux has one), and prints per loop its
instructions, divisions and cycles per iteration (4 faces, 8 on avx512) under each model, old
against new.

A model is not the machine: it leaves out the caches and the memory (the sweep reads its arrays
from L2 and DRAM), the loop's entry and the scalar ends of the rows. Read the ratios, which
compare the same loop of two builds under the same model.

    .venv/bin/python benchmarks/cfd/sweep_mca.py [--base baf3493] [--isa avx2|avx512]
        [--mcpu znver3 skylake] [--out benchmarks/cfd/results/sweep_mca.json]

Needs `llvm-mca` (Debian: package llvm, or llvm-mca-14 of llvm-14) and `objdump`.
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from kernels_simd import MARCH, PRODUCT_FLAGS, ROOT, cpu_info, sources  # noqa: E402

FUNCTION = re.compile(r"^[0-9a-f]+ <(.*)>:$")
SWEEP = re.compile(r"Flow::hop_component<([012]), true>\(\) \[clone \._omp_fn\.0\]")
INSN = re.compile(r"^\s+([0-9a-f]+):\s+(.*)$")
JUMP = re.compile(r"^(j[a-z]+)\s+([0-9a-f]+)\b")


def llvm_mca() -> str:
    for name in ("llvm-mca", "llvm-mca-16", "llvm-mca-15", "llvm-mca-14"):
        if shutil.which(name):
            return name
    sys.exit("sweep_mca.py: llvm-mca not found (Debian: apt-get install llvm)")


def sweep_functions(obj: Path) -> dict[int, list[tuple[int, str]]]:
    """The instructions (address, text) of the parallel region of each component's sweep."""
    out = subprocess.run(["objdump", "-d", "--no-show-raw-insn", "-C", str(obj)], check=True,
                         capture_output=True, text=True).stdout
    funcs: dict[int, list[tuple[int, str]]] = {}
    cur = None
    for line in out.splitlines():
        m = FUNCTION.match(line)
        if m:
            s = SWEEP.search(m.group(1))
            cur = int(s.group(1)) if s else None
            if cur is not None:
                funcs[cur] = []
            continue
        if cur is not None:
            m = INSN.match(line)
            if m:
                text = re.sub(r"\s+<[^>]*>", "", m.group(2)).split("#")[0].strip()
                funcs[cur].append((int(m.group(1), 16), text))
    return funcs


def division_loops(insns: list[tuple[int, str]], reg: str = "ymm") -> list[list[str]]:
    """The innermost loops (a backward jump and the instructions from its target on, holding no
    other backward jump) that hold a vector division, as assembly llvm-mca reads."""
    at = {a: k for k, (a, _) in enumerate(insns)}
    spans = []
    for k, (a, text) in enumerate(insns):
        m = JUMP.match(text)
        if m and int(m.group(2), 16) < a and int(m.group(2), 16) in at:
            spans.append((at[int(m.group(2), 16)], k))
    inner = [s for s in spans if not any(t != s and s[0] <= t[0] and t[1] <= s[1] for t in spans)]
    loops = []
    for k0, k1 in inner:
        body = [t for _, t in insns[k0:k1 + 1]]
        if not any(t.startswith("vdivpd") and reg in t for t in body):
            continue
        body[-1] = JUMP.match(body[-1]).group(1) + " .Lloop"
        # a jump out of the loop (none in these branch-free loops) would not assemble: drop it
        body = [t for t in body[:-1] if not JUMP.match(t)] + [body[-1]]
        loops.append(body)
    return loops


def cycles(mca: str, body: list[str], mcpu: str, iterations: int = 300) -> float:
    with tempfile.NamedTemporaryFile("w", suffix=".s", delete=False) as f:
        f.write(".Lloop:\n" + "\n".join(body) + "\n")
    out = subprocess.run([mca, f"-mcpu={mcpu}", f"-iterations={iterations}", f.name], check=True,
                         capture_output=True, text=True).stdout
    Path(f.name).unlink()
    total = int(re.search(r"Total Cycles:\s+(\d+)", out).group(1))
    return total / iterations


def analyse(src: Path, work: Path, tag: str, mca: str, mcpus: list[str], isa: str = "avx2") -> list[dict]:
    obj = work / f"flow-{tag}.o"
    subprocess.run(["g++", "-std=c++20", *PRODUCT_FLAGS, MARCH[isa], "-fopenmp", f"-I{src / 'cpp'}",
                    "-c", str(src / "cpp/cfd/flow.cpp"), "-o", str(obj)], check=True)
    rows = []
    for comp, insns in sorted(sweep_functions(obj).items()):
        for body in division_loops(insns, "zmm" if isa == "avx512" else "ymm"):
            divs = sum(t.startswith("vdivpd") for t in body)
            rows.append({"component": "uvw"[comp], "divisions": divs, "instructions": len(body),
                         "stack_operands": sum("(%rsp)" in t for t in body),
                         "cycles": {m: round(cycles(mca, body, m), 2) for m in mcpus}})
    return rows


def kind(divs: int) -> str:
    return {1: "x-flux pass", 2: "plain runs (shared fluxes)"}.get(divs, "runs with mirror flags")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--base", default="baf3493", help="commit to compare with")
    ap.add_argument("--mcpu", nargs="+", default=None,
                    help="llvm-mca CPU models (default: znver3 skylake for avx2, icelake-server skylake-avx512 for avx512)")
    ap.add_argument("--isa", choices=["avx2", "avx512"], default="avx2", help="the path compiled")
    ap.add_argument("--out", default=None, help="JSON record")
    a = ap.parse_args()
    a.mcpu = a.mcpu or (["icelake-server", "skylake-avx512"] if a.isa == "avx512" else ["znver3", "skylake"])
    mca = llvm_mca()
    rec = {"command": "python benchmarks/cfd/sweep_mca.py " + " ".join(sys.argv[1:]),
           "started": time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()), "host": cpu_info(),
           "llvm_mca": next((ln.strip() for ln in subprocess.run([mca, "--version"], capture_output=True, text=True)
                             .stdout.splitlines() if "version" in ln), mca),
           "base": a.base, "isa": a.isa, "flags": [*PRODUCT_FLAGS, MARCH[a.isa]], "mcpu": a.mcpu}
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        src = sources(a.base, work)
        rec["old"] = analyse(src["old"], work, "old", mca, a.mcpu, a.isa)
        rec["new"] = analyse(src["new"], work, "new", mca, a.mcpu, a.isa)
    print(f"# The momentum sweep's division loops under llvm-mca ({rec['llvm_mca']}), {a.isa} path\n")
    print(f"Command: `{rec['command']}` ({rec['started']}); old = {a.base}, new = this tree.\n")
    h = rec["host"]
    print(f"Host (where it was compiled; the models' figures do not depend on it): {h['cpu']}, SIMD flags "
          f"{', '.join(h['simd_flags'])}, {h['cores']} cores, {h['compiler']}; load: {h['uptime']}.\n")
    head = " | ".join(f"{m} old | {m} new | {m} new/old" for m in a.mcpu)
    print(f"| component | loop | divisions | instructions old / new | {head} |")
    print("|---|---|---|---|" + "---|" * (3 * len(a.mcpu)))
    for comp in "uvw":
        old = [r for r in rec["old"] if r["component"] == comp]
        new = [r for r in rec["new"] if r["component"] == comp]
        for o in old:
            same = [n for n in new if n["divisions"] == o["divisions"]]
            if len(same) != 1 or len([x for x in old if x["divisions"] == o["divisions"]]) != 1:
                continue  # several loops with as many divisions: not paired
            n = same[0]
            cells = " | ".join(f"{o['cycles'][m]:.1f} | {n['cycles'][m]:.1f} | {n['cycles'][m] / o['cycles'][m]:.2f}"
                               for m in a.mcpu)
            print(f"| {comp} | {kind(o['divisions'])} | {o['divisions']} | {o['instructions']} / "
                  f"{n['instructions']} | {cells} |")
    lanes = 8 if a.isa == "avx512" else 4
    print(f"\nCycles per iteration of the loop ({lanes} faces), steady state; unpaired loops are in the JSON.")
    if a.out:
        Path(a.out).write_text(json.dumps(rec, indent=1) + "\n")
        print(f"wrote {a.out}", file=sys.stderr)


if __name__ == "__main__":
    main()
