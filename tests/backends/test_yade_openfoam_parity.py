# SPDX-License-Identifier: GPL-3.0-or-later
"""Results-format parity: one tiny four_way case (0.1 ms, 0.375 mm grid, gas from rest) on the
native backend and on YADE + OpenFOAM; both output folders must hold the same files with the
same layout, so that one tool reads either backend. Skipped when the YADE + OpenFOAM stack is
absent (CI). About 30 s on 2 cores (both backends).
"""

from __future__ import annotations

import re
import warnings
from pathlib import Path

import numpy as np
import pytest

from powderstream.backends.yade_openfoam import stack

warnings.filterwarnings("ignore", module="foamlib")
OK, WHY = stack.stack_available()
pytestmark = pytest.mark.skipif(not OK, reason=f"YADE + OpenFOAM stack not installed: {WHY}")

#: the dem group's entries both backends write; the native summary's other dem entries are the
#: counters of its multi-rate scheduler and insertion (powderstream.dem.System.stats: intervals,
#: free_updates, group_iterations, ...), which have no YADE counterpart (YADE advances every
#: particle at the global contact step)
CORE_DEM = {"contact_law", "contact_step", "flight_step", "multirate", "steps", "inserted",
            "removed", "contacts_pp", "contacts_pw"}


def tiny_case():
    from powderstream.case import Case

    return Case.model_validate({
        "run": {"end_time": 1e-4},
        "cfd": {"steady_max_steps": 0},
        "powder": {"mass_flow": "60 g/min"},
        "domain": {"half_width": "8.5 mm", "z_min": "-1.5 mm", "z_max": "13 mm",
                   "substrate": {"enabled": False, "standoff": "13 mm"},
                   "grid": {"spacing": "0.375 mm", "grading": "uniform"}},
        "outputs": {"planes": ["0.25 mm", "0.5 mm", "0.75 mm"], "snapshot_interval": "0.05 ms",
                    "field_interval": "0.05 ms", "figures": False},
    })


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    from powderstream.backends import yade_openfoam
    from powderstream.simulation import run_case

    base = tmp_path_factory.mktemp("parity")
    case = tiny_case()
    nat = run_case(case, base / "native")
    yof = yade_openfoam.run(case, base / "yof", fluid_ranks=1, progress=False, timeout=300)
    return case, base / "native", nat, base / "yof", yof


def _keys(d: dict, prefix: str = "") -> set[str]:
    out = set()
    for k, v in d.items():
        out.add(prefix + k)
        if isinstance(v, dict) and not ("value" in v and "unit" in v):
            out |= _keys(v, prefix + k + "/")
    return out


def _files(root: Path) -> set[str]:
    return {str(p.relative_to(root)) for p in root.rglob("*") if p.is_file()
            and not str(p.relative_to(root)).startswith("yade-openfoam")
            and p.name not in ("gas_steady.npz", "run.log")}


def test_same_result_files(runs):
    """Both folders: summary.json, crossings.h5, collisions.npz, removals.npz, particles.pvd +
    particles/*.vtp, gas.pvd + gas/*.vtr, and nothing else (the native gas_steady.npz cache and
    run.log, the yade-openfoam working folder aside). The series lengths may differ (the
    native backend writes at its 0.1 ms loop chunks, YADE at the first exchange after each
    interval); every file a .pvd names exists."""
    _, nd, _, yd, _ = runs

    def top(root):
        return {f for f in _files(root) if "/" not in f}

    assert top(nd) == top(yd)
    assert {"summary.json", "crossings.h5", "collisions.npz", "removals.npz", "particles.pvd",
            "gas.pvd"} <= top(yd)
    for root in (nd, yd):
        for pvd in ("particles.pvd", "gas.pvd"):
            named = re.findall(r'file="([^"]+)"', (root / pvd).read_text())
            assert named and all((root / f).is_file() for f in named)


def test_summary_schema_is_the_native_one(runs):
    """Every entry of the native summary is in the yade-openfoam summary (nested keys), except
    the native DEM scheduler's counters (CORE_DEM); every figure has the same unit on both
    sides."""
    _, _, nat, _, yof = runs
    missing = {k for k in _keys(nat) - _keys(yof)
               if not (k.startswith("dem/") and k.split("/")[1] not in CORE_DEM)}
    assert not missing, sorted(missing)
    assert CORE_DEM <= set(yof["dem"]) and CORE_DEM <= set(nat["dem"])
    assert yof["backend"] == "yade-openfoam" and yof["status"] == "completed"

    def units(d, prefix=""):
        for k, v in d.items():
            if isinstance(v, dict) and "unit" in v and "value" in v:
                yield prefix + k, v["unit"]
            elif isinstance(v, dict):
                yield from units(v, prefix + k + "/")

    un, uy = dict(units(nat)), dict(units(yof))
    assert {k: u for k, u in un.items() if k in uy and uy[k] != u} == {}


