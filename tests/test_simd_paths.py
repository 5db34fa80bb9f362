# SPDX-License-Identifier: GPL-3.0-or-later
"""The per-instruction-set builds of the core: every path this CPU runs gives the same bits on a
short coupled run and on a dense DEM bed, the build runs on older CPUs (emulated: the path each
picks, the same bits), the baseline modules carry no AVX instruction (and the avx2 ones no AVX-512),
a bad POWDERSTREAM_SIMD is a clear error, and the OpenMP wait defaults to the package's bounded
spin unless the user set a policy or a spin count. Each check runs in a subprocess: a process imports one path only."""

from __future__ import annotations

import importlib.util
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from powderstream import _core

SPIN_COUNT = _core.SPIN_COUNT

pytestmark = pytest.mark.unit


def _python(code: str, *, env: dict | None = None, cwd: Path | None = None,
            prefix: tuple[str, ...] = ()) -> subprocess.CompletedProcess:
    """`code` in a fresh Python of this environment (run by `prefix`, e.g. an emulator, if given)."""
    full = {k: v for k, v in os.environ.items() if k not in ("POWDERSTREAM_SIMD", "OMP_WAIT_POLICY", "GOMP_SPINCOUNT")}
    full.update(env or {})
    return subprocess.run([*prefix, sys.executable, "-c", code], capture_output=True, text=True, env=full, cwd=cwd,
                          timeout=600)


def _usable() -> list[str]:
    p = _core.simd_paths()
    return [x for x in p["built"] if x in p["supported"]]


# A short coupled run (four-way: drag, DEM with contacts, reaction, gas) of the small nozzle case;
# prints the SHA-256 of the gas fields, the particle state and the summary's exact figures.
_RUN = r"""
import hashlib, json, sys
import numpy as np
from powderstream import _core
from powderstream.simulation import Simulation
from powderstream.simulation.output_folder import prepare_output
from powderstream.verification.protocols.coupling import toy_case

out = sys.argv[1] if len(sys.argv) > 1 else "out"
case = toy_case(cfd__steady_max_steps=20, run__end_time=0.3e-3, powder__mass_flow=60 / 6e4)
prepare_output(out, force=True, resume=False)
sim = Simulation.from_case(case, out, progress=False)
s = sim.execute(case.run.end_time)
sc = sim.scene
h = hashlib.sha256()
for a in (sc.flow.cell_velocity(), *sc.flow.face_fluxes(), sc.system.positions(), sc.system.velocities(),
          sc.system.angular_velocities()):
    h.update(np.ascontiguousarray(a).tobytes())
h.update(json.dumps([s["mass_balance"], s["collisions"], s["coupling"]], sort_keys=True).encode())
print(json.dumps({"path": _core.simd_path(), "hash": h.hexdigest(), "n": int(sc.system.n),
                  "collisions": s["collisions"]}))
"""


def test_every_path_gives_the_same_bits(tmp_path):
    """Same case, seed and thread count on each path the CPU supports: the same bits (the paths
    are compiled with -ffp-contract=off and no reassociation, so they do the same arithmetic)."""
    paths = _usable()
    results = {}
    for p in paths:
        r = _python(f"import sys; sys.argv = ['x', {str(tmp_path / p)!r}]\n" + _RUN, env={"POWDERSTREAM_SIMD": p})
        assert r.returncode == 0, r.stderr[-3000:]
        results[p] = json.loads(r.stdout.strip().splitlines()[-1])
        assert results[p]["path"] == p
    assert results[paths[0]]["n"] > 0  # particles were in flight: the DEM and the coupling ran
    hashes = {p: v["hash"] for p, v in results.items()}
    assert len(set(hashes.values())) == 1, hashes
    if len(paths) == 1:
        pytest.skip(f"this CPU runs one path only ({paths[0]}): nothing to compare it with")


# A dense bed (tests/dem/test_threads.py: ~4 contacts per particle, Hertz-Mindlin with friction
# and damping, contacts opening and closing) on one thread: the contact pass's vectorised lanes
# on each path; prints the SHA-256 of the end state and the contact counts.
_BED = r"""
import hashlib, json, sys
import numpy as np
sys.path.insert(0, sys.argv[1])
from powderstream import _core
from tests.dem.test_threads import run

s, out = run(1, steps=300)
h = hashlib.sha256()
for k in ("x", "v", "w", "coll", "wall", "energy"):
    h.update(np.ascontiguousarray(out[k]).tobytes())
print(json.dumps({"path": _core.simd_path(), "hash": h.hexdigest(), "collisions": int(len(out["coll"])),
                  "open": int(s.stats()["contacts_pp"])}))
"""


