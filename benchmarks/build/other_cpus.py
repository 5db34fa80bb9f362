#!/usr/bin/env python
# SPDX-License-Identifier: GPL-3.0-or-later
"""One wheel, many CPUs: a wheel of powderstream built on this machine, installed into a fresh
virtual environment, run on older x86-64 CPUs emulated by qemu's user mode (TCG: every
instruction is decoded against the emulated CPU's features, so one it lacks stops the run with
SIGILL) and on this machine itself. For each CPU: the SIMD path the package picks
(``powderstream --version``), and the SHA-256 of a short four-way coupled run (gas, DEM,
coupling) and of a dense DEM bed (the vectorised contact pass), against those of this machine.
The runs and their hashes are those of ``tests/test_simd_paths.py``.

Not a speed measurement: emulated code runs tens of times slower, and unevenly so per instruction
set. The wall times are given only so that the cost of rerunning is known.

    .venv/bin/python benchmarks/build/other_cpus.py [--wheel dist/powderstream-*.whl]
        [--venv /tmp/powderstream-other-cpus] [--record benchmarks/build/results/other_cpus.md]
"""

from __future__ import annotations

import argparse
import glob
import importlib.util
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]

#: qemu CPU model -> (the OpenBLAS core to name, what it stands for). numpy's bundled OpenBLAS
#: picks its Haswell kernels on every emulated CPU (OPENBLAS_VERBOSE=2), which stop with SIGILL on
#: those without AVX2; naming a core that CPU has keeps the check about powderstream's code.
MODELS = {
    "Nehalem": ("Nehalem", "Intel 2008: x86-64-v2 (SSE4.2, POPCNT), no AVX; the oldest CPU numpy 2 runs on"),
    "Westmere": ("Nehalem", "Intel 2010: x86-64-v2 + AES, no AVX"),
    "SandyBridge": ("Sandybridge", "Intel 2011: AVX, no AVX2 or FMA"),
    "IvyBridge": ("Sandybridge", "Intel 2012: AVX, F16C, no AVX2 or FMA"),
    "Haswell": ("Haswell", "Intel 2013: x86-64-v3 (AVX2, FMA, BMI2), no AVX-512"),
    "Skylake-Client": ("Haswell", "Intel 2015 desktop: x86-64-v3, no AVX-512"),
    "EPYC-Rome": ("Zen", "AMD Zen 2 (2019): x86-64-v3, no AVX-512"),
    "EPYC-Milan": ("Zen", "AMD Zen 3 (2021): x86-64-v3, no AVX-512"),
}

_VERSION = "import sys; sys.argv = ['powderstream', '--version']; from powderstream.cli import main; main()"


def snippets() -> dict[str, str]:
    """The coupled run and the dense bed of tests/test_simd_paths.py (one source for both)."""
    spec = importlib.util.spec_from_file_location("simd_paths", ROOT / "tests" / "test_simd_paths.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return {"coupled": mod._RUN, "bed": mod._BED.replace("sys.argv[1]", repr(str(ROOT)))}


def build_wheel(into: Path) -> Path:
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(into), str(ROOT)], check=True)
    return Path(sorted(glob.glob(str(into / "powderstream-*.whl")))[-1])


def fresh_venv(where: Path, wheel: Path) -> Path:
    if where.exists():
        shutil.rmtree(where)
    subprocess.run([sys.executable, "-m", "venv", str(where)], check=True)
    py = where / "bin" / "python"
    # pytest: the dense bed's set-up lives in tests/dem/test_threads.py, which imports it
    subprocess.run([str(py), "-m", "pip", "install", "-q", str(wheel), "pytest"], check=True)
    return py


def run(py: Path, model: str | None, code: str, argv: list[str], cwd: Path) -> tuple[subprocess.CompletedProcess, float]:
    env = {k: v for k, v in os.environ.items() if k not in ("POWDERSTREAM_SIMD", "OMP_WAIT_POLICY", "GOMP_SPINCOUNT")}
    env["OMP_NUM_THREADS"] = "1"
    cmd = [str(py), "-c", code, *argv]
    if model is not None:
        env["OPENBLAS_CORETYPE"] = MODELS[model][0]
        cmd = ["qemu-x86_64", "-cpu", model, *cmd]
    t0 = time.perf_counter()
    r = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=cwd, timeout=1800)
    return r, time.perf_counter() - t0


