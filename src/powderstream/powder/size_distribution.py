# SPDX-License-Identifier: GPL-3.0-or-later
"""Particle size distribution: a sieve table or a truncated log-normal law (DESIGN section 3).

Two ways to give it (case ``[powder.size_distribution]``):

* ``kind = "table"``: sieve ``edges`` [m] (increasing) and one fraction per interval, summing to 1,
  as mass fractions (``basis = "mass"``, what a sieve analysis weighs) or number fractions
  (``basis = "number"``).
  **Within-bin law** (the same for both bases): inside each sieve interval [a, b] the *number*
  density is uniform in diameter. Then the number-mean d^k of bin i is
  <d^k>_i = (b^(k+1) - a^(k+1)) / ((k + 1)(b - a)), and a mass basis converts to the number basis
  by n_i = (w_i / <d^3>_i) / sum_j (w_j / <d^3>_j): the number fraction of a bin is proportional
  to its mass fraction divided by the mean particle mass in it (rho pi/6 <d^3>_i; rho cancels).
* ``kind = "lognormal"``: ``d10``, ``d50``, ``d90`` [m] of the law given by ``basis`` (laser
  diffraction reports the volume = mass basis), truncated to [``d_min``, ``d_max``]. The quantiles
  are those of the *truncated* law (what is measured on the powder used). Fit: ln d_q = mu +
  sigma Phi^-1(Phi(alpha) + q (Phi(beta) - Phi(alpha))), alpha, beta the standardised log bounds,
  least squares over the three quantiles in log space (scipy.optimize.least_squares, started from
  the untruncated solution mu = ln d50, sigma = ln(d90/d10) / (2 Phi^-1(0.9))). A warning is given
  if a fitted quantile misses its value by more than 3 % (the three numbers are then not a
  log-normal). A mass-basis log-normal (mu_m, sigma) is the number-basis log-normal (mu_m -
  3 sigma^2, sigma) on the same interval (Hatch-Choate: d^3 times a log-normal density is a
  log-normal density), truncation included.

Everything the sampler and the mass flow need is number-based: ``moment(k)`` = E[d^k] and
``number_mean_mass(rho)`` = rho pi/6 E[d^3] are exact (closed-form integrals, no sampling).
Truncated log-normal moments: E[d^k] = exp(k mu + k^2 sigma^2 / 2)
[Phi(beta - k sigma) - Phi(alpha - k sigma)] / [Phi(beta) - Phi(alpha)].
"""

from __future__ import annotations

import math
import warnings
from typing import Any

import numpy as np
from scipy import optimize, special

from ..errors import CaseError

__all__ = ["SizeDistribution"]

_Z90 = float(special.ndtri(0.9))
_QUANTILES = np.array([0.1, 0.5, 0.9])


def _bin_moment(a: np.ndarray, b: np.ndarray, k: float) -> np.ndarray:
    """Number-mean d^k over [a, b] with a number density uniform in d [m^k]."""
    return (b ** (k + 1) - a ** (k + 1)) / ((k + 1) * (b - a))


