# SPDX-License-Identifier: GPL-3.0-or-later
"""Verification of the law fits (maximum likelihood, model choice, intervals) and of the jet frame
against the outlet-BC conventions of powderstream.powder."""

from __future__ import annotations

import math

import numpy as np
import pytest

from powderstream.bc import laws


def test_speed_fits_recover_parameters_and_choose_the_law():
    """MLE of a normal and a log-normal sample of n = 4000. Tolerance 4 standard errors
    (sigma/sqrt(n) for the mean, sigma/sqrt(2n) for the std): fails by chance with p < 1e-4."""
    rng = np.random.default_rng(5)
    n = 4000
    for law, mean, std in (("normal", 10.0, 1.0), ("lognormal", 8.0, 2.0)):
        v = laws.sample_speed(rng, n, law, mean, std)
        f = laws.fit_speed(v, rng, n_boot=100)
        assert f.law == law
        assert abs(f.params["mean"] - mean) < 4 * std / math.sqrt(n)
        assert abs(f.params["std"] - std) < 4 * std / math.sqrt(2 * n) * (1.5 if law == "lognormal" else 1)
        lo, hi = f.ci95["mean"]
        assert lo < f.params["mean"] < hi
        # the bootstrap interval has the analytic width 2 * 1.96 sigma / sqrt(n) within 25 %
        assert (hi - lo) == pytest.approx(2 * 1.96 * std / math.sqrt(n), rel=0.25)


def test_polar_and_azimuth_fits():
    """Half-normal MLE sigma^2 = mean(theta^2); von Mises kappa from A1(kappa) = R (Mardia &
    Jupp 5.3.1); n = 4000, tolerance 4 standard errors (sigma / sqrt(2n) for the half-normal,
    about 1 / sqrt(n A1'(kappa)) for kappa)."""
    rng = np.random.default_rng(6)
    n = 4000
    th = laws.sample_polar(rng, n, "folded_normal", math.radians(2.0))
    f = laws.fit_polar(th, rng, n_boot=50)
    assert f.law == "folded_normal"
    assert abs(f.params["sigma"] - math.radians(2)) < 4 * math.radians(2) / math.sqrt(2 * n)
    cone = laws.fit_polar(laws.sample_polar(rng, n, "uniform_cone", 0.1), rng, n_boot=0)
    assert cone.law == "uniform_cone" and cone.params["max"] == pytest.approx(0.1, rel=2e-3)
    ph = laws.sample_azimuth(rng, n, "von_mises", 1.0, 2.0)
    a = laws.fit_azimuth(ph, rng, n_boot=50)
    assert a.law == "von_mises"
    assert abs(a.params["kappa"] - 2.0) < 4 * 0.045  # se(kappa) = 0.045 at kappa 2, n 4000
    assert abs(a.params["mean"] - 1.0) < 4 / math.sqrt(n * 2.0 * 0.7)
    u = laws.fit_azimuth(laws.sample_azimuth(rng, 500, "uniform"), rng, n_boot=0)
    assert u.law == "uniform"


def test_angles_roundtrip_and_frame_matches_outlet_bc():
    """direction_from_angles and angles_from_direction are inverse; for jet_axis = z the azimuth
    is measured from +x toward +y (OutletBC: from e_r toward axis x e_r, with e_r = +x for the
    jet on +x), and the folded normal agrees with powder.OutletBC's sampler (KS test)."""
    from scipy import stats

    from powderstream.powder.outlet_bc import PolarAngleLaw

    rng = np.random.default_rng(7)
    axis = np.array([-math.sin(0.4), 0.0, math.cos(0.4)])
    th = laws.sample_polar(rng, 100, "folded_normal", 0.05)
    ph = laws.sample_azimuth(rng, 100, "uniform")
    d = laws.direction_from_angles(axis, th, ph)
    t2, p2 = laws.angles_from_direction(axis, d)
    np.testing.assert_allclose(t2, th, atol=1e-12)
    np.testing.assert_allclose(np.angle(np.exp(1j * (p2 - ph))), 0, atol=1e-9)
    a, e1, e2 = laws.jet_frame([0, 0, 1])
    np.testing.assert_array_equal(e1, [1, 0, 0])
    np.testing.assert_array_equal(e2, [0, 1, 0])
    law = PolarAngleLaw("folded_normal", sigma=0.05)
    big = laws.sample_polar(rng, 3000, "folded_normal", 0.05)
    assert stats.kstest(big, law.cdf).pvalue > 1e-3
