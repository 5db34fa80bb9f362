# SPDX-License-Identifier: GPL-3.0-or-later
"""Nozzle geometry: outlets, signed distance of the body, gravity vector (DESIGN section 6)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import integrate, stats

from powderstream.errors import CaseError
from powderstream.nozzle import Nozzle, gravity_vector

# Round-off bound for lengths of order 10 mm computed in float64: a few ulp of 1e-2 m.
TOL = 1e-15


@pytest.fixture(scope="module")
def discrete():
    return Nozzle()


@pytest.fixture(scope="module")
def annular():
    return Nozzle(kind="annular")


def test_jet_axes_meet_at_the_focus(discrete):
    """Each jet axis (line through the outlet centre along the axis) passes through the focus
    (0, 0, H_f) and crosses the tip face z = 0 on the ring of radius R_o = H_f tan(alpha), the
    jets equally spaced in azimuth from +x, each inclined by alpha to +z.
    Reference: the construction of DESIGN section 6. Tolerance: 1e-15 m (round-off)."""
    nz = discrete
    assert [o.name for o in nz.outlets] == ["jet0", "jet1", "jet2", "shielding"]
    r_o = 12e-3 * math.tan(math.radians(25))
    for i, o in enumerate(nz.powder_outlets):
        f = nz.focus - o.centre
        perp = f - (f @ o.axis) * o.axis
        assert np.linalg.norm(perp) < TOL
        # where the axis crosses z = 0
        t = -o.centre[2] / o.axis[2]
        ring = o.centre + t * o.axis
        assert abs(ring[2]) < TOL
        assert abs(math.hypot(ring[0], ring[1]) - r_o) < TOL
        assert np.allclose(ring, o.ring_point, atol=TOL, rtol=0)
        assert abs(math.atan2(ring[1], ring[0]) % (2 * math.pi) - 2 * math.pi * i / 3) < 1e-12
        assert abs(math.acos(o.axis[2]) - math.radians(25)) < 1e-12


def test_outlet_flows_and_speeds(discrete, annular):
    """Carrier flow split equally over the jets; mean speed = Q / A with A = pi d^2 / 4
    (default 4 L/min / 3 through 1.5 mm: 12.575 m/s); annulus area 2 pi rho_c w by Pappus,
    checked against a quadrature of 2 pi rho ds over the band. Tolerance 1e-12 relative
    (round-off; quadrature of a linear integrand is exact)."""
    q = 4e-3 / 60
    for o in discrete.powder_outlets:
        assert o.volumetric_flow == pytest.approx(q / 3, rel=1e-15)
        assert o.area == pytest.approx(math.pi * 1.5e-3**2 / 4, rel=1e-15)
        assert o.mean_speed == pytest.approx(12.575, rel=1e-3)
    sh = discrete.outlets[-1]
    assert sh.kind == "shielding" and not sh.carries_powder
    assert sh.mean_speed == pytest.approx(8e-3 / 60 / (math.pi * 5e-3**2 / 4), rel=1e-14)
    a = annular.outlets[0]
    al, w = math.radians(25), 0.6e-3
    area, _ = integrate.quad(lambda s: 2 * math.pi * (a.mid_radius + s * math.cos(al)), -w / 2, w / 2)
    assert a.area == pytest.approx(area, rel=1e-12)
    assert a.mean_speed == pytest.approx(q / area, rel=1e-12)
    no_shield = Nozzle(shielding_gas_flow=0.0)
    assert [o.kind for o in no_shield.outlets] == ["jet"] * 3


def test_sdf_at_known_points(discrete):
    """Exact signed distances at points whose nearest body feature is known (profile of the
    revolved body, DESIGN section 6): on and near the tip face, outside and inside the conical
    side, inside a jet bore, and the documented lower bound in front of the central bore.
    Tolerance 1e-15 m (round-off of float64 at 1e-2 m)."""
    nz = discrete
    phi = math.radians(60)  # between jet0 and jet1
    rho = 7e-3
    base = np.array([rho * math.cos(phi), rho * math.sin(phi), 0.0])
    d = 1e-4
    pts = np.array([base, base + [0, 0, d], base - [0, 0, d]])
    assert np.allclose(nz.signed_distance(pts), [0.0, d, -d], atol=TOL, rtol=0)
    # conical side at height h = 5 mm, outward normal (cos th, sin th) in (rho, z)
    th, h = math.radians(30), 5e-3
    r_side = 8e-3 + h * math.tan(th)
    for sign in (+1, -1):
        rr = r_side + sign * d * math.cos(th)
        z = -h + sign * d * math.sin(th)
        p = np.array([[rr * math.cos(phi), rr * math.sin(phi), z]])
        assert nz.signed_distance(p)[0] == pytest.approx(sign * d, abs=TOL)
    # inside the jet0 bore, 2 mm upstream on its axis: distance to the bore wall = d_o / 2
    jet = nz.outlets[0]
    p = jet.centre - 2e-3 * jet.axis
    assert nz.signed_distance(p[None])[0] == pytest.approx(0.75e-3, abs=TOL)
    # well inside the solid, between the bores, 1 mm above the face: depth 1 mm
    p = np.array([[4e-3 * math.cos(phi), 4e-3 * math.sin(phi), -1e-3]])
    assert nz.signed_distance(p)[0] == pytest.approx(-1e-3, abs=TOL)
    # on the axis 5 mm in front: the bound max(d_body, -d_bore) = 5 mm <= true distance to the
    # rim of the central bore sqrt(5^2 + 2.5^2) mm (the documented lower bound outside)
    v = nz.signed_distance(np.array([[0.0, 0.0, 5e-3]]))[0]
    assert v == pytest.approx(5e-3, abs=TOL) and v <= math.hypot(5e-3, 2.5e-3)


@pytest.mark.parametrize("kind", ["discrete", "annular"])
def test_sdf_is_a_distance_bound(kind):
    """The SDF is 1-Lipschitz and, in the gas, a lower bound: no solid point lies within
    sdf(p) of a gas point p (required by DEM walls: ``sdf < r`` never misses a contact), and its
    sign is right (solid mask). Checked on 20 000 random points near the tip and, for each gas
    point, 8 random points inside its ball. Tolerance: 1e-15 m round-off."""
    nz = Nozzle(kind=kind)
    rng = np.random.default_rng(7)
    p = rng.uniform([-9e-3, -9e-3, -6e-3], [9e-3, 9e-3, 3e-3], (20000, 3))
    q = p + rng.normal(size=p.shape) * 1e-4
    dp, dq = nz.signed_distance(p), nz.signed_distance(q)
    assert np.all(np.abs(dp - dq) <= np.linalg.norm(p - q, axis=1) + TOL)
    gas = p[dp > 0][:2000]
    rad = nz.signed_distance(gas)
    u = rng.normal(size=(gas.shape[0], 8, 3))
    u /= np.linalg.norm(u, axis=2, keepdims=True)
    s = rng.random((gas.shape[0], 8, 1)) ** (1 / 3) * rad[:, None, None] * (1 - 1e-12)
    inside_ball = (gas[:, None, :] + u * s).reshape(-1, 3)
    assert np.all(nz.signed_distance(inside_ball) >= -TOL)


@pytest.mark.parametrize("kind", ["discrete", "annular"])
def test_outlets_lie_on_the_body_surface(kind):
    """Every outlet is a hole in the body: SDF = 0 on its rim, > 0 just in front of it and just
    behind it (the open channel), and its sampled points lie on it (``contains``) and are gas.
    Tolerance 1e-15 m (round-off) for SDF = 0 at the rim."""
    nz = Nozzle(kind=kind)
    rng = np.random.default_rng(3)
    for o in nz.outlets:
        rim = o.rim_points(32)
        assert np.all(np.abs(nz.signed_distance(rim)) < TOL), o.name
        assert np.all(o.contains(rim, tol=1e-12))
        pts = o.sample_points(rng, 500, margin=2e-5)
        assert np.all(o.contains(pts, tol=1e-12))
        a = o.axis_at(pts)
        for eps in (1e-6, -1e-6):
            assert np.all(nz.signed_distance(pts + eps * a) > 0), (o.name, eps)
        assert not np.any(o.contains(pts + 1e-6 * a, tol=1e-9))
    if kind == "annular":
        a = nz.outlets[0]
        mid = np.array([[a.mid_radius, 0.0, a.mid_z]])
        assert nz.signed_distance(mid)[0] == pytest.approx(0.3e-3, abs=TOL)  # w / 2 to both walls


def test_disk_sampling_is_area_uniform(discrete):
    """Points sampled on a jet disk: r^2 / R^2 ~ U(0, 1) and azimuth ~ U(0, 2 pi) (uniform disk).
    KS tests at a fixed seed, p > 1e-3."""
    o = discrete.outlets[1]
    p = o.sample_points(np.random.default_rng(11), 4000) - o.centre
    x, y = p @ o.e_r, p @ o.e_t
    assert np.max(np.abs(p @ o.axis)) < TOL
    assert stats.kstest((x * x + y * y) / o.radius**2, "uniform").pvalue > 1e-3
    assert stats.kstest(np.mod(np.arctan2(y, x), 2 * math.pi) / (2 * math.pi), "uniform").pvalue > 1e-3


def test_annulus_sampling_is_area_uniform(annular):
    """On the conical band the across-slit coordinate s has density ~ rho(s) (area element
    2 pi rho ds): its CDF, computed here by quadrature (independently of the closed-form
    inverse), matches by a KS test, p > 1e-3; azimuth uniform, p > 1e-3."""
    o = annular.outlets[0]
    al = o.jet_angle
    p = o.sample_points(np.random.default_rng(5), 4000)
    rho = np.hypot(p[:, 0], p[:, 1])
    s = (rho - o.mid_radius) * math.cos(al) + (p[:, 2] - o.mid_z) * math.sin(al)
    w = o.gap
    total = integrate.quad(lambda x: o.mid_radius + x * math.cos(al), -w / 2, w / 2)[0]

    def cdf(v):
        return np.array([integrate.quad(lambda x: o.mid_radius + x * math.cos(al), -w / 2, vi)[0] for vi in np.atleast_1d(v)]) / total

    assert stats.kstest(s, cdf).pvalue > 1e-3
    phi = np.mod(np.arctan2(p[:, 1], p[:, 0]), 2 * math.pi) / (2 * math.pi)
    assert stats.kstest(phi, "uniform").pvalue > 1e-3


def test_surface_normals(discrete):
    """Wall normals (unit SDF gradient) at points near known faces: tip face +z; cone side
    (cos th cos phi, cos th sin phi, sin th); inside a bore, toward the bore axis (pointing
    into the gas, the outward normal of the solid). Tolerance 1e-6 (central differences,
    O((h/R)^2) truncation and O(eps |p| / h) round-off, both below 1e-7)."""
    nz = discrete
    phi, th, h = math.radians(60), math.radians(30), 5e-3
    r_side = 8e-3 + h * math.tan(th)
    p = np.array(
        [
            [7e-3 * math.cos(phi), 7e-3 * math.sin(phi), 5e-5],
            [(r_side + 1e-5 * math.cos(th)) * math.cos(phi), (r_side + 1e-5 * math.cos(th)) * math.sin(phi), -h + 1e-5 * math.sin(th)],
        ]
    )
    n = nz.surface_normal(p)
    assert np.allclose(n[0], [0, 0, 1], atol=1e-6)
    assert np.allclose(n[1], [math.cos(th) * math.cos(phi), math.cos(th) * math.sin(phi), math.sin(th)], atol=1e-6)
    jet = nz.outlets[0]
    q = jet.centre - 1e-3 * jet.axis + 0.7e-3 * jet.e_t  # 0.05 mm from the bore wall
    assert np.allclose(nz.surface_normal(q[None])[0], -jet.e_t, atol=1e-6)


def test_sample_sdf_on_tensor_grid(discrete):
    """sample_sdf(x, y, z)[i, j, k] == signed_distance((x_i, y_j, z_k)) exactly."""
    x = np.linspace(-9e-3, 9e-3, 7)
    y = np.linspace(-9e-3, 9e-3, 5)
    z = np.linspace(-6e-3, 2e-3, 4)
    g = discrete.sample_sdf(x, y, z)
    assert g.shape == (7, 5, 4) and g.flags.c_contiguous
    X, Y, Z = np.meshgrid(x, y, z, indexing="ij")
    ref = discrete.signed_distance(np.stack([X.ravel(), Y.ravel(), Z.ravel()], 1)).reshape(g.shape)
    assert np.array_equal(g, ref)


def test_gravity_vector():
    """g (sin t cos a, sin t sin a, cos t) for tilt 0 / 45 / 90 deg and g = 0 (microgravity);
    the same as the case's ``head.gravity_vector``. Tolerance 1e-15 relative (round-off)."""
    g = 9.81
    assert np.allclose(gravity_vector(0.0, 0.0, g), [0, 0, g], rtol=0, atol=1e-15)
    s = math.sqrt(0.5) * g
    assert np.allclose(gravity_vector(math.pi / 4, 0.0, g), [s, 0, s], rtol=0, atol=1e-14)
    assert np.allclose(gravity_vector(math.pi / 2, math.pi / 2, g), [0, g, 0], rtol=0, atol=1e-14)
    assert np.array_equal(gravity_vector(0.7, 1.1, 0.0), np.zeros(3))
    v = gravity_vector(1.0, 2.0, 3.7)
    assert np.linalg.norm(v) == pytest.approx(3.7, rel=1e-15)
    from powderstream.case import Case

    case = Case.model_validate({"head": {"tilt": "45 deg", "tilt_azimuth": "30 deg", "gravity": 9.81}})
    assert np.allclose(case.head.gravity_vector, gravity_vector(case.head.tilt, case.head.tilt_azimuth, 9.81), atol=1e-15)
    with pytest.raises(CaseError):
        gravity_vector(0.0, 0.0, -1.0)
    with pytest.raises(CaseError):
        gravity_vector(4.0, 0.0, 9.81)


