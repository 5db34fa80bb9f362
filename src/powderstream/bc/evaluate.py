# SPDX-License-Identifier: GPL-3.0-or-later
"""Accuracy of the pipeline on generated images: detections matched to the ground truth.

A detected trace is attributed to the truth particle whose projected lit segment (extremities at
t_in and t_out in ``truth.json``) it lies on: the cost is the larger perpendicular distance [px]
of the detected extremities to the truth line plus the length of the detection outside the truth
segment; each detection goes to its lowest-cost particle if that cost is below 6 px (a detection
farther than that from every truth segment is a false detection; two fragments of one trace may
both go to the same particle; a trace that also holds a few dashes of a neighbour goes to the
particle whose line it follows, and its measurement error is counted in the statistics). A pair is *correct* when both its traces are
attributed to the same particle. Precision = correct / reported pairs; recall = correct pairs /
*measurable* particles, those lit for at least ``min_periods`` dash periods (shorter traces carry
too little of the dash pattern to measure; they are counted separately).
"""

from __future__ import annotations

import math

import numpy as np

from powderstream.bc.pipeline import FolderResult

__all__ = ["attribute", "evaluate"]


def _segment_cost(tr, seg) -> float:
    c0, r0, c1, r1 = seg
    p0, p1 = np.array([c0, r0]), np.array([c1, r1])
    d = p1 - p0
    L = float(np.hypot(*d))
    if L < 1e-9:
        return math.inf
    u = d / L
    n = np.array([-u[1], u[0]])
    perp = max(abs((tr.start - p0) @ n), abs((tr.end - p0) @ n))
    s = sorted(((tr.start - p0) @ u, (tr.end - p0) @ u))
    outside = max(0.0, -s[0]) + max(0.0, s[1] - L)
    return float(perp + 0.25 * outside)


def attribute(traces, particles, view: str, gate: float = 6.0) -> dict[int, int]:
    """{trace index: particle id} for the traces of one view."""
    if not traces or not particles:
        return {}
    c = np.array([[_segment_cost(t, p[view]) for p in particles] for t in traces])
    best = np.argmin(c, axis=1)
    return {traces[i].index: particles[j]["id"] for i, j in enumerate(best) if c[i, j] <= gate}


def evaluate(result: FolderResult, truth: dict, min_periods: float = 2.5) -> dict:
    """Errors and pairing scores of a processed generated folder against its truth."""
    frames = {f["index"]: f for f in truth["frames"]}
    f_mod = truth["config"]["modulation_frequency"]
    rows = []
    n_reported = n_correct = n_measurable = n_measurable_found = 0
    for fr in result.frames:
        tf = frames[int(fr["number"])]
        parts = tf["particles"]
        byid = {p["id"]: p for p in parts}
        af = attribute(fr["traces"]["front"], parts, "front")
        as_ = attribute(fr["traces"]["side"], parts, "side")
        meas = {p["id"] for p in parts if p["periods"] >= min_periods}
        n_measurable += len(meas)
        found = set()
        for (i, j, cost), traj in zip(fr["pairs"], fr["trajectories"]):
            n_reported += 1
            pid = af.get(i)
            if pid is None or as_.get(j) != pid:
                continue
            n_correct += 1
            p = byid[pid]
            if pid in meas and pid not in found:
                n_measurable_found += 1
            found.add(pid)
            v = np.array(p["velocity"])
            ang = math.degrees(math.acos(min(1.0, float(traj["direction"] @ v) / np.linalg.norm(v))))
            rows.append({
                "speed_true": p["speed"], "speed": traj["speed"], "speed_err": traj["speed_err"],
                "length_speed": traj["length_speed"], "direction_error_deg": ang,
                "fully_inside": p["fully_inside"], "periods": p["periods"],
                "polar_true": p["polar"], "polar": traj["polar"],
            })
    rel = np.array([(r["speed"] - r["speed_true"]) / r["speed_true"] for r in rows])
    rel_len = np.array([(r["length_speed"] - r["speed_true"]) / r["speed_true"] for r in rows])
    full = np.array([r["fully_inside"] for r in rows], dtype=bool)
    ang = np.array([r["direction_error_deg"] for r in rows])
    pull = np.array([(r["speed"] - r["speed_true"]) / r["speed_err"] for r in rows])

    def med(x):
        return float(np.median(np.abs(x))) if x.size else math.nan

    return {
        "p90_speed_error": float(np.percentile(np.abs(rel), 90)) if rel.size else math.nan,
        "p90_direction_error_deg": float(np.percentile(ang, 90)) if ang.size else math.nan,
        "pairs_reported": n_reported,
        "pairs_correct": n_correct,
        "measurable": n_measurable,
        "measurable_found": n_measurable_found,
        "precision": n_correct / n_reported if n_reported else math.nan,
        "recall": n_measurable_found / n_measurable if n_measurable else math.nan,
        "median_speed_error": med(rel),
        "median_direction_error_deg": med(ang),
        "speed_bias_dash_full": float(np.median(rel[full])) if full.any() else math.nan,
        "speed_bias_dash_partial": float(np.median(rel[~full])) if (~full).any() else math.nan,
        "speed_bias_length_full": float(np.median(rel_len[full])) if full.any() else math.nan,
        "speed_bias_length_partial": float(np.median(rel_len[~full])) if (~full).any() else math.nan,
        "n_full": int(full.sum()),
        "n_partial": int((~full).sum()),
        "speed_pull_std": float(np.std(pull)) if pull.size > 1 else math.nan,
        # robust spread of (measured - true) / stated sigma: 1 if the per-trace uncertainty is right
        "speed_pull_robust": float(1.4826 * np.median(np.abs(pull - np.median(pull))))
        if pull.size > 1 else math.nan,
        "rows": rows,
        "f_mod": f_mod,
    }
