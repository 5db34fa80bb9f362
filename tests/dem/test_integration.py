# SPDX-License-Identifier: GPL-3.0-or-later
"""Free flight, conservation laws, recorders, insertion/removal and mass balance."""

from __future__ import annotations

import numpy as np
import pytest

from powderstream.dem import Material, System

from .conftest import STEEL, stream_system

EPS = np.finfo(float).eps


def single(multirate: bool, v0, g, f_ext=None, planes=()):
    s = System("linear", gravity=g, dt=1e-8, flight_step=1e-6, multirate=multirate)
    s.add_material(Material(**STEEL))
    s.add_spheres([[1e-3, -2e-3, 0.5e-3]], radii=[40e-6], velocities=[v0])
    if f_ext is not None:
        s.set_external_force([f_ext])
    if len(planes):
        s.set_planes(planes)
    return s


@pytest.mark.parametrize("multirate", [False, True])
def test_free_fall_and_projectile(multirate):
    """Projectile under gravity and a constant external force: x(t) = x0 + v0 t + a t^2/2,
    v(t) = v0 + a t, a = g + F/m (exact: velocity Verlet integrates a constant acceleration
    exactly). Tolerance: round-off only, bounded by N eps |x| for N steps (global mode:
    2e4 steps -> 1e-11 relative; multi-rate: 200 flight steps -> 1e-12)."""
    g = np.array([0.3, -1.0, 9.81])
    v0 = np.array([2.0, 1.0, 12.0])
    s = single(multirate, v0, g)
    m = s.masses()[0]
    f = np.array([1e-8, 2e-8, -3e-8])
    s.set_external_force([f])
    a = g + f / m
    T = 2e-4
    s.advance(T)
    assert s.time == pytest.approx(T, rel=1e-12)
    x_ref = np.array([1e-3, -2e-3, 0.5e-3]) + v0 * T + 0.5 * a * T**2
    v_ref = v0 + a * T
    tol = 1e-10 if not multirate else 1e-12
    assert np.abs(s.positions()[0] - x_ref).max() <= tol * np.abs(x_ref).max()
    assert np.abs(s.velocities()[0] - v_ref).max() <= tol * np.abs(v_ref).max()
    st = s.stats()
    if multirate:
        assert st["small_updates"] == 0 and st["free_updates"] == st["intervals"]


@pytest.mark.parametrize("multirate", [False, True])
def test_plane_crossing_times(multirate):
    """Plane crossings of a projectile: t solves z0 + vz t + az t^2/2 = z_p (the root of the
    exact free-flight quadratic), position and velocity on the parabola at that t.
    Tolerance 1e-9 relative in time and 1e-9 m in position (round-off of the state at the
    start of the step in which the crossing falls)."""
    g = np.array([0.0, 0.0, -2000.0])  # strong deceleration: the particle turns back
    v0 = np.array([1.0, 0.0, 3.0])
    planes = [0.6e-3, 1.0e-3, 1.5e-3, 2.0e-3]
    s = single(multirate, v0, g, planes=planes)
    s.advance(4e-3)
    c = s.crossings()
    z0 = 0.5e-3
    rows = []
    for k, zp in enumerate(planes):
        # roots of z0 + v t + a t^2/2 = zp
        disc = v0[2] ** 2 + 2 * g[2] * (zp - z0)
        if disc < 0:
            continue
        for t in sorted([(-v0[2] + sgn * np.sqrt(disc)) / g[2] for sgn in (1, -1)]):
            if 0 < t < 4e-3:
                rows.append((t, k))
    rows.sort()
    assert len(c["time"]) == len(rows) == 8  # each plane up and down
    for (t, k), tc, kc, p, v in zip(rows, c["time"], c["plane"], c["position"], c["velocity"]):
        assert kc == k
        assert abs(tc / t - 1) < 1e-9
        x_ref = np.array([1e-3, -2e-3, z0]) + v0 * t + 0.5 * g * t**2
        assert np.abs(p - x_ref).max() < 1e-9
        assert np.abs(v - (v0 + g * t)).max() < 1e-6


@pytest.mark.parametrize("law", ["linear", "hertz_mindlin"])
@pytest.mark.parametrize("multirate", [False, True])
def test_momentum_conserved(law, multirate):
    """Particle-particle contacts conserve linear momentum: forces are applied equal and
    opposite, so with no gravity, wall or external force the total momentum is constant to
    round-off. Tolerance 1e-12 of sum m|v| (each contact step adds ~eps |F| h)."""
    s = stream_system(law, gravity=(0, 0, 0), wall=False, external=False)
    p0 = s.momentum()
    scale = float((s.masses()[:, None] * np.abs(s.velocities())).sum())
    s.advance(30e-6, multirate=multirate)
    assert len(s.collisions()["time"]) > 20
    assert np.abs(s.momentum() - p0).max() < 1e-12 * scale


