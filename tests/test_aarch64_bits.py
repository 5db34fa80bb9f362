# SPDX-License-Identifier: GPL-3.0-or-later
"""The gas solver, the coupling's exchange and the DEM give the same bits on aarch64 (NEON) as on
x86-64: their stand-alone drivers (benchmarks/cfd/kernels_simd.cpp with the product's flow.cpp and
poisson.cpp; benchmarks/coupling/exchange_phases.cpp; benchmarks/dem/dense_bed_bits.cpp with the
product's cpp/dem sources) are cross-compiled with
aarch64-linux-gnu-g++ -march=armv8-a, run under qemu-aarch64 (which executes the ARM
instructions exactly), and compared with the host's x86-64 build, with the product's
floating-point flags, on 1 and 2 threads. Skipped where the cross tools are missing (.ci/run
installs them) or the host is not x86-64. The full record: benchmarks/cfd/results/aarch64_bits.md."""

from __future__ import annotations

import json
import os
import platform
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FLAGS = ["-std=c++20", "-O3", "-ffp-contract=off", "-fno-trapping-math", "-fopenmp", f"-I{ROOT / 'cpp'}"]
GAS = [ROOT / "benchmarks/cfd/kernels_simd.cpp", ROOT / "cpp/cfd/flow.cpp", ROOT / "cpp/cfd/poisson.cpp"]
EXCHANGE = [ROOT / "benchmarks/coupling/exchange_phases.cpp"]
DEM = [ROOT / "benchmarks/dem/dense_bed_bits.cpp", *sorted((ROOT / "cpp/dem").glob("*.cpp"))]
QEMU = ["qemu-aarch64", "-L", "/usr/aarch64-linux-gnu"]

pytestmark = pytest.mark.skipif(
    platform.machine() != "x86_64" or not all(shutil.which(t) for t in ("aarch64-linux-gnu-g++", "qemu-aarch64")),
    reason="needs an x86-64 host with aarch64-linux-gnu-g++ and qemu-aarch64 (apt-get install g++-aarch64-linux-gnu qemu-user)")


def build(compiler: str, march: str, sources: list[Path], extra: list[str], out: Path) -> Path:
    subprocess.run([compiler, *FLAGS, *extra, march, *map(str, sources), "-o", str(out)], check=True,
                   capture_output=True)
    return out


def result_hash(cmd: list[str], threads: int) -> str:
    env = dict(os.environ, OMP_NUM_THREADS=str(threads))
    out = subprocess.run(cmd, check=True, capture_output=True, text=True, env=env, timeout=600).stdout
    r = json.loads(out.strip().splitlines()[-1])
    return r.get("hash", r.get("bits"))


@pytest.mark.parametrize("driver", ["gas", "exchange", "dem"])
def test_same_bits_on_aarch64_and_x86(driver, tmp_path):
    """Gas: a lid cavity of 48^3 cells (above the threading threshold) with limited convection, 2
    warm-up and 3 measured PISO steps. Exchange: Stokes and Schiller-Naumann drag (the C
    library's pow), the deposit and the driver step for 20,000 particles in a stream layout. DEM:
    a dense bed of 9261 spheres (above the renumbering threshold), Hertz-Mindlin with friction
    and damping, 300 steps in the global mode (the batched contact pass, vectorised)."""
    sources, extra, args = {
        "gas": (GAS, [], ["cavity", "48", "3", "1"]),
        "exchange": (EXCHANGE, ["-DNDEBUG", "-fno-math-errno"], ["20000", "stream", "check"]),
        "dem": (DEM, ["-fno-math-errno"], ["21", "300"]),
    }[driver]
    x86 = build("g++", "-march=x86-64", sources, extra, tmp_path / "x86")
    arm = build("aarch64-linux-gnu-g++", "-march=armv8-a", sources, extra, tmp_path / "arm")
    hashes = {(where, t): result_hash(cmd, t)
              for where, cmd in (("x86-64", [str(x86), *args]), ("aarch64", [*QEMU, str(arm), *args]))
              for t in (1, 2)}
    assert len(set(hashes.values())) == 1, hashes