@pytest.mark.parametrize(
    "kwargs, key",
    [
        ({"kind": "conical"}, "nozzle.kind"),
        ({"jet_angle": 0.0}, "nozzle.jet_angle"),
        ({"jet_angle": math.radians(95)}, "nozzle.jet_angle"),
        ({"carrier_gas_flow": -1e-5}, "nozzle.carrier_gas_flow"),
        ({"tip_diameter": 10e-3}, "nozzle.tip_diameter"),
        ({"jets": 40}, "nozzle.jets"),
        ({"shielding_diameter": 10e-3}, "nozzle.shielding_diameter"),
        ({"jets": 1, "shielding_gas_flow": 0.0, "outlet_diameter": 11e-3, "tip_diameter": 60e-3}, "nozzle.outlet_diameter"),
        ({"cone_half_angle": math.radians(5), "jet_angle": math.radians(40), "focus_distance": 6e-3}, "nozzle.cone_half_angle"),
    ],
)
def test_bad_geometry_is_a_case_error(kwargs, key):
    """Impossible nozzles give a CaseError naming the key (never a traceback of another kind)."""
    with pytest.raises(CaseError) as err:
        Nozzle(**kwargs)
    assert err.value.key == key


def test_from_case_and_summary():
    """Nozzle.from_case reads the case fields; the summary says the default is generic."""
    from powderstream.case import Case

    nz = Nozzle.from_case(Case.default())
    assert len(nz.powder_outlets) == 3 and nz.ring_radius == pytest.approx(12e-3 * math.tan(math.radians(25)))
    assert "not the COAX12 V5" in repr(nz)
    import json

    d = json.loads(json.dumps(nz.to_dict()))
    assert [o["name"] for o in d["outlets"]] == ["jet0", "jet1", "jet2", "shielding"]
    assert d["outlets"][0]["mean_speed_m_per_s"] == pytest.approx(nz.outlets[0].mean_speed)
    an = Nozzle.from_case(Case.model_validate({"nozzle": {"kind": "annular"}}))
    assert [o.name for o in an.outlets] == ["annulus", "shielding"]
    assert "inner_diameter_m" in an.to_dict()["outlets"][0]