def test_dense_bed_same_bits_on_every_path():
    """The DEM's batched contact pass (the contact law vectorised over the touching pairs, written
    with selects) on a contact-rich bed: the same bits on every path the CPU runs."""
    paths = _usable()
    root = Path(__file__).resolve().parents[1]
    results = {}
    for p in paths:
        r = _python(_BED.replace("sys.argv[1]", repr(str(root))), env={"POWDERSTREAM_SIMD": p})
        assert r.returncode == 0, r.stderr[-3000:]
        results[p] = json.loads(r.stdout.strip().splitlines()[-1])
        assert results[p]["path"] == p
    first = results[paths[0]]
    assert first["collisions"] > 100 and first["open"] > 100  # contacts opened during the run
    hashes = {p: v["hash"] for p, v in results.items()}
    assert len(set(hashes.values())) == 1, hashes
    if len(paths) == 1:
        pytest.skip(f"this CPU runs one path only ({paths[0]}): nothing to compare it with")


# Older x86-64 CPUs under qemu's user-mode emulation (TCG): the qemu model, the OpenBLAS core to
# name for numpy and what the model stands for. numpy's bundled OpenBLAS picks its
# Haswell kernels on qemu's emulated CPUs (OPENBLAS_VERBOSE=2: "Core: Haswell"), which stop with
# an illegal instruction on the emulated Nehalem; naming the core keeps the check about our code.
_EMULATED = [
    ("Nehalem", "Nehalem", "x86-64-v2: SSE4.2, no AVX (2008; the oldest CPU numpy 2 runs on)"),
    ("Haswell", "Haswell", "x86-64-v3: AVX2 and FMA, no AVX-512 (2013; AMD Zen 1-3 alike)"),
]

_CPU_PATHS = "from powderstream._core import _common; print(','.join(_common.cpu_paths()))"


def _qemu_x86() -> str | None:
    import platform

    if platform.machine().lower() not in ("x86_64", "amd64"):
        return None
    return shutil.which("qemu-x86_64")


def _emulated(model: str, blas: str, code: str) -> subprocess.CompletedProcess:
    """`code` run by this Python under qemu-x86_64 emulating the CPU `model` (one thread)."""
    return _python(code, env={"OPENBLAS_CORETYPE": blas, "OMP_NUM_THREADS": "1"},
                   prefix=(_qemu_x86(), "-cpu", model))


def _emulation_runs(out: Path) -> dict[str, str]:
    """The coupled run (writing under `out`) and the dense bed, as code for a fresh Python."""
    root = Path(__file__).resolve().parents[1]
    return {"coupled": f"import sys; sys.argv = ['x', {str(out)!r}]\n" + _RUN,
            "bed": _BED.replace("sys.argv[1]", repr(str(root)))}


@pytest.fixture(scope="module")
def native_results(tmp_path_factory) -> dict[str, dict]:
    """The emulated runs' results on this machine's own best path, computed once for every model."""
    res = {}
    for name, code in _emulation_runs(tmp_path_factory.mktemp("native")).items():
        r = _python(code)
        assert r.returncode == 0, r.stderr[-3000:]
        res[name] = json.loads(r.stdout.strip().splitlines()[-1])
    return res


@pytest.mark.skipif(_qemu_x86() is None, reason="no qemu-x86_64 (package qemu-user) on an x86-64 machine")
@pytest.mark.parametrize("model, blas, what", _EMULATED, ids=[m[0] for m in _EMULATED])
def test_one_build_runs_on_an_older_cpu(model, blas, what, tmp_path, native_results):
    """The installed build on an older CPU, emulated instruction by instruction (an instruction
    that CPU lacks stops the run with SIGILL): it picks the best path that CPU runs, and the short
    coupled run and the dense bed give the same bits as on this machine's own best path. So a
    build made on an AVX-512 machine runs on a cluster's older nodes."""
    r = _emulated(model, blas, _CPU_PATHS)
    assert r.returncode == 0, r.stderr[-3000:]
    supported = r.stdout.strip().splitlines()[-1].split(",")
    built = _core.simd_paths()["built"]
    expect = [p for p in built if p in supported][-1]
    if model == "Nehalem":
        assert supported == ["baseline"], supported  # no AVX: the check that baseline has none
    elif expect != "avx2":
        pytest.skip(f"this qemu's {model} supports {supported} (no x86-64-v3), or no avx2 path is built ({built})")
    for name, code in _emulation_runs(tmp_path / "there").items():
        there = _emulated(model, blas, code)
        assert there.returncode == 0, f"{name} on {model} ({what}): " + there.stderr[-3000:]
        a = native_results[name]
        b = json.loads(there.stdout.strip().splitlines()[-1])
        assert b["path"] == expect, (name, b["path"], expect)
        assert b["hash"] == a["hash"], (name, model, b["path"], a["path"])


def _objdump() -> str | None:
    return shutil.which("objdump")


def _vector_registers(so: Path) -> set[str]:
    """The vector register classes (xmm, ymm, zmm) used by the machine code of ``so``."""
    out = subprocess.run([_objdump(), "-d", "--no-show-raw-insn", str(so)], capture_output=True, text=True,
                         timeout=600).stdout
    return set(re.findall(r"%([xyz]mm)\d", out))


def _module_file(name: str) -> Path | None:
    spec = importlib.util.find_spec(f"powderstream._core.{name}")
    return Path(spec.origin) if spec is not None and spec.origin else None


