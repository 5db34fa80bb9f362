# SPDX-License-Identifier: GPL-3.0-or-later
"""Shared builders for the DEM tests: a dilute-to-moderate cloud of powder spheres."""

from __future__ import annotations

import numpy as np
import pytest

from powderstream.dem import Material, System

STEEL = dict(density=7980.0, youngs_modulus=193e9, poisson_ratio=0.3)


def cloud(n: int, phi: float, seed: int, r_lo: float = 22.5e-6, r_hi: float = 53e-6):
    """n non-overlapping spheres (radii uniform in [r_lo, r_hi]) in a cube at volume fraction
    phi, by rejection; returns (positions, radii, side)."""
    rng = np.random.default_rng(seed)
    r = rng.uniform(r_lo, r_hi, n)
    side = ((4 / 3 * np.pi * r**3).sum() / phi) ** (1 / 3)
    x = np.empty((n, 3))
    for i in range(n):
        while True:
            p = rng.uniform(0, side, 3)
            if i == 0 or np.all(np.linalg.norm(x[:i] - p, axis=1) > r[:i] + r[i] + 1e-7):
                x[i] = p
                break
    return x, r, side


def stream_system(law: str, *, seed: int = 1, n: int = 300, phi: float = 0.02, sigma: float = 5.0,
                  mean=(0.0, 0.0, 10.0), gravity=(0.0, 0.0, 9.81), mu: float = 0.3,
                  e: float | None = None, wall: bool = True, external: bool = True,
                  timestep_fraction: float = 0.3) -> System:
    """A colliding 'stream': random velocities sigma [m/s] around a mean, optional wall at
    x = -60 um, optional constant external force per particle (as a drag would be)."""
    rng = np.random.default_rng(seed + 1000)
    x, r, side = cloud(n, phi, seed)
    v = rng.normal(0.0, sigma, (n, 3)) + np.asarray(mean)
    s = System(law, gravity=gravity, timestep_fraction=timestep_fraction, flight_step=1e-6)
    if e is None:
        e = 1.0 if law == "linear" else 0.7
    s.add_material(Material(friction=mu, restitution=e, **STEEL))
    s.add_spheres(x, radii=r, velocities=v)
    if wall:
        s.add_plane((-6e-5, 0, 0), (1, 0, 0), name="wall")
    if external:
        m = s.masses()
        s.set_external_force(m[:, None] * rng.normal(0.0, 200.0, (n, 3)))  # ~ drag, 200 m/s^2
    return s


@pytest.fixture
def make_stream():
    return stream_system