class SizeDistribution:
    """A particle size distribution (module docstring). Build with :meth:`table`,
    :meth:`lognormal` or :meth:`from_case`; ``density`` [kg/m^3] is optional (for masses)."""

    def __init__(self, kind: str, *, density: float | None = None, **params: Any):
        self.kind = kind
        self.density = None if density is None else float(density)
        if kind == "table":
            self._init_table(**params)
        elif kind == "lognormal":
            self._init_lognormal(**params)
        else:
            raise CaseError("powder.size_distribution.kind", kind, "must be 'table' or 'lognormal'")

    # ------------------------------------------------------------------ constructors
    @classmethod
    def table(cls, edges, fractions, basis: str = "mass", density: float | None = None):
        """Sieve table: ``edges`` [m] (n + 1,), ``fractions`` (n,) summing to 1 on ``basis``."""
        return cls("table", edges=edges, fractions=fractions, basis=basis, density=density)

    @classmethod
    def lognormal(cls, d10, d50, d90, d_min=None, d_max=None, basis="mass", density=None):
        """Log-normal by its d10/d50/d90 [m] on ``basis``, truncated to [d_min, d_max] [m]
        (None: no truncation on that side)."""
        return cls(
            "lognormal", d10=d10, d50=d50, d90=d90, d_min=d_min, d_max=d_max, basis=basis,
            density=density,
        )

    @classmethod
    def from_case(cls, case: Any) -> SizeDistribution:
        """From ``case.powder.size_distribution`` with the density of ``case.powder.material``."""
        sd = case.powder.size_distribution
        rho = case.powder.material.density
        if sd.kind == "table":
            return cls.table(sd.edges, sd.fractions, sd.basis, density=rho)
        return cls.lognormal(sd.d10, sd.d50, sd.d90, sd.d_min, sd.d_max, sd.basis, density=rho)

    def _init_table(self, edges, fractions, basis):
        key = "powder.size_distribution"
        e = np.asarray(edges, dtype=float)
        f = np.asarray(fractions, dtype=float)
        if basis not in ("mass", "number"):
            raise CaseError(f"{key}.basis", basis, "must be 'mass' or 'number'")
        if e.ndim != 1 or e.size < 2 or not np.all(np.isfinite(e)) or e[0] <= 0 or np.any(np.diff(e) <= 0):
            raise CaseError(f"{key}.edges", list(e), "sieve edges must be positive and strictly increasing")
        if f.shape != (e.size - 1,):
            raise CaseError(f"{key}.fractions", list(f), f"need {e.size - 1} fractions for {e.size} edges")
        if np.any(~np.isfinite(f)) or np.any(f < 0) or abs(math.fsum(f) - 1.0) > 1e-9:
            raise CaseError(f"{key}.fractions", list(f), "fractions must be >= 0 and sum to 1 (within 1e-9)")
        self.basis = basis
        self.edges = e
        m3 = _bin_moment(e[:-1], e[1:], 3.0)  # <d^3>_i [m^3]
        if basis == "mass":
            w = f / m3
            self.number_fractions = w / w.sum()
            self.mass_fractions = f.copy()
        else:
            self.number_fractions = f.copy()
            w = f * m3
            self.mass_fractions = w / w.sum()
        self._cum = np.concatenate([[0.0], np.cumsum(self.number_fractions)])
        self._cum[-1] = 1.0
        self.support = (float(e[0]), float(e[-1]))

    def _init_lognormal(self, d10, d50, d90, d_min, d_max, basis):
        key = "powder.size_distribution"
        if basis not in ("mass", "number"):
            raise CaseError(f"{key}.basis", basis, "must be 'mass' or 'number'")
        for name, v in (("d10", d10), ("d50", d50), ("d90", d90)):
            if not (math.isfinite(v) and v > 0):
                raise CaseError(f"{key}.{name}", v, "accepted range: value > 0 [m]")
        if not d10 < d50 < d90:
            raise CaseError(f"{key}.d50", d50, f"need d10 < d50 < d90 (got {d10}, {d50}, {d90} m)")
        lo = 0.0 if d_min is None else float(d_min)
        hi = math.inf if d_max is None else float(d_max)
        if not (0.0 <= lo < d10 and d90 < hi):
            raise CaseError(
                f"{key}.d_min", d_min, f"need d_min < d10 and d90 < d_max (got d_min = {d_min}, d_max = {d_max} m)"
            )
        self.basis = basis
        self.d10, self.d50, self.d90 = float(d10), float(d50), float(d90)
        self.support = (lo, hi)
        self._log_lo = -math.inf if lo == 0.0 else math.log(lo)
        self._log_hi = math.log(hi) if math.isfinite(hi) else math.inf
        target = np.log([d10, d50, d90])
        start = np.array([math.log(d50), (target[2] - target[0]) / (2.0 * _Z90)])

        def residual(p):
            return np.log(self._trunc_quantile(_QUANTILES, p[0], p[1])) - target

        if lo == 0.0 and not math.isfinite(hi):
            mu, sigma = start
        else:
            sol = optimize.least_squares(
                residual, start, bounds=([-np.inf, 1e-6], [np.inf, np.inf]), xtol=1e-15, ftol=1e-15, gtol=1e-15
            )
            mu, sigma = sol.x
        miss = np.abs(np.expm1(residual([mu, sigma])))
        self.fit_residual = float(miss.max())  # largest relative quantile error of the fit [-]
        if self.fit_residual > 0.03:
            warnings.warn(
                f"{key}: d10/d50/d90 = {d10:.4g}/{d50:.4g}/{d90:.4g} m are not log-normal within 3 %: "
                f"the least-squares fit misses a quantile by {100 * self.fit_residual:.2g} %",
                stacklevel=3,
            )
        #: parameters of the law on ``basis`` (of ln d) [-]
        self.mu_basis, self.sigma = float(mu), float(sigma)
        #: number-basis log mean (Hatch-Choate shift for a mass basis)
        self.mu = self.mu_basis - (3.0 * self.sigma**2 if basis == "mass" else 0.0)

    def _trunc_quantile(self, q, mu, sigma):
        a = special.ndtr((self._log_lo - mu) / sigma)
        b = special.ndtr((self._log_hi - mu) / sigma)
        return np.exp(mu + sigma * special.ndtri(a + np.asarray(q) * (b - a)))

    # ------------------------------------------------------------------ laws
    def moment(self, k: float) -> float:
        """Number-based E[d^k] [m^k], exact."""
        if self.kind == "table":
            e = self.edges
            return float(np.dot(self.number_fractions, _bin_moment(e[:-1], e[1:], float(k))))
        mu, s = self.mu, self.sigma
        a, b = (self._log_lo - mu) / s, (self._log_hi - mu) / s
        z = special.ndtr(b) - special.ndtr(a)
        return float(math.exp(k * mu + 0.5 * (k * s) ** 2) * (special.ndtr(b - k * s) - special.ndtr(a - k * s)) / z)

    def number_mean_mass(self, density: float | None = None) -> float:
        """Mean particle mass rho pi/6 E[d^3] [kg] (number mean), exact."""
        rho = self.density if density is None else float(density)
        if rho is None:
            raise ValueError("number_mean_mass needs a density (argument or SizeDistribution(density=...))")
        return rho * math.pi / 6.0 * self.moment(3.0)

    def quantile(self, u: np.ndarray) -> np.ndarray:
        """Number-basis inverse CDF: the diameter [m] below which a fraction ``u`` of the particles
        (by number) lies. Used by :meth:`sample_diameters` (one uniform per diameter)."""
        u = np.asarray(u, dtype=float)
        if self.kind == "table":
            i = np.clip(np.searchsorted(self._cum, u, side="right") - 1, 0, self.edges.size - 2)
            nf = self.number_fractions[i]
            t = np.where(nf > 0, (u - self._cum[i]) / np.where(nf > 0, nf, 1.0), 0.0)
            a, b = self.edges[i], self.edges[i + 1]
            return np.clip(a + np.clip(t, 0.0, 1.0) * (b - a), self.support[0], self.support[1])
        return self._trunc_quantile(u, self.mu, self.sigma)

    def cdf(self, d: np.ndarray, basis: str = "number") -> np.ndarray:
        """CDF of the diameter [m] on ``basis`` ("number" or "mass")."""
        d = np.asarray(d, dtype=float)
        if self.kind == "table":
            e = self.edges
            k = 1.0 if basis == "number" else 4.0  # within a bin, mass CDF ~ d^4 - a^4
            w = self.number_fractions if basis == "number" else self.mass_fractions
            a, b = e[:-1], e[1:]
            dd = np.clip(d[..., None], a, b)
            part = (dd**k - a**k) / (b**k - a**k)
            return np.clip((part * w).sum(axis=-1), 0.0, 1.0)
        mu = self.mu if basis == "number" else self.mu + 3.0 * self.sigma**2
        s = self.sigma
        a = special.ndtr((self._log_lo - mu) / s)
        b = special.ndtr((self._log_hi - mu) / s)
        with np.errstate(divide="ignore"):
            x = special.ndtr((np.log(np.maximum(d, 0.0)) - mu) / s)
        return np.clip((x - a) / (b - a), 0.0, 1.0)

    def sample_diameters(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """n diameters [m] drawn from the number-based law (inverse CDF of one uniform each)."""
        return self.quantile(rng.random(n))

    def __repr__(self) -> str:
        lo, hi = self.support
        if self.kind == "table":
            head = f"SizeDistribution (sieve table, {self.basis} basis, {self.edges.size - 1} bins, uniform number density within a bin)"
            rows = [
                f"{a * 1e6:g}-{b * 1e6:g} um: mass {m:.4g}, number {n:.4g}"
                for a, b, m, n in zip(self.edges[:-1], self.edges[1:], self.mass_fractions, self.number_fractions)
            ]
        else:
            head = f"SizeDistribution (log-normal, {self.basis} basis, truncated to {lo * 1e6:g}-{hi * 1e6:g} um)"
            rows = [
                f"d10/d50/d90 = {self.d10 * 1e6:.4g}/{self.d50 * 1e6:.4g}/{self.d90 * 1e6:.4g} um "
                f"(fit error {100 * self.fit_residual:.2g} %)",
                f"ln d: mu = {self.mu_basis:.5g} ({self.basis}), {self.mu:.5g} (number), sigma = {self.sigma:.4g}",
            ]
        rows.append(f"number-mean diameter {self.moment(1) * 1e6:.4g} um, (E[d^3])^(1/3) = {self.moment(3) ** (1 / 3) * 1e6:.4g} um")
        if self.density is not None:
            rows.append(f"number-mean particle mass {self.number_mean_mass():.4g} kg")
        return head + "\n" + "\n".join(f"{'└──' if i == len(rows) - 1 else '├──'} {r}" for i, r in enumerate(rows))