@pytest.mark.skipif(_objdump() is None, reason="objdump (binutils) is not installed")
def test_baseline_modules_have_no_avx_and_avx2_no_avx512():
    """The baseline path runs on any x86-64 CPU: no ymm/zmm register in its code (nor in
    _common's, which answers the CPU query); the avx2 path uses 256-bit registers and no 512-bit
    one (it runs on AVX2 CPUs without AVX-512)."""
    import platform

    if platform.machine().lower() not in ("x86_64", "amd64"):
        pytest.skip("the instruction-set paths are x86-64's")
    built = _core.simd_paths()["built"]
    checked = []
    for path in ("baseline", "avx2"):
        if path not in built:
            continue
        for mod in ("_dem", "_cfd", "_coupling"):
            so = _module_file(f"{mod}_{path}")
            assert so is not None and so.is_file(), f"{mod}_{path} is listed as built but not found"
            regs = _vector_registers(so)
            if path == "baseline":
                assert not regs & {"ymm", "zmm"}, f"{so.name} uses {sorted(regs)}"
            else:
                assert "zmm" not in regs, f"{so.name} uses zmm"
                assert "ymm" in regs, f"{so.name} has no 256-bit code: built without -march=x86-64-v3?"
            checked.append(so.name)
    common = _module_file("_common")
    regs = _vector_registers(common)
    assert not regs & {"ymm", "zmm"}, f"{common.name} uses {sorted(regs)}"
    assert checked, f"no baseline or avx2 path built ({built})"


def test_bad_simd_value_is_a_clear_error(tmp_path):
    """A value that is no path, or a path this CPU cannot run: one message naming the variable,
    the value and the accepted values; `powderstream check` refuses it with exit status 2."""
    r = _python("from powderstream._core import _cfd", env={"POWDERSTREAM_SIMD": "sse9"})
    assert r.returncode != 0
    last = r.stderr.strip().splitlines()[-1]
    assert "POWDERSTREAM_SIMD = 'sse9'" in last and "accepted values: best, baseline" in last, last
    cli = subprocess.run([sys.executable, "-m", "powderstream", "check"], capture_output=True, text=True,
                         env={**os.environ, "POWDERSTREAM_SIMD": "sse9"}, timeout=600)
    assert cli.returncode == 2, cli.stdout[-500:] + cli.stderr[-500:]
    assert "Traceback" not in cli.stderr and "POWDERSTREAM_SIMD = 'sse9'" in cli.stderr, cli.stderr
    unsupported = [p for p in _core.PATHS if p not in _usable()]
    for p in unsupported:
        r = _python("from powderstream._core import _dem", env={"POWDERSTREAM_SIMD": p})
        assert r.returncode != 0 and f"POWDERSTREAM_SIMD = '{p}'" in r.stderr, r.stderr[-500:]


def test_check_and_version_print_the_path(tmp_path):
    """`powderstream --version` names the path in use, the paths built and the CPU."""
    r = subprocess.run([sys.executable, "-m", "powderstream", "--version"], capture_output=True, text=True,
                       env={**os.environ, "POWDERSTREAM_SIMD": "baseline"}, timeout=600)
    assert r.returncode == 0, r.stderr
    line = [x for x in r.stdout.splitlines() if x.startswith("SIMD path:")]
    assert line and line[0].startswith("SIMD path: baseline (built: ") and "CPU: " in line[0], r.stdout


_POLICY = r"""
import json, os
from powderstream._core import _common  # loads the OpenMP runtime
print(json.dumps([os.environ.get("OMP_WAIT_POLICY"), os.environ.get("GOMP_SPINCOUNT")]))
"""


@pytest.mark.parametrize("env, expect, count", [
    ({}, [None, str(SPIN_COUNT)], str(SPIN_COUNT)),
    ({"OMP_WAIT_POLICY": "active"}, ["active", None], "30000000000"),
    ({"OMP_WAIT_POLICY": "passive"}, ["passive", None], "0"),
    ({"GOMP_SPINCOUNT": "10000"}, [None, "10000"], "10000"),
])
def test_wait_default_bounded_spin_and_user_setting_wins(env, expect, count):
    """The package sets GOMP_SPINCOUNT to its bounded spin before the OpenMP runtime loads, unless
    the user set OMP_WAIT_POLICY or GOMP_SPINCOUNT; the runtime's own report (OMP_DISPLAY_ENV)
    shows the spin count it took (PASSIVE: none; ACTIVE: libgomp's own, 3e10)."""
    r = _python(_POLICY, env={**env, "OMP_DISPLAY_ENV": "VERBOSE"})
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout.strip().splitlines()[-1]) == expect
    shown = re.search(r"GOMP_SPINCOUNT = '(\d+)'", r.stdout + r.stderr)
    if shown is None:
        pytest.skip("this OpenMP runtime does not report its spin count (OMP_DISPLAY_ENV=VERBOSE)")
    assert shown.group(1) == count
