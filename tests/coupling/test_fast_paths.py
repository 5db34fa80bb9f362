# SPDX-License-Identifier: GPL-3.0-or-later
"""The fast paths of the exchange kernel (cpp/coupling/exchange.hpp) against the general ones.

* Uniform axes are located by arithmetic on s = (x - x0)/h; graded axes by the lookup table and
  one face comparison. Both must give the same interpolant.
* The Schiller-Naumann power Re^0.687 is evaluated by the kernel's own branch-free exp/log
  (vectorisable) instead of libm's pow.
* The kernel counts non-finite forces, so the driver need not scan them.
"""

from __future__ import annotations

import numpy as np
import pytest

from powderstream._core import _coupling
from powderstream.coupling import Coupler


def _uniform_and_nudged(n=(9, 7, 11), h=0.25e-3):
    """A uniform grid and the same grid with one interior face per axis moved by 1e-10 h, which
    fails the kernel's uniformity test (faces within 1e-12 h of x0 + i h) and takes the table path."""
    uni = tuple(-2e-3 + h * np.arange(m + 1) for m in n)
    nud = []
    for f in uni:
        g = f.copy()
        g[len(g) // 2] += 1e-10 * h
        nud.append(g)
    return uni, tuple(nud)


@pytest.mark.parametrize("sides", [("free",) * 6, ("wall", "free", "wall", "wall", "free", "wall"),
                                   ("periodic", "periodic", "wall", "free", "free", "free")])
def test_uniform_path_equals_table_path(sides):
    """Value and gradient from the arithmetic (uniform) path equal those of the table path on a
    grid differing by 1e-10 h in one face, at random points, on faces, at centres and outside the
    box (clamped). Tolerance 1e-8 absolute on O(1) values and 1e-8 relative on gradients (the
    nudge moves the weights by <= 1e-10 of a cell, derivatives by 1e-10 of 1/h); a wrong cell,
    ghost rule or clamp gives O(1) differences. Gradients are compared off faces and centres (the
    derivative of the piecewise-linear interpolant jumps there; either side is right)."""
    rng = np.random.default_rng(11)
    uni, nud = _uniform_and_nudged()
    a = Coupler(*uni, sides=sides, density=1.66, viscosity=2.23e-5)
    b = Coupler(*nud, sides=sides, density=1.66, viscosity=2.23e-5)
    nz, ny, nx = a.shape
    u = rng.normal(size=(nz, ny, nx + 1))
    v = rng.normal(size=(nz, ny + 1, nx))
    w = rng.normal(size=(nz + 1, ny, nx))
    lo = np.array([f[0] for f in uni])
    hi = np.array([f[-1] for f in uni])
    pts = [lo + (hi - lo) * rng.random((400, 3))]
    smooth = [np.ones(400, bool)]  # where the interpolant of a random field is differentiable
    # points on faces, on centres, just below faces, and outside the box on every side
    for axis in range(3):
        f = uni[axis]
        for kink, vals in ((True, f), (True, 0.5 * (f[1:] + f[:-1])), (True, np.nextafter(f, -np.inf)),
                           (False, np.array([f[0] - 0.7 * (f[1] - f[0]), f[0] - 3e-3,
                                             f[-1] + 0.7 * (f[1] - f[0]), f[-1] + 5e-3]))):
            p = lo + (hi - lo) * rng.random((len(vals), 3))
            p[:, axis] = vals
            pts.append(p)
            smooth.append(np.full(len(vals), not kink))
    pts = np.concatenate(pts)
    smooth = np.concatenate(smooth)
    ra = a.exchange(u, v, w, pts, np.zeros_like(pts), np.full(len(pts), 50e-6), gradient=True)
    rb = b.exchange(u, v, w, pts, np.zeros_like(pts), np.full(len(pts), 50e-6), gradient=True)
    np.testing.assert_allclose(ra.fluid_velocity, rb.fluid_velocity, rtol=0, atol=1e-8)
    # the derivative of a piecewise-linear interpolant jumps across faces and centres, where either
    # side is right: compared where it is defined
    gscale = np.abs(rb.gradient).max()
    np.testing.assert_allclose(ra.gradient[smooth], rb.gradient[smooth], rtol=0, atol=1e-8 * gscale)
    np.testing.assert_allclose(ra.force, rb.force, rtol=1e-7, atol=1e-7 * np.abs(rb.force).max())


def test_uniform_affine_field_and_gradient_exact():
    """On a uniform grid (arithmetic path) an affine field is reproduced exactly, value and
    gradient, also for points exactly on faces (where a point may take either neighbouring cell:
    the interpolant and its derivative are continuous there for an affine field).
    Reference: trilinear interpolation is exact for affine functions; tolerance 1e-12 relative."""
    rng = np.random.default_rng(12)
    uni, _ = _uniform_and_nudged()
    cp = Coupler(*uni, density=1.66, viscosity=2.23e-5)
    G = rng.normal(size=(3, 3)) * 1e3
    c0 = rng.normal(size=3)
    xf, yf, zf = uni
    cen = [0.5 * (f[1:] + f[:-1]) for f in uni]
    lattices = [(xf, cen[1], cen[2]), (cen[0], yf, cen[2]), (cen[0], cen[1], zf)]
    comps = []
    for a, (X, Y, Z) in enumerate(lattices):
        Zg, Yg, Xg = np.meshgrid(Z, Y, X, indexing="ij")
        comps.append(c0[a] + G[a, 0] * Xg + G[a, 1] * Yg + G[a, 2] * Zg)
    lo = np.array([c[0] for c in cen])
    hi = np.array([c[-1] for c in cen])
    pts = lo + (hi - lo) * rng.random((300, 3))
    pts[:40, 0] = xf[1:-1][rng.integers(0, len(xf) - 2, 40)]  # exactly on x-faces
    pts[40:80, 2] = zf[1:-1][rng.integers(0, len(zf) - 2, 40)]  # exactly on z-faces
    res = cp.exchange(*comps, pts, np.zeros_like(pts), np.full(len(pts), 50e-6), gradient=True)
    exact = c0 + pts @ G.T
    np.testing.assert_allclose(res.fluid_velocity, exact, rtol=1e-12, atol=1e-12 * np.abs(exact).max())
    np.testing.assert_allclose(res.gradient, np.broadcast_to(G, res.gradient.shape), rtol=1e-10)


def test_locate_exact_on_uniform_faces():
    """The lookup table (built with a rounding margin, bins narrower than a cell) finds the cell of
    points exactly on faces and one ulp below them, as a binary search does."""
    uni, _ = _uniform_and_nudged(n=(72, 72, 104))
    cp = Coupler(*uni, density=1.66, viscosity=2.23e-5)
    for a, f in enumerate(uni):
        for vals in (f, np.nextafter(f, -np.inf), np.nextafter(f, np.inf)):
            pts = np.zeros((len(vals), 3)) + np.array([g[1] for g in uni])
            pts[:, a] = vals
            got = cp.locate(pts)[:, a]
            ref = np.clip(np.searchsorted(f, vals, side="right") - 1, 0, len(f) - 2)
            assert np.array_equal(got, ref)


def test_schiller_naumann_power_accuracy():
    """The kernel's Re^0.687 (exp(0.687 ln Re) by series, cpp/coupling/exchange.hpp) against
    numpy's power in 1 + 0.15 Re^0.687 over Re in [1e-30, 1000): relative error <= 1.5e-15. Bound:
    the rounding of y = 0.687 ln Re (|y| <= 4.75) carries |y| eps ~ 5e-16 into exp(y); the series
    truncations are < 1e-17; measured <= 7 ulp of the factor. Special values: Re = 0 -> 1, NaN ->
    NaN, Re >= 1000 -> Newton 0.44 Re / 24 exactly as written, inf -> inf."""
    rng = np.random.default_rng(13)
    re = np.concatenate([np.logspace(-30, np.log10(999.999), 4000), rng.uniform(0, 1000, 4000),
                         [1.0, 2.0, 0.5, 1e-300, 5e-324]])
    got = np.array([_coupling.drag_factor("schiller_naumann", r) for r in re])
    ref = 1.0 + 0.15 * np.power(re, 0.687)
    np.testing.assert_allclose(got, ref, rtol=1.5e-15, atol=0)
    assert _coupling.drag_factor("schiller_naumann", 0.0) == 1.0
    assert np.isnan(_coupling.drag_factor("schiller_naumann", float("nan")))
    for r in (1000.0, 2500.0, float("inf")):
        assert _coupling.drag_factor("schiller_naumann", r) == 0.44 * r / 24.0


def test_exchange_counts_nonfinite_forces():
    """A particle with a NaN velocity gets a NaN force and is counted (Coupler.last_nonfinite);
    the others are unaffected. Exact."""
    f = np.linspace(0, 1e-2, 5)
    cp = Coupler(f, f, f, density=1.66, viscosity=2.23e-5)
    nz, ny, nx = cp.shape
    u, v, w = np.ones((nz, ny, nx + 1)), np.zeros((nz, ny + 1, nx)), np.zeros((nz + 1, ny, nx))
    pts = np.full((200, 3), 5e-3)
    vel = np.zeros((200, 3))
    d = np.full(200, 60e-6)
    cp.exchange(u, v, w, pts, vel, d)
    assert cp.last_nonfinite == 0
    vel[[3, 150]] = np.nan
    vel[77, 2] = np.inf
    r = cp.exchange(u, v, w, pts, vel, d)
    assert cp.last_nonfinite == 3
    bad = ~np.isfinite(r.force).all(axis=1)
    assert np.array_equal(np.flatnonzero(bad), [3, 77, 150])
