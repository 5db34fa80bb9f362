# SPDX-License-Identifier: GPL-3.0-or-later
"""Outlet-BC laws: the jet frame, sampling (for the synthetic generator) and maximum-likelihood fits.

The laws are those of the outlet boundary condition (contract section 1):

- speed [m/s]: ``normal`` (mean, std) or ``lognormal`` given by the mean and std *of the speed*
  (so ln v ~ N(mu, s) with mean = exp(mu + s^2/2), std = mean sqrt(exp(s^2) - 1));
- polar angle theta [rad] to the jet axis: ``folded_normal`` (theta = |N(0, sigma)|, a half-normal)
  or ``uniform_cone`` (directions uniform in solid angle inside the cone theta <= max);
- azimuth phi [rad] around the jet axis: ``uniform`` or ``von_mises`` (mean, kappa).

Jet frame (written down once, used by the generator and the reconstruction): ``a`` is the jet
axis; ``e1`` is world +x projected onto the plane normal to ``a`` (world +y if a is within 25 deg
of x), ``e2 = a x e1``. A direction is cos(theta) a + sin(theta) (cos(phi) e1 + sin(phi) e2).

Fits are maximum likelihood (closed form except the von Mises kappa, found from the mean
resultant length by a bracketed root of A1(kappa) = R, Mardia & Jupp 2000, section 5.3.1);
the choice between two candidate laws is by the Akaike criterion 2k - 2 ln L; 95 % confidence
intervals are percentile bootstrap intervals (Efron & Tibshirani 1993, ch. 13), seeded.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy import optimize, special, stats

__all__ = [
    "jet_frame", "direction_from_angles", "angles_from_direction", "sample_speed", "sample_polar",
    "sample_azimuth", "LawFit", "fit_speed", "fit_polar", "fit_azimuth",
]


def jet_frame(axis) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(a, e1, e2): the jet axis and the two unit vectors that measure the azimuth."""
    a = np.asarray(axis, dtype=float)
    a = a / np.linalg.norm(a)
    ref = np.array([1.0, 0.0, 0.0]) if abs(a[0]) < math.cos(math.radians(25.0)) else np.array(
        [0.0, 1.0, 0.0]
    )
    e1 = ref - ref.dot(a) * a
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(a, e1)
    return a, e1, e2


def direction_from_angles(axis, polar: np.ndarray, azimuth: np.ndarray) -> np.ndarray:
    """(n, 3) unit directions with polar angle ``polar`` [rad] to ``axis`` and azimuth [rad]."""
    a, e1, e2 = jet_frame(axis)
    polar = np.asarray(polar, dtype=float)[:, None]
    azimuth = np.asarray(azimuth, dtype=float)[:, None]
    return np.cos(polar) * a + np.sin(polar) * (np.cos(azimuth) * e1 + np.sin(azimuth) * e2)


