# SPDX-License-Identifier: GPL-3.0-or-later
"""`powderstream check` (powderstream.preflight): the cost figures against hand values, the
engine and writer lists of every mode, and the rules: check refuses exactly what run refuses."""

from __future__ import annotations

import math

import pytest

from powderstream import preflight
from powderstream.case import Case
from powderstream.cfd import Grid
from powderstream.errors import CaseError
from powderstream.powder import SizeDistribution
from powderstream.simulation import run_case


def test_dem_critical_step_hand_value():
    """dt_c = r_min sqrt(rho/E) = 22.5 um * sqrt(7980 / 193e9) = 4.5752e-9 s (hand value)."""
    c = preflight.cost_estimate(Case.default())
    assert c["dem_critical_step"] == pytest.approx(22.5e-6 * math.sqrt(7980 / 193e9), rel=1e-12)
    assert c["dem_step"] == pytest.approx(0.3 * c["dem_critical_step"], rel=1e-15)
    assert c["dem_steps"] == math.ceil(10e-3 / c["dem_step"])


def test_cfd_step_and_cells():
    """Uniform 0.25 mm grid on 18 x 18 x 26 mm: 72 x 72 x 104; the stable step 0.5 * 0.25 mm /
    (1.5 x 12.575 m/s) = 6.63 us (the jet peak), taken as whole DEM flight intervals (one, of
    floor(5 us / h) contact steps h): 2001 steps in 10 ms, the coupled steps the main job takes
    (benchmarks/coupling/results/main_job.md: 2001 coupled steps)."""
    c = preflight.cost_estimate(Case.default())
    assert c["cfd_grid"] == [72, 72, 104]
    u = (4e-3 / 60) / (3 * math.pi * 1.5e-3**2 / 4)
    h = c["dem_step"]
    assert 0.5 * 0.25e-3 / (1.5 * u) > 5e-6
    assert c["cfd_step"] == pytest.approx(math.floor(5e-6 / h) * h, rel=1e-12)
    assert c["cfd_steps"] == 2001


@pytest.mark.parametrize("mode, threads, measured", [
    ("four_way", 2, (173.3, 178.5, 183.9)),
    ("ballistic", 2, (6.8, 6.2)),
])
def test_wall_time_estimate_within_30_percent_of_measured_runs(mode, threads, measured):
    """check's wall-time estimate of the main job (built-in default case, 10 ms, 2 threads) and of
    the same case in ballistic mode against every run measured on the reference machine
    (benchmarks/coupling/results/before_after.md, sitting 5 for four_way and sitting 4 for
    ballistic, and the quiet run of main_job_under_load_avx2_2.md: quiet 2-vCPU AMD EPYC with AVX2):
    within 30 % (the runs of one build on this machine spread by up to 19 % between sittings,
    before_after.md; the constant is calibrated on the four_way mean, so this checks that the
    estimated steps and cells follow the run's)."""
    case = Case.default()
    case.coupling.mode = mode
    case.run.threads = threads
    est = preflight.cost_estimate(case)["wall_time_estimate"]
    for m in measured:
        assert abs(est - m) <= 0.3 * m, (est, m)


@pytest.mark.parametrize("grading, substrate", [("uniform", False), ("graded", False), ("graded", True)])
def test_cells_are_the_cfd_layers(grading, substrate):
    """The check counts the cells of the grid the run builds, for every grading."""
    c = Case.default()
    c.domain.grid.grading = grading
    c.domain.substrate.enabled = substrate
    g = Grid.from_case(c)
    assert preflight.cost_estimate(c)["cfd_grid"] == [g.nx, g.ny, g.nz]


def test_number_mean_mass_monodisperse_limit():
    """A very narrow sieve bin gives the mass of one sphere rho pi d^3 / 6 (rel 1e-4: the bin's
    1e-5 relative width changes d^3 by 3e-5 at most)."""
    c = Case.model_validate(
        {"powder": {"size_distribution": {"edges": ["100 um", "100.001 um"], "fractions": [1.0]},
                    "outlet_bc": {"fractions": [{"d_min": "100 um", "d_max": "100.001 um"}]}}}
    )
    assert preflight.number_mean_mass(c) == pytest.approx(7980 * math.pi / 6 * (100e-6) ** 3, rel=1e-4)
    assert preflight.number_mean_mass(c) == SizeDistribution.from_case(c).number_mean_mass()


