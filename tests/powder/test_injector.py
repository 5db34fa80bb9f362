# SPDX-License-Identifier: GPL-3.0-or-later
"""The seeded insertion sampler (DESIGN section 3, "Insertion")."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from powderstream.errors import CaseError
from powderstream.nozzle import Nozzle
from powderstream.powder import (
    AzimuthLaw,
    FractionBC,
    Injector,
    InsertionEvents,
    OutletBC,
    PolarAngleLaw,
    SizeDistribution,
    SpeedLaw,
)

RHO = 7980.0
MDOT = 20e-3 / 60  # 20 g/min [kg/s]
EDGES = np.array([45, 53, 63, 75, 90, 106]) * 1e-6
P_MIN = 1e-3


def _table():
    return SizeDistribution.table(EDGES, [0.10, 0.20, 0.30, 0.25, 0.15], "mass", density=RHO)


def _distinct_bc():
    """Two fractions with clearly different laws, so that a mix-up would be detected."""
    return OutletBC(
        [
            FractionBC(45e-6, 63e-6, SpeedLaw("normal", 10.0, 1.0), PolarAngleLaw("folded_normal", sigma=0.03)),
            FractionBC(
                63e-6, 106e-6, SpeedLaw("lognormal", 5.0, 1.5), PolarAngleLaw("uniform_cone", max=0.1),
                AzimuthLaw("von_mises", mean=0.5, kappa=4.0),
            ),
        ]
    )


def _injector(kind="discrete", mdot=MDOT, sd=None, bc=None, seed=12345, **kw):
    nz = Nozzle(kind=kind)
    sd = sd or _table()
    bc = bc or _distinct_bc()
    return nz, Injector(nz.powder_outlets, sd, bc, mdot, RHO, seed, **kw)


@pytest.fixture(scope="module")
def discrete_run():
    nz, inj = _injector()
    return nz, inj, inj.events(0.0, 0.05)


@pytest.fixture(scope="module")
def annular_run():
    sd = SizeDistribution.lognormal(52e-6, 70e-6, 95e-6, 45e-6, 106e-6, density=RHO)
    nz, inj = _injector("annular", sd=sd)
    return nz, inj, inj.events(0.0, 0.05)


@pytest.mark.parametrize("run", ["discrete_run", "annular_run"])
def test_mass_flow_converges(run, request):
    """Injected mass over T = 50 ms against the case value. The mass is a compound Poisson sum:
    mean mdot T, variance lambda T E[m^2] (exact moments of the size law). Assert
    |M - mdot T| < 4.5 sigma: for the near-normal sum of ~13 000 particles the false-failure
    probability is 6.8e-6 < 1e-5. Also each outlet's count against Poisson(lambda_o T), 4.5 sigma,
    and the inter-arrival times of one outlet exponential (KS p > 1e-3)."""
    nz, inj, ev = request.getfixturevalue(run)
    T = 0.05
    mean, sd = inj.expected_mass(T)
    m = ev.mass(RHO).sum()
    assert mean == pytest.approx(MDOT * T, rel=1e-15)
    assert abs(m - mean) < 4.5 * sd, (m, mean, sd)
    assert ev.dropped == 0
    lam = inj.rate_per_outlet * T
    for j in range(len(nz.powder_outlets)):
        assert abs(np.count_nonzero(ev.outlet == j) - lam) < 4.5 * math.sqrt(lam)
    t0 = ev.time[ev.outlet == 0]
    assert stats.kstest(np.diff(t0), stats.expon(scale=1 / inj.rate_per_outlet).cdf).pvalue > P_MIN
    assert np.all(np.diff(ev.time) >= 0) and ev.time.min() >= 0 and ev.time.max() < T


def test_positions_area_uniform_on_each_jet(discrete_run):
    """Centres uniform in area on the disk a sphere can occupy (radius R - r(1 + c)), placed
    r(1 + c) in front of the outlet along its axis: rho^2 / (R - r(1 + c))^2 ~ U(0, 1) and azimuth
    ~ U(0, 2 pi), KS p > 1e-3 per jet (the overlap redraws move < 1 % of the particles)."""
    nz, inj, ev = discrete_run
    for j, o in enumerate(nz.powder_outlets):
        sel = ev.outlet == j
        r = ev.radius[sel]
        m = r * (1 + inj.clearance)
        p = ev.position[sel] - o.centre
        assert np.allclose(p @ o.axis, m, rtol=0, atol=1e-15)
        x, y = p @ o.e_r, p @ o.e_t
        assert stats.kstest((x * x + y * y) / (o.radius - m) ** 2, "uniform").pvalue > P_MIN
        assert stats.kstest(np.mod(np.arctan2(y, x), 2 * math.pi), stats.uniform(0, 2 * math.pi).cdf).pvalue > P_MIN
    assert ev.rejections.sum() < 0.01 * len(ev)


def test_positions_on_the_annulus(annular_run):
    """Annulus: centres r(1 + c) in front of the band along the local axis; across the slit the
    coordinate s in [-h, h], h = w/2 - r(1 + c), has the area density ~ rho(s): the probability
    integral transform F(s; h) = [rho_c (s + h) + cos(a) (s^2 - h^2)/2] / (2 rho_c h) of each
    particle is U(0, 1) (KS p > 1e-3); azimuth uniform (KS p > 1e-3)."""
    nz, inj, ev = annular_run
    o = nz.outlets[0]
    sa, ca = math.sin(o.jet_angle), math.cos(o.jet_angle)
    rho = np.hypot(ev.position[:, 0], ev.position[:, 1])
    du, dv = rho - o.mid_radius, ev.position[:, 2] - o.mid_z
    m = ev.radius * (1 + inj.clearance)
    assert np.allclose(-sa * du + ca * dv, m, rtol=0, atol=1e-15)
    s = ca * du + sa * dv
    h = 0.5 * o.gap - m
    assert np.all(np.abs(s) <= h + 1e-15)
    pit = (o.mid_radius * (s + h) + ca * (s * s - h * h) / 2) / (2 * o.mid_radius * h)
    assert stats.kstest(pit, "uniform").pvalue > P_MIN
    phi = np.mod(np.arctan2(ev.position[:, 1], ev.position[:, 0]), 2 * math.pi)
    assert stats.kstest(phi, stats.uniform(0, 2 * math.pi).cdf).pvalue > P_MIN


@pytest.mark.parametrize("run", ["discrete_run", "annular_run"])
def test_each_fraction_keeps_its_velocity_law(run, request):
    """Speed |v|, polar angle to the local outlet axis and azimuth about it (from e_r toward e_t)
    recovered from the velocity vectors match the laws of the particle's own size fraction
    (KS p > 1e-3 each), and do NOT match the other fraction's speed law (p < 1e-6), so the
    test can fail on a mix-up. The fraction index matches the diameter."""
    nz, inj, ev = request.getfixturevalue(run)
    bc = inj.outlet_bc
    assert np.array_equal(ev.fraction, bc.fraction_of(2 * ev.radius))
    for i, f in enumerate(bc.fractions):
        sel = ev.fraction == i
        assert np.count_nonzero(sel) > 500
        v = ev.velocity[sel]
        speed = np.linalg.norm(v, axis=1)
        axis = np.empty_like(v)
        e_r = np.empty_like(v)
        e_t = np.empty_like(v)
        for j, o in enumerate(nz.powder_outlets):
            s2 = ev.outlet[sel] == j
            axis[s2], e_r[s2], e_t[s2] = o.frame_at(ev.position[sel][s2])
        u = v / speed[:, None]
        polar = np.arccos(np.clip(np.einsum("ij,ij->i", u, axis), -1, 1))
        azim = np.arctan2(np.einsum("ij,ij->i", u, e_t), np.einsum("ij,ij->i", u, e_r))
        assert stats.kstest(speed, f.speed.cdf).pvalue > P_MIN
        assert stats.kstest(polar, f.polar_angle.cdf).pvalue > P_MIN
        # wrap to the interval on which AzimuthLaw.cdf is monotone
        if f.azimuth.law == "uniform":
            azim = np.mod(azim, 2 * math.pi)
        else:
            azim = f.azimuth.mean + np.mod(azim - f.azimuth.mean + math.pi, 2 * math.pi) - math.pi
        assert stats.kstest(azim, f.azimuth.cdf).pvalue > P_MIN
        other = bc.fractions[1 - i]
        assert stats.kstest(speed, other.speed.cdf).pvalue < 1e-6


def _same(a: InsertionEvents, b: InsertionEvents) -> bool:
    return all(
        np.array_equal(getattr(a, k), getattr(b, k))
        for k in ("time", "outlet", "position", "radius", "velocity", "fraction", "rejections")
    )


@pytest.mark.parametrize("kind", ["discrete", "annular"])
def test_events_in_pieces_equal_one_call(kind):
    """events(0, t1) + events(t1, t2) + ... == events(0, T) bit for bit, at cut times inside
    blocks and on block edges; a restored state continues identically; an earlier window is
    replayed identically; another seed differs. High mass flow so that overlap redraws (which
    carry recent particles across the cuts) happen."""
    T = 1.2e-3
    _, whole = _injector(kind, mdot=10 * MDOT)
    ref = whole.events(0.0, T)
    assert ref.rejections.sum() > 0
    cuts = [0.0, 1.23456e-4, 1e-3, 1.0000001e-3, 1.1e-3, T]
    _, piece = _injector(kind, mdot=10 * MDOT)
    parts, states = [], {}
    for a, b in zip(cuts, cuts[1:]):
        parts.append(piece.events(a, b))
        states[b] = piece.state()  # 1e-3 is a block edge (2 x 0.5 ms), the others are inside blocks
    assert _same(InsertionEvents.concatenate(parts), ref)
    for cut in (1e-3, 1.0000001e-3):
        _, resumed = _injector(kind, mdot=10 * MDOT)
        resumed.restore(states[cut])
        tail = resumed.events(cut, T)
        assert _same(tail, ref.select(ref.time >= cut))
    assert _same(piece.events(5e-4, 1.1e-3), ref.select((ref.time >= 5e-4) & (ref.time < 1.1e-3)))
    _, other = _injector(kind, mdot=10 * MDOT, seed=12346)
    assert not np.array_equal(other.events(0.0, 1e-3).time, ref.select(ref.time < 1e-3).time)


@pytest.mark.parametrize("kind", ["discrete", "annular"])
def test_no_inserted_particle_overlaps(kind):
    """At 50x the default flow (1 kg/min-scale crowding, many redraws): no new sphere overlaps
    the ballistic position of any earlier one at its insertion time, and every sphere is clear of
    the nozzle body (SDF at the centre >= radius, the SDF being a lower bound of the distance).
    Tolerance: 1e-15 m round-off."""
    nz, inj = _injector(kind, mdot=50 * MDOT)
    ev = inj.events(0.0, 4e-4)
    assert ev.rejections.sum() > 10
    assert np.all(nz.signed_distance(ev.position) >= ev.radius - 1e-15)
    n = len(ev)
    for i in range(1, n):
        j = slice(max(0, i - 400), i)  # 400 predecessors: > 10x the particles within reach
        x = ev.position[j] + ev.velocity[j] * (ev.time[i] - ev.time[j])[:, None]
        dist = np.linalg.norm(x - ev.position[i], axis=1)
        assert np.all(dist >= ev.radius[j] + ev.radius[i] - 1e-15), i


def test_crowded_outlet_drops_with_warning():
    """An impossible flow (the outlets cannot pass it without overlaps) drops particles with a
    warning and counts them, never inserts an overlapping one."""
    _, inj = _injector(mdot=2000 * MDOT, max_retries=2, block_duration=2e-6)
    with pytest.warns(UserWarning, match="dropped"):
        ev = inj.events(0.0, 2e-6)
    assert ev.dropped > 0 and inj.stats["dropped"] == ev.dropped


def test_bad_setups_are_case_errors():
    nz = Nozzle()
    sd = _table()
    narrow = OutletBC([FractionBC(50e-6, 106e-6)])
    with pytest.raises(CaseError, match="cover"):
        Injector(nz.powder_outlets, sd, narrow, MDOT, RHO, 1)
    big = SizeDistribution.table([1e-3, 1.6e-3], [1.0], "mass", density=RHO)
    with pytest.raises(CaseError, match="fit"):
        Injector(nz.powder_outlets, big, OutletBC([FractionBC(1e-3, 1.6e-3)]), MDOT, RHO, 1)
    with pytest.raises(CaseError):
        Injector(nz.powder_outlets, sd, _distinct_bc(), -1.0, RHO, 1)
    with pytest.raises(CaseError):
        Injector(nz.powder_outlets, sd, _distinct_bc(), MDOT, RHO, -3)


def test_from_case_default():
    """Injector.from_case on the default case: 3 jet outlets (ids 0..2 of nozzle.outlets), the
    number rate mdot / (rho pi/6 E[d^3]), reproducible from case.seed, state round trip."""
    from powderstream.case import Case

    case = Case.default()
    inj = Injector.from_case(case)
    sd = SizeDistribution.from_case(case)
    assert inj.number_rate == pytest.approx(case.powder.mass_flow / sd.number_mean_mass(), rel=1e-15)
    a = inj.events(0.0, 1e-3)
    assert set(a.outlet.tolist()) == {0, 1, 2}
    state = inj.state()
    b = Injector.from_case(case).events(0.0, 2e-3)
    c = Injector.from_state(state, case).events(1e-3, 2e-3)
    assert _same(InsertionEvents.concatenate([a, c]), b)
    assert "Injector" in repr(inj) and "InsertionEvents" in repr(a)