def one_cpu(py: Path, model: str | None, codes: dict[str, str], work: Path) -> dict:
    row: dict = {"cpu": model or "this machine"}
    r, _ = run(py, model, _VERSION, [], work)
    row["version"] = next((x for x in r.stdout.splitlines() if x.startswith("SIMD path:")), f"rc {r.returncode}")
    for name, code in codes.items():
        out = work / f"{name}-{model or 'native'}"
        r, wall = run(py, model, code, [str(out)], work)
        if r.returncode != 0:
            row[name] = {"rc": r.returncode, "stderr": r.stderr[-400:], "wall_s": wall}
            continue
        res = json.loads(r.stdout.strip().splitlines()[-1])
        row[name] = {"path": res["path"], "hash": res["hash"], "wall_s": wall}
    print(json.dumps(row), flush=True)
    return row


def cpu_info() -> dict:
    from powderstream.simulation.provenance import machine_summary

    m = machine_summary()
    return {"cpu": m["cpu"], "simd_flags": m["simd_flags"], "cores": m["logical_cores"], "load": os.getloadavg()}


def write_md(rec: dict, path: Path) -> None:
    rows = rec["rows"]
    native = rows[0]
    lines = [f"# {path.stem}", "", f"Command: `{rec['command']}`", "",
             f"This machine (the native runs): {rec['machine']['cpu']}, SIMD flags "
             f"{' '.join(rec['machine']['simd_flags'])}, {rec['machine']['cores']} cores, load average at the start "
             f"{', '.join(f'{x:.2f}' for x in rec['machine']['load'])}; {rec['qemu']}; wheel `{rec['wheel']}` "
             f"({'built by this script from' if rec.get('wheel_built_here') else 'given; this script ran from'} "
             f"git {rec['git']}), installed with its dependencies into a fresh virtual environment "
             f"(`{rec['venv']}`); one thread.", "",
             "| CPU (qemu model) | what it stands for | `powderstream --version` | coupled run | dense bed |",
             "|---|---|---|---|---|"]
    for r in rows:
        cells = []
        for name in ("coupled", "bed"):
            x = r[name]
            if "hash" not in x:
                cells.append(f"failed (exit {x['rc']})")
                continue
            same = "same bits" if x["hash"] == native[name]["hash"] else "**differs**"
            cells.append(f"{x['path']}: `{x['hash'][:16]}` {same} ({x['wall_s']:.0f} s)")
        what = MODELS[r["cpu"]][1] if r["cpu"] in MODELS else "native, no emulation"
        lines.append(f"| {r['cpu']} | {what} | {r['version'].removeprefix('SIMD path: ')} | {cells[0]} | {cells[1]} |")
    lines += ["", "Hashes: SHA-256 (first 16 hex digits) of the gas fields, the particle state and the exact "
              "figures of the summary (coupled run: the small nozzle, 20 steady steps, 0.3 ms of four-way stream) "
              "and of the end state of a 300-step dense bed (tests/dem/test_threads.py); \"same bits\": equal to "
              "this machine's own. The seconds are emulated wall times (not a speed figure)."]
    path.write_text("\n".join(lines) + "\n")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--wheel", default=None, help="a built wheel (default: build one with pip wheel)")
    ap.add_argument("--venv", default=str(Path(tempfile.gettempdir()) / "powderstream-other-cpus"))
    ap.add_argument("--models", nargs="*", default=list(MODELS), choices=list(MODELS))
    ap.add_argument("--record", default=str(HERE / "results" / "other_cpus.md"))
    a = ap.parse_args()
    if platform.machine().lower() not in ("x86_64", "amd64") or shutil.which("qemu-x86_64") is None:
        print("other_cpus.py: needs an x86-64 machine with qemu-x86_64 (Debian: qemu-user)", file=sys.stderr)
        return 2
    work = Path(tempfile.mkdtemp(prefix="powderstream-other-cpus-"))
    wheel = Path(a.wheel) if a.wheel else build_wheel(work / "dist")
    py = fresh_venv(Path(a.venv), wheel)
    codes = snippets()
    git = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
    qemu = subprocess.run(["qemu-x86_64", "--version"], capture_output=True, text=True).stdout.splitlines()[0]
    rec = {"command": " ".join(["python", *sys.argv]), "machine": cpu_info(), "wheel": wheel.name, "git": git,
           "wheel_built_here": not a.wheel, "venv": a.venv, "qemu": qemu, "rows": []}
    rec["rows"].append(one_cpu(py, None, codes, work))
    for m in a.models:
        rec["rows"].append(one_cpu(py, m, codes, work))
    Path(a.record).with_suffix(".json").write_text(json.dumps(rec, indent=1) + "\n")
    write_md(rec, Path(a.record))
    print(f"wrote {a.record}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
