#!/usr/bin/env python
# SPDX-License-Identifier: GPL-3.0-or-later
"""The gas solver, the exchange and the DEM on ARM: the same bits as on x86-64?

No ARM machine is at hand, so the gas solver's driver (``kernels_simd.cpp``: the product's
``flow.cpp`` and ``poisson.cpp``) is cross-compiled for aarch64 (``aarch64-linux-gnu-g++
-march=armv8-a``: NEON, the product's aarch64 path) and run under ``qemu-aarch64`` (user-mode
emulation: it executes the ARM instructions, so the arithmetic is the ARM build's, but its timings
mean nothing). The x86-64 builds are this machine's paths (baseline, avx2, avx512 where the CPU has
it). Every build gets the product's floating-point flags (``-O3 -ffp-contract=off
-fno-trapping-math``) and runs the same steps from the same state on 1 and 2 OpenMP threads: a lid
cavity of 48^3 cells (above the threading threshold) and the default nozzle's gas flow (539k
cells, solid body, free sides; the state of ``kernels_simd.py``). The coupling's exchange and
deposit (``benchmarks/coupling/exchange_phases.cpp check``, with the coupling module's flags:
Stokes and Schiller-Naumann drag, the latter through the C library's ``pow``) run the same way on
20,000 particles in a stream and a random layout. The DEM (``benchmarks/dem/dense_bed_bits.cpp``
with the product's ``cpp/dem`` sources and the DEM module's flags) runs a dense bed of 9261 spheres,
Hertz-Mindlin with friction and damping, 300 steps in the global mode. Equal hashes = the same
bits.

    apt-get install g++-aarch64-linux-gnu qemu-user    # Debian
    .venv/bin/python benchmarks/cfd/aarch64_bits.py [--record benchmarks/cfd/results/aarch64_bits.md]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(ROOT / "src"))

from kernels_simd import DRIVER, cpu_info, nozzle_state, sh  # noqa: E402

FLAGS = ["-std=c++20", "-O3", "-ffp-contract=off", "-fno-trapping-math", "-fopenmp"]
X86 = {"baseline": "-march=x86-64", "avx2": "-march=x86-64-v3", "avx512": "-march=x86-64-v4"}
CROSS = "aarch64-linux-gnu-g++"
QEMU = ["qemu-aarch64", "-L", "/usr/aarch64-linux-gnu"]


EXCHANGE = ROOT / "benchmarks/coupling/exchange_phases.cpp"
COUPLING_FLAGS = ["-DNDEBUG", "-fno-math-errno"]  # the coupling module's additions (CMakeLists.txt)
BED = ROOT / "benchmarks/dem/dense_bed_bits.cpp"
DEM_FLAGS = ["-fno-math-errno"]  # the DEM module's addition (CMakeLists.txt)


def build(compiler: str, march: str, out: Path) -> Path:
    files = [DRIVER, ROOT / "cpp/cfd/flow.cpp", ROOT / "cpp/cfd/poisson.cpp"]
    sh([compiler, *FLAGS, march, f"-I{ROOT / 'cpp'}", *map(str, files), "-o", str(out)])
    return out


def build_exchange(compiler: str, march: str, out: Path) -> Path:
    sh([compiler, *FLAGS, *COUPLING_FLAGS, march, f"-I{ROOT / 'cpp'}", str(EXCHANGE), "-o", str(out)])
    return out


def build_dem(compiler: str, march: str, out: Path) -> Path:
    sources = [BED, *sorted((ROOT / "cpp" / "dem").glob("*.cpp"))]
    sh([compiler, *FLAGS, *DEM_FLAGS, march, f"-I{ROOT / 'cpp'}", *map(str, sources), "-o", str(out)])
    return out


def run(cmd: list[str], threads: int) -> dict:
    env = dict(os.environ, OMP_NUM_THREADS=str(threads), OMP_WAIT_POLICY="PASSIVE")
    t0 = time.perf_counter()
    out = subprocess.run(cmd, check=True, capture_output=True, text=True, env=env).stdout
    r = json.loads(out.strip().splitlines()[-1])
    return {"hash": r.get("hash", r.get("bits")), "size": r.get("cells", r.get("particles")),
            "wall_s": time.perf_counter() - t0}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=3, help="steps per case after the driver's 2 warm-up steps")
    ap.add_argument("--work", type=Path, default=Path(tempfile.gettempdir()) / "powderstream-kernels-simd")
    ap.add_argument("--record", type=Path, default=None)
    a = ap.parse_args()
    for tool in (CROSS, QEMU[0]):
        if shutil.which(tool) is None:
            raise SystemExit(f"{tool} not found: apt-get install g++-aarch64-linux-gnu qemu-user")
    a.work.mkdir(parents=True, exist_ok=True)
    info = cpu_info()
    flags = set(info["simd_flags"])
    paths = ["baseline", "avx2"] + (["avx512"] if {"avx512f", "avx512vl"} <= flags else [])
    exe = {p: build("g++", X86[p], a.work / f"bits-x86-{p}") for p in paths}
    exe["aarch64 (NEON, qemu)"] = build(CROSS, "-march=armv8-a", a.work / "bits-aarch64")
    exx = {p: build_exchange("g++", X86[p], a.work / f"bits-exchange-x86-{p}") for p in paths}
    exx["aarch64 (NEON, qemu)"] = build_exchange(CROSS, "-march=armv8-a", a.work / "bits-exchange-aarch64")
    exd = {p: build_dem("g++", X86[p], a.work / f"bits-dem-x86-{p}") for p in paths}
    exd["aarch64 (NEON, qemu)"] = build_dem(CROSS, "-march=armv8-a", a.work / "bits-dem-aarch64")
    state = nozzle_state(a.work, 20)
    cases = {"gas: cavity 48^3": (exe, ["cavity", "48", str(a.steps), "1"]),
             "gas: default nozzle": (exe, ["nozzle", str(state), str(a.steps), "1"]),
             "exchange: stream": (exx, ["20000", "stream", "check"]),
             "exchange: random": (exx, ["20000", "random", "check"]),
             "DEM: dense bed": (exd, ["21", "300"])}
    rows = []
    for cname, (builds, args) in cases.items():
        for name, path in builds.items():
            pre = QEMU if name.startswith("aarch64") else []
            for threads in (1, 2):
                r = run([*pre, str(path), *args], threads)
                r.update(case=cname, build=name, threads=threads)
                rows.append(r)
                print(json.dumps(r), flush=True)
    same = {c: len({r["hash"] for r in rows if r["case"] == c}) == 1 for c in cases}
    cmd = "python " + " ".join([str(Path(sys.argv[0]))] + sys.argv[1:])
    lines = ["# The gas solver, the exchange and the DEM on aarch64 (NEON) against x86-64: the same bits?", "",
             "```", cmd, "```", "",
             f"Host: {info['cpu']}; SIMD flags {' '.join(info['simd_flags'])}; {info['cores']} cores; "
             f"{info['compiler']}; cross compiler: {sh([CROSS, '--version']).splitlines()[0]}; "
             f"{sh([QEMU[0], '--version']).splitlines()[0]}. Load (`uptime`) before: {info['uptime']}.",
             f"Flags of every build: `{' '.join(FLAGS)}` and the path's `-march` (the exchange also "
             f"`{' '.join(COUPLING_FLAGS)}`, the DEM `{' '.join(DEM_FLAGS)}`). Gas: {a.steps} steps after the "
             "driver's 2 warm-up steps. "
             "The aarch64 wall times are qemu's emulation, not an ARM machine's.", "",
             "| case | build | threads | cells / particles | hash of the results | wall [s] |",
             "|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['case']} | {r['build']} | {r['threads']} | {r['size']} | `{r['hash']}` | "
                     f"{r['wall_s']:.1f} |")
    lines += ["", "Same bits on every build and thread count: "
              + ", ".join(f"{c}: {'yes' if s else 'NO'}" for c, s in same.items()) + "."]
    text = "\n".join(lines) + "\n"
    print(text)
    if a.record:
        a.record.write_text(text, encoding="utf-8")
    if not all(same.values()):
        raise SystemExit("the builds differ in a bit")


if __name__ == "__main__":
    main()
