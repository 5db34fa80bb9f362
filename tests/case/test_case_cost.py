# SPDX-License-Identifier: GPL-3.0-or-later
"""Cost estimate of `powderstream check`: hand values and agreement with the layers it mirrors."""

from __future__ import annotations

import math

import pytest

from powderstream.case import Case
from powderstream.case import cost


def test_dem_critical_step_hand_value():
    """dt_c = r_min sqrt(rho/E) = 22.5 um * sqrt(7980 / 193e9) = 4.5752e-9 s (hand value)."""
    c = cost.cost_estimate(Case.default())
    assert c["dem_critical_step"] == pytest.approx(22.5e-6 * math.sqrt(7980 / 193e9), rel=1e-12)
    assert c["dem_step"] == pytest.approx(0.3 * c["dem_critical_step"], rel=1e-15)
    assert c["dem_steps"] == math.ceil(10e-3 / c["dem_step"])


def test_cfd_step_and_cells():
    """Uniform 0.25 mm grid on 18 x 18 x 26 mm: 72 x 72 x 104; dt = 0.5 * 0.25 mm / 12.575 m/s."""
    c = cost.cost_estimate(Case.default())
    assert c["cfd_grid"] == [72, 72, 104]
    u = (4e-3 / 60) / (3 * math.pi * 1.5e-3**2 / 4)
    assert c["cfd_step"] == pytest.approx(0.5 * 0.25e-3 / u, rel=1e-9)


def test_fallback_grid_rule_matches_cfd_layer():
    """The graded count used without the CFD layer equals the CFD layer's Grid.from_case."""
    cfd = pytest.importorskip("powderstream.cfd")
    for grading, sub in (("uniform", False), ("graded", False), ("graded", True)):
        c = Case.default()
        c.domain.grid.grading = grading
        c.domain.substrate.enabled = sub
        g = cfd.Grid.from_case(c)
        d, gr, n = c.domain, c.domain.grid, c.nozzle
        z_end = min(d.z_max, d.substrate.standoff) if sub else d.z_max
        h = gr.spacing
        if grading == "graded":
            reach = n.ring_radius + n.outlet_diameter + 2 * h
            nxy = cost.graded_cells(-d.half_width, d.half_width, -reach, reach, h, gr.coarse_spacing, gr.growth)
            nz = cost.graded_cells(d.z_min, z_end, d.z_min, n.focus_distance + 6e-3, h, gr.coarse_spacing, gr.growth)
            assert (nxy, nxy, nz) == (g.nx, g.ny, g.nz)


def test_number_mean_mass_fallback_matches_powder_layer():
    """The fallback estimate equals the powder layer's exact number-mean mass for a table
    (same rule: d uniform in number within a sieve bin; rel 1e-12 = round-off)."""
    powder = pytest.importorskip("powderstream.powder")
    c = Case.default()
    exact = powder.SizeDistribution.from_case(c).number_mean_mass()
    assert cost._number_mean_mass_here(c) == pytest.approx(exact, rel=1e-12)


def test_number_mean_mass_monodisperse_limit():
    """A very narrow sieve bin gives the mass of one sphere rho pi d^3 / 6."""
    c = Case.model_validate(
        {"powder": {"size_distribution": {"edges": ["100 um", "100.001 um"], "fractions": [1.0]},
                    "outlet_bc": {"fractions": [{"d_min": "100 um", "d_max": "100.001 um"}]}}}
    )
    assert cost._number_mean_mass_here(c) == pytest.approx(7980 * math.pi / 6 * (100e-6) ** 3, rel=1e-4)


def test_particles_in_flight():
    """N = (mdot / m_mean) * (z_max / cos(alpha)) / u_p, u_p the mass-weighted BC mean speed."""
    case = Case.default()
    c = cost.cost_estimate(case)
    assert c["particles_in_flight"] == pytest.approx(
        c["particle_rate"] * (20e-3 / math.cos(math.radians(25))) / c["mean_outlet_speed"], rel=1e-12
    )
    w = [0.10, 0.20, 0.30, 0.25, 0.15]
    u = sum(a * b for a, b in zip(w, [8.0, 7.7, 7.3, 6.9, 6.5]))
    assert c["mean_outlet_speed"] == pytest.approx(u, rel=1e-12)


def test_summary_tree():
    text = cost.summary_tree(Case.default())
    assert text.startswith("Case (built-in default)")
    assert "└── run" in text and "not the COAX12 V5" in text
