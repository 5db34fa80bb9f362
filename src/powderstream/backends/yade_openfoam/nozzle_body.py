# SPDX-License-Identifier: GPL-3.0-or-later
"""Point-in-nozzle-body test for the YADE side (numpy only: also imported by the YADE driver,
which runs in YADE's Python without powderstream; the translation copies this file beside it).

The body is the one of :meth:`powderstream.nozzle.Nozzle.signed_distance`: a solid of
revolution about z for z <= 0 (flat tip face of radius ``tip_radius``, a cone side widening by
tan(cone_half_angle) per unit height up to ``body_height``, a cylinder above), minus the holes
(jet bores and the shielding bore: infinite cylinders given by a point, a unit axis and a
radius). Exact boolean test, no sampled grid: a particle in a bore close to its wall is not
"inside" (a sampled signed distance, interpolated across a 1.5 mm bore, would say it is).
"""

from __future__ import annotations

import numpy as np


def body_description(nozzle) -> dict:
    """The JSON-able description of ``nozzle``'s body (a :class:`powderstream.nozzle.Nozzle`)."""
    holes = []
    if nozzle.kind == "discrete":
        for o in nozzle.outlets:
            if o.kind == "jet":
                holes.append({"point": [float(v) for v in o.centre],
                              "axis": [float(v) for v in o.axis], "radius": float(o.radius)})
    if nozzle.has_shielding:
        holes.append({"point": [0.0, 0.0, 0.0], "axis": [0.0, 0.0, 1.0],
                      "radius": 0.5 * float(nozzle.shielding_diameter)})
    return {"tip_radius": 0.5 * float(nozzle.tip_diameter),
            "cone_half_angle": float(nozzle.cone_half_angle),
            "body_height": float(nozzle.body_height), "holes": holes}


def inside_body(points, body: dict | None) -> np.ndarray:
    """Bool (N,): the points [m] (N, 3) are in the solid body (see the module doc)."""
    p = np.asarray(points, dtype=float).reshape(-1, 3)
    if body is None or len(p) == 0:
        return np.zeros(len(p), dtype=bool)
    rho = np.hypot(p[:, 0], p[:, 1])
    h = np.minimum(np.maximum(-p[:, 2], 0.0), float(body["body_height"]))
    radius_at = float(body["tip_radius"]) + h * np.tan(float(body["cone_half_angle"]))
    solid = (p[:, 2] <= 0.0) & (rho <= radius_at)
    for hole in body.get("holes", []):
        a = np.asarray(hole["axis"], dtype=float)
        a = a / np.linalg.norm(a)
        rel = p - np.asarray(hole["point"], dtype=float)
        perp = rel - np.outer(rel @ a, a)
        solid &= np.einsum("ij,ij->i", perp, perp) > float(hole["radius"]) ** 2
    return solid
