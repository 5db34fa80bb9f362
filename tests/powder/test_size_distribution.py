# SPDX-License-Identifier: GPL-3.0-or-later
"""Size distribution: sieve tables (mass/number basis) and the truncated log-normal law."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from scipy import integrate, stats

from powderstream.errors import CaseError
from powderstream.powder import SizeDistribution

UM = 1e-6


def test_mass_to_number_basis_exact():
    """Mass basis -> number basis on a known table. With a number density uniform in d inside a
    bin, <d^3> over [1, 2] is (2^4 - 1)/4 = 3.75 and over [2, 3] is (3^4 - 2^4)/4 = 16.25 (units
    of 1e-5 m cubed), so equal mass fractions give number fractions 16.25/20 = 13/16 and 3/16.
    Reference: hand calculation above. Tolerance 1e-15 (round-off)."""
    e = np.array([1.0, 2.0, 3.0]) * 1e-5
    sd = SizeDistribution.table(e, [0.5, 0.5], "mass")
    assert np.allclose(sd.number_fractions, [13 / 16, 3 / 16], rtol=0, atol=1e-15)
    back = SizeDistribution.table(e, sd.number_fractions, "number")
    assert np.allclose(back.mass_fractions, [0.5, 0.5], rtol=0, atol=1e-15)
    # E[d^3] = 13/16 * 3.75 + 3/16 * 16.25 = 6.09375 (1e-15 m^3)
    assert sd.moment(3) == pytest.approx(6.09375e-15, rel=1e-14)
    rho = 7980.0
    assert sd.number_mean_mass(rho) == pytest.approx(rho * math.pi / 6 * 6.09375e-15, rel=1e-14)


def test_table_moments_against_quadrature():
    """E[d^k] (k = 1, 3, 6) of the default sieve table against adaptive quadrature of the
    piecewise-constant number density. Tolerance 1e-10 relative (quadrature accuracy)."""
    e = np.array([45, 53, 63, 75, 90, 106]) * UM
    sd = SizeDistribution.table(e, [0.10, 0.20, 0.30, 0.25, 0.15], "mass", density=7980.0)
    dens = sd.number_fractions / np.diff(e)
    for k in (1, 3, 6):
        ref = sum(integrate.quad(lambda x: x**k * dens[i], e[i], e[i + 1], epsabs=0, epsrel=1e-13)[0] for i in range(5))
        assert sd.moment(k) == pytest.approx(ref, rel=1e-10)
    # the sampled law is the same: KS against the exact CDF at a fixed seed, p > 1e-3
    d = sd.sample_diameters(np.random.default_rng(1), 5000)
    assert d.min() >= e[0] and d.max() <= e[-1]
    assert stats.kstest(d, sd.cdf).pvalue > 1e-3
    # mass CDF reaches each cumulative mass fraction at the sieve edges (exactly, round-off)
    assert np.allclose(sd.cdf(e, "mass"), np.concatenate([[0], np.cumsum(sd.mass_fractions)]), atol=1e-14)


def _trunc_lognormal_quantiles(mu, sigma, lo, hi, q):
    a, b = (math.log(lo) - mu) / sigma, (math.log(hi) - mu) / sigma
    return np.exp(mu + sigma * stats.truncnorm.ppf(q, a, b))


@pytest.mark.parametrize("basis", ["mass", "number"])
def test_lognormal_fit_reproduces_quantiles(basis):
    """d10/d50/d90 generated from a known truncated log-normal (scipy.stats.truncnorm in ln d,
    independent of the code under test) are fitted back: parameters to 1e-7 relative and the
    three quantiles to 1e-9 relative (least-squares convergence, xtol 1e-15), no warning."""
    mu, sigma, lo, hi = math.log(68 * UM), 0.22, 45 * UM, 106 * UM
    d10, d50, d90 = _trunc_lognormal_quantiles(mu, sigma, lo, hi, [0.1, 0.5, 0.9])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sd = SizeDistribution.lognormal(d10, d50, d90, lo, hi, basis=basis)
    assert sd.mu_basis == pytest.approx(mu, rel=1e-7)
    assert sd.sigma == pytest.approx(sigma, rel=1e-7)
    got = [sd.cdf(np.array([x]), basis)[0] for x in (d10, d50, d90)]
    assert np.allclose(got, [0.1, 0.5, 0.9], rtol=0, atol=1e-9)
    assert sd.fit_residual < 1e-9


def test_lognormal_untruncated_closed_form_and_warning():
    """Without truncation the fit is mu = ln d50, sigma = ln(d90/d10)/(2 z_0.9) exactly; an
    inconsistent triple (asymmetric in log space by far more than 3 %) warns."""
    sd = SizeDistribution.lognormal(50 * UM, 70 * UM, 98 * UM, basis="number")
    assert sd.mu == pytest.approx(math.log(70 * UM), rel=1e-15)
    assert sd.sigma == pytest.approx(math.log(98 / 50) / (2 * stats.norm.ppf(0.9)), rel=1e-14)
    with pytest.warns(UserWarning, match="not log-normal"):
        SizeDistribution.lognormal(30 * UM, 70 * UM, 90 * UM, basis="number")


def test_mass_basis_lognormal_number_law():
    """A mass-basis law f_m gives the number law n(d) ~ f_m(d) / d^3 (Hatch-Choate), so
    E_n[d^3] = 1 / int f_m(d) d^-3 dd with f_m normalised; checked by quadrature of the truncated
    mass density built from scipy.stats. Tolerance 1e-9 relative (quadrature)."""
    lo, hi = 45 * UM, 106 * UM
    sd = SizeDistribution.lognormal(55 * UM, 72 * UM, 94 * UM, lo, hi, basis="mass", density=7980.0)
    fm = stats.lognorm(sd.sigma, scale=math.exp(sd.mu_basis))
    z = fm.cdf(hi) - fm.cdf(lo)
    inv = integrate.quad(lambda d: fm.pdf(d) / z / d**3, lo, hi, epsabs=0, epsrel=1e-13)[0]
    assert sd.moment(3) == pytest.approx(1.0 / inv, rel=1e-9)
    m1 = integrate.quad(lambda d: fm.pdf(d) / z / d**2, lo, hi, epsabs=0, epsrel=1e-13)[0]
    assert sd.moment(1) == pytest.approx(m1 / inv, rel=1e-9)
    assert sd.number_mean_mass() == pytest.approx(7980.0 * math.pi / 6 / inv, rel=1e-9)
    d = sd.sample_diameters(np.random.default_rng(2), 5000)
    assert d.min() >= lo and d.max() <= hi
    assert stats.kstest(d, sd.cdf).pvalue > 1e-3


@pytest.mark.parametrize(
    "make",
    [
        lambda: SizeDistribution.table([45e-6, 53e-6], [0.9], "mass"),
        lambda: SizeDistribution.table([53e-6, 45e-6], [1.0], "mass"),
        lambda: SizeDistribution.table([45e-6, 53e-6], [1.0], "volume"),
        lambda: SizeDistribution.lognormal(70e-6, 60e-6, 90e-6),
        lambda: SizeDistribution.lognormal(50e-6, 60e-6, 90e-6, d_min=55e-6),
        lambda: SizeDistribution("weibull"),
    ],
)
def test_bad_distributions_are_case_errors(make):
    with pytest.raises(CaseError):
        make()


def test_from_case():
    """from_case reads the case's table and density (default: 316L sieve table, mass basis)."""
    from powderstream.case import Case

    sd = SizeDistribution.from_case(Case.default())
    assert sd.kind == "table" and sd.basis == "mass" and sd.density == 7980.0
    assert sd.support == pytest.approx((45e-6, 106e-6))
    c = Case.model_validate({"powder": {"size_distribution": {"kind": "lognormal"}}})
    ln = SizeDistribution.from_case(c)
    assert ln.kind == "lognormal" and ln.support == pytest.approx((45e-6, 106e-6))


