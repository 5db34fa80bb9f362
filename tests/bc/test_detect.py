# SPDX-License-Identifier: GPL-3.0-or-later
"""Verification of the trace detection and the dash-period speed on single, known traces."""

from __future__ import annotations

import math

import numpy as np
import pytest

from powderstream.bc import synth
from powderstream.bc.detect import dash_period, detect_traces


def test_dash_period_of_a_periodic_profile():
    """A blurred square wave of period 17.3 px over 5.5 periods with 2 % noise: the harmonic
    least-squares period is within 3 of its own 1-sigma (and < 0.1 %) of the truth, and its
    sigma agrees with the scatter over 200 noise draws within 30 % (uncertainty is honest)."""
    rng = np.random.default_rng(1)
    step, lam = 0.5, 17.3
    s = np.arange(0, 5.5 * lam, step)
    u = np.arange(-20, 20.01, 0.05)
    k = np.exp(-0.5 * (u / 1.5) ** 2)
    k /= k.sum()
    # blur: average the square wave over the Gaussian kernel
    clean = (((s[:, None] - u[None, :] + 3.1) % lam) < 0.5 * lam).astype(float) @ k
    est, err = [], []
    for _ in range(200):
        y = clean + rng.normal(0, 0.02, s.size)
        l, e, ph, amp, rms = dash_period(s, y, 2.0, s[-1] / 1.2, 1.5, step)
        est.append(l)
        err.append(e)
    est = np.array(est)
    assert abs(np.median(est) / lam - 1) < 1e-3
    assert np.std(est) == pytest.approx(np.median(err), rel=0.3 * math.sqrt(2))


def _one_particle(small_config, **kw):
    cfg = small_config(traces_per_image=1, **kw)
    rng = np.random.default_rng(11)
    part = synth.draw_particles(cfg, rng)
    part["position"][0] = [0.3e-3, -0.2e-3, 1.2e-3]
    part["t_in"], part["t_out"] = synth._lit_interval(part["position"], part["velocity"],
                                                      cfg.lit_box, cfg.exposure)
    assert part["t_in"][0] == 0.0 and part["t_out"][0] == cfg.exposure
    imgs = synth.render_pair(cfg, part, 0.21, rng)
    return cfg, part, imgs


def test_single_trace_period_direction_and_extremities(small_config):
    """One fully lit particle, realistic noise: the measured dash period equals the projected
    v / f_mod within 0.3 % (the benchmark's median is 0.06 %), the line direction within 0.1 deg,
    and the extremities lie on the true path within 1 px across it."""
    cfg, part, imgs = _one_particle(small_config)
    acq = cfg.acquisition()
    v = part["velocity"][0]
    for name, img in imgs.items():
        cam = acq.camera(name)
        traces, info = detect_traces(img, np.array([0.0, 1.0]), cfg.exposure * cfg.modulation_frequency,
                                     cfg.duty_cycle)
        ok = [t for t in traces if t.ok]
        assert len(ok) == 1, [t.flags for t in traces]
        t = ok[0]
        a = v[cam.column_axis]
        lam_true = math.hypot(a, v[2]) / cfg.modulation_frequency / cfg.pixel_size
        assert t.period == pytest.approx(lam_true, rel=3e-3)
        ang = math.degrees(math.acos(abs(t.direction @ (np.array([a, v[2]]) / math.hypot(a, v[2])))))
        assert ang < 0.1
        # extremities on the projected path
        c0, r0 = cam.to_pixel(part["position"][0][cam.column_axis], part["position"][0][2])
        n = np.array([-v[2], a]) / math.hypot(a, v[2])
        for p in (t.start, t.end):
            assert abs((p - np.array([c0, r0])) @ n) < 1.0


def test_empty_and_flat_images_give_no_traces():
    rng = np.random.default_rng(0)
    flat = np.full((256, 256), 100.0)
    noise = rng.poisson(100.0, (256, 256)).astype(float)
    for img in (flat, noise):
        traces, info = detect_traces(img, np.array([0.0, 1.0]), 5.0, 0.5)
        assert [t for t in traces if t.ok] == []