def angles_from_direction(axis, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(polar, azimuth) [rad] of the (n, 3) directions ``d`` in the jet frame of ``axis``;
    azimuth in [0, 2 pi)."""
    a, e1, e2 = jet_frame(axis)
    d = np.asarray(d, dtype=float)
    d = d / np.linalg.norm(d, axis=1, keepdims=True)
    ca = d @ a
    polar = np.arctan2(np.linalg.norm(np.cross(d, a), axis=1), ca)
    az = np.mod(np.arctan2(d @ e2, d @ e1), 2.0 * np.pi)
    return polar, az


# ---------------------------------------------------------------------------------- sampling
def _lognormal_params(mean: float, std: float) -> tuple[float, float]:
    """(mu, s) of ln v for a log-normal speed of the given mean and std [m/s]."""
    s2 = math.log1p((std / mean) ** 2)
    return math.log(mean) - 0.5 * s2, math.sqrt(s2)


def sample_speed(rng: np.random.Generator, n: int, law: str, mean: float, std: float) -> np.ndarray:
    """n speeds [m/s] from the law; a normal law is redrawn below 0 (negligible for std << mean)."""
    if law == "normal":
        v = rng.normal(mean, std, n)
        bad = v <= 0
        while bad.any():
            v[bad] = rng.normal(mean, std, int(bad.sum()))
            bad = v <= 0
        return v
    if law == "lognormal":
        mu, s = _lognormal_params(mean, std)
        return rng.lognormal(mu, s, n)
    raise ValueError(f"unknown speed law {law!r}")


def sample_polar(rng: np.random.Generator, n: int, law: str, value: float) -> np.ndarray:
    """n polar angles [rad]: ``folded_normal`` (value = sigma) or ``uniform_cone`` (value = max)."""
    if law == "folded_normal":
        return np.abs(rng.normal(0.0, value, n))
    if law == "uniform_cone":
        # uniform in solid angle: cos(theta) uniform in [cos(max), 1]
        return np.arccos(1.0 - rng.random(n) * (1.0 - math.cos(value)))
    raise ValueError(f"unknown polar-angle law {law!r}")


def sample_azimuth(
    rng: np.random.Generator, n: int, law: str, mean: float = 0.0, kappa: float = 0.0
) -> np.ndarray:
    """n azimuths [rad] in [0, 2 pi): ``uniform`` or ``von_mises`` (mean, kappa)."""
    if law == "uniform":
        return rng.random(n) * 2.0 * np.pi
    if law == "von_mises":
        return np.mod(rng.vonmises(mean, kappa, n), 2.0 * np.pi)
    raise ValueError(f"unknown azimuth law {law!r}")


# -------------------------------------------------------------------------------------- fits
@dataclass
class LawFit:
    """A fitted law: the chosen law and parameters, the competing candidates' log-likelihoods,
    the sample size and bootstrap 95 % intervals of each parameter."""

    law: str
    params: dict[str, float]
    n: int
    log_likelihood: dict[str, float] = field(default_factory=dict)  # law -> max ln L
    ci95: dict[str, tuple[float, float]] = field(default_factory=dict)

    def table(self) -> dict:
        """The outlet-BC table of this law: ``{law, <params>}``."""
        return {"law": self.law, **{k: float(v) for k, v in self.params.items()}}


def _speed_candidates(v: np.ndarray) -> dict[str, tuple[dict, float, int]]:
    n = v.size
    m, s = float(v.mean()), float(v.std())  # MLE of the normal
    ll_n = float(np.sum(stats.norm.logpdf(v, m, s)))
    lv = np.log(v)
    mu, sl = float(lv.mean()), float(lv.std())
    ll_l = float(np.sum(stats.lognorm.logpdf(v, sl, scale=math.exp(mu))))
    ln_mean = math.exp(mu + 0.5 * sl * sl)
    ln_std = ln_mean * math.sqrt(math.expm1(sl * sl))
    # the reported normal std is the unbiased one (ddof=1); the likelihood uses the MLE
    s1 = float(v.std(ddof=1)) if n > 1 else s
    return {
        "normal": ({"mean": m, "std": s1}, ll_n, 2),
        "lognormal": ({"mean": ln_mean, "std": ln_std}, ll_l, 2),
    }


def _polar_candidates(t: np.ndarray) -> dict[str, tuple[dict, float, int]]:
    sig = float(math.sqrt(np.mean(t * t)))  # half-normal MLE
    ll_f = float(np.sum(stats.halfnorm.logpdf(t, scale=sig)))
    tmax = float(t.max())
    # uniform in solid angle: p(theta) = sin(theta) / (1 - cos(max)), MLE max = largest sample
    with np.errstate(divide="ignore"):
        ll_u = float(np.sum(np.log(np.sin(t))) - t.size * math.log(1.0 - math.cos(tmax)))
    return {"folded_normal": ({"sigma": sig}, ll_f, 1), "uniform_cone": ({"max": tmax}, ll_u, 1)}


def _vm_kappa(rbar: float) -> float:
    """MLE of the von Mises concentration: root of I1(k)/I0(k) = rbar."""
    if rbar < 1e-12:
        return 0.0
    rbar = min(rbar, 1.0 - 1e-12)
    f = lambda k: special.i1e(k) / special.i0e(k) - rbar  # noqa: E731
    hi = 1.0
    while f(hi) < 0:
        hi *= 2.0
    return float(optimize.brentq(f, 0.0, hi, xtol=1e-12))


def _azimuth_candidates(p: np.ndarray) -> dict[str, tuple[dict, float, int]]:
    n = p.size
    c, s = np.cos(p).sum(), np.sin(p).sum()
    mu = float(math.atan2(s, c)) % (2 * math.pi)
    k = _vm_kappa(math.hypot(c, s) / n)
    ll_v = float(k * np.sum(np.cos(p - mu)) - n * (math.log(2 * math.pi * special.i0e(k)) + k))
    ll_u = -n * math.log(2 * math.pi)
    return {"uniform": ({}, ll_u, 0), "von_mises": ({"mean": mu, "kappa": k}, ll_v, 2)}


def _fit(samples: np.ndarray, candidates, rng, n_boot: int, force: str | None) -> LawFit:
    samples = np.asarray(samples, dtype=float)
    if samples.size < 3:
        raise ValueError(f"need at least 3 samples to fit a law, got {samples.size}")
    cand = candidates(samples)
    aic = {k: 2 * kk - 2 * ll for k, (_, ll, kk) in cand.items()}
    law = force or min(aic, key=aic.get)
    params = cand[law][0]
    ci: dict[str, tuple[float, float]] = {}
    if params and n_boot > 0:
        idx = rng.integers(0, samples.size, (n_boot, samples.size))
        boot = {k: np.empty(n_boot) for k in params}
        for b in range(n_boot):
            pb = candidates(samples[idx[b]])[law][0]
            for k in params:
                boot[k][b] = pb[k]
        for k in params:
            if k == "mean" and law == "von_mises":
                # circular parameter: interval of the deviation from the estimate
                dev = np.angle(np.exp(1j * (boot[k] - params[k])))
                lo, hi = np.percentile(dev, [2.5, 97.5])
                ci[k] = (float(params[k] + lo), float(params[k] + hi))
            else:
                lo, hi = np.percentile(boot[k], [2.5, 97.5])
                ci[k] = (float(lo), float(hi))
    return LawFit(law, {k: float(v) for k, v in params.items()}, int(samples.size),
                  {k: v[1] for k, v in cand.items()}, ci)


def fit_speed(v, rng=None, n_boot: int = 400, law: str | None = None) -> LawFit:
    """Fit the speed [m/s]: normal or log-normal, whichever has the larger likelihood (same
    number of parameters), unless ``law`` forces one."""
    rng = rng if rng is not None else np.random.default_rng(0)
    return _fit(np.asarray(v, float), _speed_candidates, rng, n_boot, law)


def fit_polar(theta, rng=None, n_boot: int = 400, law: str | None = None) -> LawFit:
    """Fit the polar angle [rad]: folded normal (half-normal) or uniform cone, by likelihood."""
    rng = rng if rng is not None else np.random.default_rng(1)
    return _fit(np.asarray(theta, float), _polar_candidates, rng, n_boot, law)


def fit_azimuth(phi, rng=None, n_boot: int = 400, law: str | None = None) -> LawFit:
    """Fit the azimuth [rad]: uniform (0 parameters) or von Mises (2), by the Akaike criterion."""
    rng = rng if rng is not None else np.random.default_rng(2)
    return _fit(np.asarray(phi, float), _azimuth_candidates, rng, n_boot, law)