from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402


@settings(max_examples=60, deadline=None)
@given(
    widths=st.lists(st.floats(1e-6, 50e-6), min_size=1, max_size=8),
    weights=st.lists(st.floats(0.01, 1.0), min_size=8, max_size=8),
    start=st.floats(5e-6, 100e-6),
    u=st.lists(st.floats(0.0, 1.0, exclude_max=True), min_size=1, max_size=20),
)
def test_table_properties(widths, weights, start, u):
    """Any valid table: mass -> number -> mass basis round trip (1e-12), the number CDF inverts
    the quantile function (cdf(quantile(u)) = u, 1e-9) and quantiles stay inside the sieve
    range; the number fractions follow w_i / <d^3>_i (ratio test, 1e-12)."""
    edges = start + np.concatenate([[0.0], np.cumsum(widths)])
    w = np.asarray(weights[: len(widths)])
    w = w / w.sum()
    sd = SizeDistribution.table(edges, w / math.fsum(w), "mass")
    back = SizeDistribution.table(edges, sd.number_fractions / math.fsum(sd.number_fractions), "number")
    assert np.allclose(back.mass_fractions, sd.mass_fractions, rtol=1e-12, atol=1e-15)
    a, b = edges[:-1], edges[1:]
    m3 = (b**4 - a**4) / (4 * (b - a))
    ratio = sd.number_fractions * m3 / sd.mass_fractions
    assert np.allclose(ratio, ratio[0], rtol=1e-12)
    d = sd.quantile(np.asarray(u))
    assert np.all((d >= edges[0]) & (d <= edges[-1]))
    assert np.allclose(sd.cdf(d), u, rtol=0, atol=1e-9)
