# SPDX-License-Identifier: GPL-3.0-or-later
"""The ballistic mode end to end: injector -> DEM -> crossings, collisions, summary.json."""

from __future__ import annotations

import json

import numpy as np
import pytest

from powderstream.case import Case
from powderstream.errors import CaseError
from powderstream.simulation import run_case


@pytest.fixture
def case():
    c = Case.default()
    c.coupling.mode = "ballistic"
    return c


def test_ballistic_default_case(case, tmp_path):
    """0.5 ms of the default stream (real stiffness, multi-rate): the summary's integer mass
    balance is exact (injected = in flight + removed per boundary), the injected count is the
    injector's, crossings are recorded at the case's planes with the contract's columns, and
    the particles that cross plane z = 1 mm move downstream."""
    out = tmp_path / "run"
    s = run_case(case, out, end_time=5e-4)
    mb = s["mass_balance"]
    assert mb["exact"] is True
    assert mb["injected"] == mb["in_flight"] + sum(mb["removed"].values())
    assert mb["injected"] > 50
    assert s["dem"]["steps"] == round(5e-4 / s["dem"]["contact_step"]["value"])
    summary = json.loads((out / "summary.json").read_text())
    assert summary["mass_balance"] == mb
    from powderstream.outputs.planes import PlaneCrossings

    pc = PlaneCrossings.load(out / "crossings.h5")
    assert len(pc.plane) > 0 and np.all(pc.vz[pc.plane == 0] > 0)
    np.testing.assert_allclose(pc.planes_z, case.plane_positions)
    ev = np.load(out / "collisions.npz")
    assert ev["pp_time"].size == s["collisions"]["particle_particle_events"]


def test_ballistic_reproducible(case, tmp_path):
    """Same case and seed -> identical results (DESIGN section 2)."""
    a = run_case(case, tmp_path / "a", end_time=2e-4)
    b = run_case(case, tmp_path / "b", end_time=2e-4)
    ca = np.load(tmp_path / "a" / "removals.npz")
    cb = np.load(tmp_path / "b" / "removals.npz")
    assert a["mass_balance"] == b["mass_balance"]
    for k in ca.files:
        assert np.array_equal(ca[k], cb[k])


def test_refuses_overwrite(case, tmp_path):
    out = tmp_path / "run"
    run_case(case, out, end_time=5e-5)
    with pytest.raises(CaseError) as err:
        run_case(case, out, end_time=5e-5)
    assert err.value.key == "output" and "force" in err.value.rule
    run_case(case, out, end_time=5e-5, force=True)
    assert (out / "summary.json").exists()