def test_particles_in_flight():
    """N = (mdot / m_mean) * (z_max / cos(alpha)) / u_p, u_p the mass-weighted BC mean speed."""
    case = Case.default()
    c = preflight.cost_estimate(case)
    assert c["particles_in_flight"] == pytest.approx(
        c["particle_rate"] * (20e-3 / math.cos(math.radians(25))) / c["mean_outlet_speed"], rel=1e-12
    )
    w = [0.10, 0.20, 0.30, 0.25, 0.15]
    u = sum(a * b for a, b in zip(w, [8.0, 7.7, 7.3, 6.9, 6.5]))
    assert c["mean_outlet_speed"] == pytest.approx(u, rel=1e-12)


@pytest.mark.parametrize("mode, engines", [
    ("ballistic", ["Injection", "DEM"]),
    ("one_way", ["Injection", "Exchange", "DEM", "Gas"]),
    ("two_way", ["Injection", "Exchange", "DEM", "Reaction", "Gas"]),
    ("four_way", ["Injection", "Exchange", "DEM", "Reaction", "Gas"]),
])
def test_check_lists_the_engines_of_the_mode(mode, engines):
    case = Case.default()
    case.coupling.mode = mode
    rep = preflight.check(case)
    assert [e.split("(")[0] for e in rep["engines"]] == engines
    text = preflight.check_text(case)
    assert text.startswith("Case (built-in default)")
    for e in rep["engines"] + rep["writers"]:
        assert e in text


def _refusal(fn, case, tmp_path):
    with pytest.raises(CaseError) as e:
        fn(case, tmp_path)
    return e.value.key, str(e.value)


def test_check_refuses_what_run_refuses(tmp_path):
    """The outlets must be resolved by the gas grid of a coupled mode: 0.5 mm cells on the 1.5 mm
    outlets are refused by check and by run with the same key and message."""
    case = Case.default()
    case.coupling.mode = "four_way"
    case.domain.grid.spacing = "0.5 mm"
    with pytest.raises(CaseError) as by_check:
        preflight.check(case)
    with pytest.raises(CaseError) as by_run:
        run_case(case, tmp_path / "out", progress=False)
    assert by_check.value.key == "domain.grid.spacing"
    assert (by_check.value.key, str(by_check.value)) == (by_run.value.key, str(by_run.value))


@pytest.mark.parametrize("jets, refused", [(21, False), (22, True)])
def test_jet_overlap_is_one_rule(jets, refused):
    """On the 5.60 mm ring, 22 jets have a chord of 1.593 mm: more than d_o = 1.5 mm but less than
    the bore's elliptic footprint on the tip face, d_o / cos(alpha) = 1.655 mm, so they overlap;
    21 jets (chord 1.668 mm) do not. The case model refuses it when the file is read, with the
    same rule the nozzle geometry applies."""
    d = Case.default().model_dump()
    d["nozzle"]["jets"] = jets
    if refused:
        with pytest.raises(CaseError) as e:
            Case.model_validate(d)
        assert e.value.key == "nozzle.jets" and "1.655 mm" in str(e.value)
    else:
        preflight.check(Case.model_validate(d))


@pytest.mark.parametrize("section, key, value", [("coupling", "drag", "clift_gauvin"),
                                                 ("dem", "contact_law", "hertz_mindlin")])
def test_a_model_the_backend_lacks_is_refused_when_the_case_is_read(section, key, value):
    """The registries say which backend implements a model; a case asking yade-openfoam for one it
    lacks is refused at load (so by check and run alike), naming the key and the laws it has."""
    d = Case.default().model_dump()
    d["run"]["backend"] = "yade-openfoam"
    d[section][key] = value
    with pytest.raises(CaseError) as e:
        Case.model_validate(d)
    assert e.value.key == f"{section}.{key}" and "yade-openfoam backend does not implement" in str(e.value)
    d["run"]["backend"] = "native"
    Case.model_validate(d)


@pytest.mark.parametrize("mode, probes, rule", [
    ("four_way", [{"name": "a", "position": [0.0, 0.0, 0.5]}], "inside the domain box"),
    ("four_way", [{"name": "a", "position": [0.0, 0.0, 5e-3]}, {"name": "a", "position": [0.0, 0.0, 6e-3]}],
     "unique"),
    ("ballistic", [{"name": "a", "position": [0.0, 0.0, 5e-3]}], "no use"),
])
def test_bad_probes_are_refused_naming_the_key(mode, probes, rule):
    d = Case.default().model_dump()
    d["coupling"]["mode"] = mode
    d["outputs"]["probes"] = probes
    with pytest.raises(CaseError) as e:
        Case.model_validate(d)
    assert e.value.key.startswith("outputs.probes") and rule in str(e.value)