def test_plane_and_event_files_have_the_native_layout(runs):
    """crossings.h5 loads as PlaneCrossings with the same planes; collisions.npz and
    removals.npz have the same arrays with the same dtypes kind and trailing shapes."""
    from powderstream.outputs.planes import PlaneCrossings

    _, nd, _, yd, _ = runs
    a, b = PlaneCrossings.load(nd / "crossings.h5"), PlaneCrossings.load(yd / "crossings.h5")
    assert np.array_equal(a.planes_z, b.planes_z)
    ca, cb = a.columns(), b.columns()
    assert list(ca) == list(cb) and all(ca[k].dtype == cb[k].dtype for k in ca)
    for name in ("collisions.npz", "removals.npz"):
        with np.load(nd / name) as za, np.load(yd / name) as zb:
            assert set(za.files) == set(zb.files), name
            for k in za.files:
                assert za[k].dtype.kind == zb[k].dtype.kind and za[k].shape[1:] == zb[k].shape[1:], (name, k)
        with np.load(nd / "removals.npz") as za, np.load(yd / "removals.npz") as zb:
            assert list(za["boundary_names"]) == list(zb["boundary_names"])


def _vtk_arrays(path: Path) -> tuple[str, list[str]]:
    text = path.read_text()
    extent = re.search(r'WholeExtent="([^"]+)"', text)
    names = re.findall(r'<DataArray type="\w+" Name="([^"]+)"', text)
    return (extent.group(1) if extent else ""), names


def test_paraview_files_match(runs):
    """The gas .vtr files are on the same rectilinear grid (same extent and face coordinates)
    with the same cell arrays (velocity, p, body_force, solid); the particle .vtp files carry
    the same point arrays."""
    from powderstream.outputs.vtk import decode_array

    _, nd, _, yd, _ = runs
    gn, gy = sorted((nd / "gas").glob("*.vtr")), sorted((yd / "gas").glob("*.vtr"))
    assert _vtk_arrays(gn[-1]) == _vtk_arrays(gy[-1])
    for axis in ("x", "y", "z"):
        pat = rf'Name="{axis}" NumberOfComponents="1" format="binary">\n([^<]+)\n'
        ca = decode_array(re.search(pat, gn[-1].read_text()).group(1), "Float64")
        cb = decode_array(re.search(pat, gy[-1].read_text()).group(1), "Float64")
        assert np.array_equal(ca, cb)
    pn, py = sorted((nd / "particles").glob("*.vtp")), sorted((yd / "particles").glob("*.vtp"))
    assert _vtk_arrays(pn[-1])[1] == _vtk_arrays(py[-1])[1]


def test_mass_balance_is_exact_on_both(runs):
    """Integer book-keeping, no tolerance: injected = in flight + removed (all boundaries) on
    both backends; the same injector (same seed) feeds both, so injected + not yet inserted is
    the same number of events (YADE inserts the events of a CFD step at its end, so up to one
    step's events may still wait at the end of the run)."""
    _, _, nat, yd, yof = runs
    for s in (nat, yof):
        mb = s["mass_balance"]
        assert mb["exact"] is True
        assert mb["injected"] == mb["in_flight"] + sum(mb["removed"].values())
    n, y = nat["mass_balance"], yof["mass_balance"]
    assert n["injected"] + n["not_yet_inserted"] == y["injected"] + y["not_yet_inserted"]
    events = np.load(yd / "yade-openfoam" / "yade" / "insertion.npz")["time"]
    assert y["injected"] + y["not_yet_inserted"] == len(events)
    with np.load(yd / "removals.npz") as z:
        assert len(z["id"]) == sum(y["removed"].values())


def test_gas_mapping_uses_openfoams_own_cell_centres(runs):
    """The OpenFOAM -> block-grid map (fluid_cells.npy, subsetMesh's cell order) is checked
    against OpenFOAM's own cell centres (writeCellCentres on the run's mesh): equal to the block
    cell centres to 1e-10 m (OpenFOAM writes 10 significant digits; a wrong cell would be off
    by a whole cell, 3.75e-4 m)."""
    import shutil
    import subprocess

    from foamlib import FoamFieldFile

    from powderstream.backends.yade_openfoam.translation import grid_nodes

    case, _, _, yd, _ = runs
    d = yd / "yade-openfoam"
    env = stack.find_stack().utility_environment()
    subprocess.run(["postProcess", "-func", "writeCellCentres", "-time", "0"], cwd=d, env=env,
                   capture_output=True, check=True)
    c = np.asarray(FoamFieldFile(d / "0" / "C").internal_field, dtype=float).reshape(-1, 3)
    for extra in ("C", "Cx", "Cy", "Cz", "V"):
        (d / "0" / extra).unlink(missing_ok=True)
    x, y, z = grid_nodes(case)
    zz, yy, xx = np.meshgrid(*[0.5 * (a[1:] + a[:-1]) for a in (z, y, x)], indexing="ij")
    block = np.stack([xx.ravel(), yy.ravel(), zz.ravel()], axis=1)
    fluid = np.load(d / "fluid_cells.npy")
    assert len(fluid) == len(c)
    assert np.max(np.abs(block[fluid] - c)) < 1e-10
    shutil.rmtree(d / "postProcessing" / "writeCellCentres", ignore_errors=True)