@pytest.mark.parametrize("multirate", [False, True])
def test_energy_conserved_linear_frictionless(multirate):
    """Linear law, no friction, no damping: kinetic + stored contact energy is conserved.
    Tolerance 2e-4 relative at timestep_fraction 0.1: velocity Verlet is symplectic, each
    contact loses/gains O((h/t_c)^2) of its energy because it starts between two steps
    (t_c/h ~ 45 here; measured ~3e-5)."""
    s = stream_system("linear", gravity=(0, 0, 0), wall=False, external=False, mu=0.0,
                      timestep_fraction=0.1)
    e0 = s.kinetic_energy()
    s.advance(30e-6, multirate=multirate)
    assert len(s.collisions()["time"]) > 20
    e1 = s.kinetic_energy() + s.contact_energy()
    assert abs(e1 / e0 - 1) < 2e-4


def test_friction_dissipates():
    """With friction (and e = 1) energy can only be lost by Coulomb sliding: E_end <= E_0
    (plus the 2e-4 integration tolerance of the test above)."""
    s = stream_system("linear", gravity=(0, 0, 0), wall=False, external=False, mu=0.5,
                      timestep_fraction=0.1)
    e0 = s.kinetic_energy()
    s.advance(30e-6)
    assert s.kinetic_energy() + s.contact_energy() < e0 * (1 + 2e-4)


@pytest.mark.parametrize("multirate", [False, True])
def test_mass_balance_and_removal_faces(multirate):
    """Removal per boundary and the exact integer balance injected = in flight + removed.

    Particles are aimed at each face of the box (and at an absorbing substrate) and a stream is
    scheduled from a point source; after the run every particle aimed at a face is counted at
    that face, and injected == in_flight + sum(removed) exactly."""
    s = System("linear", gravity=(0, 0, 0), dt=1e-9, multirate=multirate)
    s.add_material(Material(**STEEL))
    s.set_domain((-1e-3, -1e-3, -1e-3), (1e-3, 1e-3, 2e-3))
    s.add_plane((0, 0, 1.5e-3), (0, 0, -1), name="substrate", absorbing=True)
    dirs = np.array([[-1, 0, 0], [1, 0, 0], [0, -1, 0], [0, 1, 0], [0, 0, -1]], float)
    pos = np.array([[0.2e-3 * k - 0.4e-3, 0.3e-3, 0.0] for k in range(5)])
    s.add_spheres(pos, radii=np.full(5, 30e-6), velocities=10 * dirs)
    rng = np.random.default_rng(3)
    n = 40
    t = np.sort(rng.uniform(0, 50e-6, n))
    v = np.column_stack([rng.normal(0, 0.5, n), rng.normal(0, 0.5, n), np.full(n, 20.0)])
    x = np.column_stack([rng.uniform(-0.5e-3, 0.5e-3, n), rng.uniform(-0.5e-3, -0.3e-3, n), np.zeros(n)])
    s.schedule_insertions(t, x, v, np.full(n, 25e-6))
    s.advance(200e-6)  # the farthest face is 1.2 mm away at 10 m/s
    mb = s.mass_balance()
    assert mb["exact"] and mb["pending"] == 0
    assert mb["injected"] == 45
    rm = s.removals()
    names = s.boundary_names()
    for k, face in enumerate(["x-", "x+", "y-", "y+", "z-"]):
        b = rm["boundary"][rm["id"] == k]
        assert len(b) == 1 and names[b[0]] == face
    assert mb["removed"]["substrate"] == n  # all scheduled particles deposit at z = 1.5 mm
    assert mb["in_flight"] == 0


def test_deterministic():
    """Same inputs -> bit-identical state and events (DESIGN section 2)."""
    out = []
    for _ in range(2):
        s = stream_system("hertz_mindlin")
        s.advance(20e-6)
        out.append((s.positions(), s.velocities(), s.angular_velocities(), s.collisions()["time"]))
    for a, b in zip(*out):
        assert np.array_equal(a, b)


def test_advance_rounding_does_not_accumulate():
    """advance() keeps the target time: 1000 advances of 1.234 h land on step round(1234)."""
    s = System("linear", gravity=(0, 0, 0), dt=1e-9)
    s.add_material(Material(**STEEL))
    s.add_spheres([[0, 0, 0]], radii=[30e-6])
    for _ in range(1000):
        s.advance(1.234e-9)
    assert s.core.step == 1234
