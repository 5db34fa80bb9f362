# SPDX-License-Identifier: GPL-3.0-or-later
"""Signed-distance primitives of the nozzle body (negative inside the solid) [m].

Conventions: points are arrays of shape (N, 3) [m] in the nozzle frame (z = nozzle axis, from the
tip toward the workpiece; tip centre at the origin). Every function returns (N,) [m].

Exactness (the facts used, standard results of constructive solid geometry, e.g. Hart 1996,
"Sphere tracing", The Visual Computer 12:527):

* the distance to a solid of revolution equals the 2-D distance, in the meridian half-plane
  (rho = sqrt(x^2 + y^2) >= 0, z), to its profile; so the revolved profiles here are exact;
* an infinite circular cylinder: rho_axis - R, exact;
* the difference A \\ B as max(d_A, -d_B) is exact inside the result and a lower bound of the
  distance outside it (the true distance is >= the value). A DEM wall that tests ``sdf < r`` is
  therefore conservative (never misses a contact that exists); the CFD solid mask (``sdf < 0``)
  is exact, since the sign is always right.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "segment_distance_2d",
    "ray_distance_2d",
    "revolved_body",
    "cylinder",
    "conical_slab",
    "difference",
]


def segment_distance_2d(
    u: np.ndarray, v: np.ndarray, a: tuple[float, float], b: tuple[float, float]
) -> np.ndarray:
    """Distance [m] from the 2-D points (u, v) to the segment a-b (closest-point projection)."""
    ax, ay = a
    dx, dy = b[0] - ax, b[1] - ay
    length2 = dx * dx + dy * dy
    t = np.clip(((u - ax) * dx + (v - ay) * dy) / length2, 0.0, 1.0)
    return np.hypot(u - ax - t * dx, v - ay - t * dy)


def ray_distance_2d(
    u: np.ndarray, v: np.ndarray, a: tuple[float, float], direction: tuple[float, float]
) -> np.ndarray:
    """Distance [m] from (u, v) to the ray a + t direction, t >= 0 (direction a unit vector)."""
    dx, dy = direction
    t = np.maximum((u - a[0]) * dx + (v - a[1]) * dy, 0.0)
    return np.hypot(u - a[0] - t * dx, v - a[1] - t * dy)


def revolved_body(
    points: np.ndarray, tip_radius: float, cone_half_angle: float, body_height: float
) -> np.ndarray:
    """Exact SDF [m] of the nozzle body envelope: a solid of revolution about z, z <= 0.

    Profile in the meridian half-plane (rho, z): the flat tip face z = 0, rho <= tip_radius; a
    conical side rho = tip_radius + h tan(cone_half_angle) for the height h = -z in
    [0, body_height]; above it a cylinder of radius R_top = tip_radius + body_height tan(cone)
    extending to z -> -inf (the modelled body ends at ``body_height``; the domain should not reach
    beyond it, and a semi-infinite cylinder keeps the distance exact without a spurious top cap).
    """
    p = np.asarray(points, dtype=float)
    rho = np.hypot(p[:, 0], p[:, 1])
    z = p[:, 2]
    r_top = tip_radius + body_height * np.tan(cone_half_angle)
    # Boundary pieces of the profile: tip face, cone side, upper cylinder (a ray toward -z).
    d_face = segment_distance_2d(rho, z, (0.0, 0.0), (tip_radius, 0.0))
    d_side = segment_distance_2d(rho, z, (tip_radius, 0.0), (r_top, -body_height))
    d_top = ray_distance_2d(rho, z, (r_top, -body_height), (0.0, -1.0))
    dist = np.minimum(np.minimum(d_face, d_side), d_top)
    # Inside: below the tip face and within the profile radius at that height.
    h = -z
    radius_at = np.where(h <= body_height, tip_radius + np.maximum(h, 0.0) * np.tan(cone_half_angle), r_top)
    inside = (z <= 0.0) & (rho <= radius_at)
    return np.where(inside, -dist, dist)


def cylinder(points: np.ndarray, point: np.ndarray, axis: np.ndarray, radius: float) -> np.ndarray:
    """Exact SDF [m] of the infinite circular cylinder of ``radius`` about the line
    point + t axis (axis a unit vector): distance to the line minus the radius."""
    p = np.asarray(points, dtype=float) - np.asarray(point, dtype=float)
    a = np.asarray(axis, dtype=float)
    along = p @ a
    perp2 = np.einsum("ij,ij->i", p, p) - along * along
    return np.sqrt(np.maximum(perp2, 0.0)) - radius


def conical_slab(
    points: np.ndarray, ring_radius: float, half_angle: float, width: float
) -> np.ndarray:
    """SDF [m] of the conical slit of the annular nozzle: the points whose meridian distance to
    the mid-cone is below width/2.

    The mid-cone has its apex at the focus (0, 0, ring_radius / tan(half_angle)) and passes through
    the ring rho = ring_radius on the tip face z = 0; in the meridian half-plane it is the line
    through (ring_radius, 0) with unit normal n = (cos a, sin a). The slab |(rho - R_o) cos a +
    z sin a| < width/2 revolved about z is exact wherever the nearest slab point has rho >= 0,
    which holds everywhere in and near the nozzle body (z <= 0; the line reaches rho = 0 only at
    the focus, in front of the tip).
    """
    p = np.asarray(points, dtype=float)
    rho = np.hypot(p[:, 0], p[:, 1])
    across = (rho - ring_radius) * np.cos(half_angle) + p[:, 2] * np.sin(half_angle)
    return np.abs(across) - 0.5 * width


def difference(solid: np.ndarray, *holes: np.ndarray) -> np.ndarray:
    """SDF of ``solid`` minus the union of ``holes``: max(d_solid, -min(d_holes)); exact inside,
    a lower bound of the distance outside (module docstring)."""
    out = np.asarray(solid, dtype=float)
    for h in holes:
        out = np.maximum(out, -np.asarray(h, dtype=float))
    return out
