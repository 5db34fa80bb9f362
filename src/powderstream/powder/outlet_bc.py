# SPDX-License-Identifier: GPL-3.0-or-later
"""Outlet boundary condition of the powder, per size fraction (DESIGN section 3; the paper's
"Powder Boundary Conditions": speed and trajectory-angle distributions per sieve fraction).

For the particles of a size fraction (d_min <= d < d_max; the top fraction also holds d = d_max):

* **speed** |v| [m/s]: ``normal`` with the parent-normal ``mean`` and ``std``, truncated to
  speed > 0 (truncated-normal inverse CDF; for mean/std > 4 the truncation changes the mean by
  < 1e-4 relative) or ``lognormal`` whose own mean and standard deviation are ``mean`` and
  ``std`` (sigma_l^2 = ln(1 + std^2/mean^2), mu_l = ln(mean) - sigma_l^2/2). std = 0: exactly
  ``mean``.
* **polar angle** theta [rad] between the velocity and the local outlet axis: ``folded_normal``
  |N(0, sigma)| truncated to theta < pi/2 (every particle leaves the nozzle), CDF
  (2 Phi(theta/sigma) - 1) / (2 Phi(pi/(2 sigma)) - 1); or ``uniform_cone``: directions uniform
  over the solid angle of the cone of half angle ``max``, i.e. cos(theta) uniform in
  [cos(max), 1], CDF (1 - cos theta) / (1 - cos max).
* **azimuth** psi [rad] about the outlet axis, measured from the outlet's outward radial direction
  e_r toward e_t = axis x e_r (:mod:`powderstream.nozzle.outlets`; for the jet on +x, psi = 0 points
  away from the nozzle axis and psi = pi/2 along +y): ``uniform`` on [0, 2 pi) or ``von_mises``
  with ``mean`` [rad] and concentration ``kappa`` [-].

The velocity is then |v| (cos theta a + sin theta (cos psi e_r + sin psi e_t)).

File format (``OutletBC.load`` / ``dump``; the case's ``powder.outlet_bc = "file.toml"`` and the
``powderstream bc`` pipeline write the same): a TOML file holding an array of tables ``fractions``,
exactly the schema of the inline case table ``[[powder.outlet_bc.fractions]]`` (validated by
:class:`powderstream.case.model.OutletBCSpec`). Values are SI numbers or quantity strings. The
fractions must be contiguous and not overlap; their union must cover the size distribution's
support when used by the injector. Unknown keys are errors. Example::

    # outlet BC of 316L 45-106 um, measured 2026-12-01 (comments are free)
    [[fractions]]
    d_min = "45 um"
    d_max = "63 um"
    speed = { law = "normal", mean = "8.1 m/s", std = "0.9 m/s" }
    polar_angle = { law = "folded_normal", sigma = "1.6 deg" }
    azimuth = { law = "uniform" }

    [[fractions]]
    d_min = "63 um"
    d_max = "106 um"
    speed = { law = "lognormal", mean = 7.0, std = 0.8 }
    polar_angle = { law = "uniform_cone", max = "3 deg" }
    azimuth = { law = "von_mises", mean = "0 deg", kappa = 2.0 }
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy import special, stats

from ..errors import CaseError

_END_TOL = 1e-9  # relative tolerance at the outer ends of the fractions [-]

__all__ = ["SpeedLaw", "PolarAngleLaw", "AzimuthLaw", "FractionBC", "OutletBC"]


@dataclass(frozen=True)
class SpeedLaw:
    """Speed distribution [m/s] (module docstring)."""

    law: str = "normal"
    mean: float = 8.0
    std: float = 0.8

    def __post_init__(self):
        if self.law not in ("normal", "lognormal"):
            raise CaseError("speed.law", self.law, "must be 'normal' or 'lognormal'")
        if not (math.isfinite(self.mean) and self.mean > 0):
            raise CaseError("speed.mean", self.mean, "accepted range: value > 0 [m/s]")
        if not (math.isfinite(self.std) and self.std >= 0):
            raise CaseError("speed.std", self.std, "accepted range: value >= 0 [m/s]")

    def _lognormal(self) -> tuple[float, float]:
        s2 = math.log1p((self.std / self.mean) ** 2)
        return math.log(self.mean) - 0.5 * s2, math.sqrt(s2)

    def ppf(self, u: np.ndarray) -> np.ndarray:
        """Inverse CDF [m/s] of uniforms u in [0, 1)."""
        u = np.asarray(u, dtype=float)
        if self.std == 0.0:
            return np.full(u.shape, self.mean)
        if self.law == "normal":
            p0 = special.ndtr(-self.mean / self.std)  # mass below 0, removed by the truncation
            v = self.mean + self.std * special.ndtri(p0 + u * (1.0 - p0))
            return np.maximum(v, np.nextafter(0.0, 1.0))
        mu, s = self._lognormal()
        return np.exp(mu + s * special.ndtri(u))

    def cdf(self, v: np.ndarray) -> np.ndarray:
        v = np.asarray(v, dtype=float)
        if self.std == 0.0:
            return (v >= self.mean).astype(float)
        if self.law == "normal":
            p0 = special.ndtr(-self.mean / self.std)
            return np.clip((special.ndtr((v - self.mean) / self.std) - p0) / (1.0 - p0), 0.0, 1.0)
        mu, s = self._lognormal()
        with np.errstate(divide="ignore"):
            return special.ndtr((np.log(np.maximum(v, 0.0)) - mu) / s)

    def to_dict(self) -> dict[str, Any]:
        return {"law": self.law, "mean": self.mean, "std": self.std}


@dataclass(frozen=True)
class PolarAngleLaw:
    """Polar angle [rad] of the velocity to the outlet axis (module docstring)."""

    law: str = "folded_normal"
    sigma: float | None = math.radians(1.5)
    max: float | None = None

    def __post_init__(self):
        if self.law == "folded_normal":
            if self.sigma is None or not (0 < self.sigma < math.pi / 2):
                raise CaseError("polar_angle.sigma", self.sigma, "accepted range: 0 < value < pi/2 [rad]")
        elif self.law == "uniform_cone":
            if self.max is None or not (0 < self.max < math.pi / 2):
                raise CaseError("polar_angle.max", self.max, "accepted range: 0 < value < pi/2 [rad]")
        else:
            raise CaseError("polar_angle.law", self.law, "must be 'folded_normal' or 'uniform_cone'")

    def ppf(self, u: np.ndarray) -> np.ndarray:
        u = np.asarray(u, dtype=float)
        if self.law == "folded_normal":
            top = special.ndtr(0.5 * math.pi / self.sigma)  # truncation at pi/2
            return self.sigma * special.ndtri(0.5 + u * (top - 0.5))
        return np.arccos(1.0 - u * (1.0 - math.cos(self.max)))

    def cdf(self, theta: np.ndarray) -> np.ndarray:
        t = np.clip(np.asarray(theta, dtype=float), 0.0, None)
        if self.law == "folded_normal":
            top = special.ndtr(0.5 * math.pi / self.sigma)
            return np.clip((2.0 * special.ndtr(t / self.sigma) - 1.0) / (2.0 * top - 1.0), 0.0, 1.0)
        return np.clip((1.0 - np.cos(t)) / (1.0 - math.cos(self.max)), 0.0, 1.0)

    def to_dict(self) -> dict[str, Any]:
        if self.law == "folded_normal":
            return {"law": self.law, "sigma": self.sigma}
        return {"law": self.law, "max": self.max}


@dataclass(frozen=True)
class AzimuthLaw:
    """Azimuth [rad] of the velocity about the outlet axis, from e_r toward e_t."""

    law: str = "uniform"
    mean: float | None = None
    kappa: float | None = None

    def __post_init__(self):
        if self.law == "von_mises":
            if self.mean is None or not math.isfinite(self.mean):
                raise CaseError("azimuth.mean", self.mean, "von_mises needs a finite mean [rad]")
            if self.kappa is None or not (math.isfinite(self.kappa) and self.kappa >= 0):
                raise CaseError("azimuth.kappa", self.kappa, "accepted range: value >= 0")
        elif self.law != "uniform":
            raise CaseError("azimuth.law", self.law, "must be 'uniform' or 'von_mises'")

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """n azimuths [rad] (uniform: 2 pi U; von Mises: numpy's sampler, result in [-pi, pi])."""
        if self.law == "uniform":
            return 2.0 * math.pi * rng.random(n)
        return rng.vonmises(self.mean, self.kappa, n)

    def cdf(self, psi: np.ndarray) -> np.ndarray:
        """CDF of psi wrapped to [0, 2 pi) (uniform) or to [mean - pi, mean + pi) (von Mises)."""
        psi = np.asarray(psi, dtype=float)
        if self.law == "uniform":
            return np.mod(psi, 2.0 * math.pi) / (2.0 * math.pi)
        x = np.mod(psi - self.mean + math.pi, 2.0 * math.pi) - math.pi
        return stats.vonmises.cdf(x, self.kappa)

    def to_dict(self) -> dict[str, Any]:
        if self.law == "uniform":
            return {"law": "uniform"}
        return {"law": self.law, "mean": self.mean, "kappa": self.kappa}


@dataclass(frozen=True)
class FractionBC:
    """The outlet BC of the particles with d_min <= d < d_max [m]."""

    d_min: float
    d_max: float
    speed: SpeedLaw = SpeedLaw()
    polar_angle: PolarAngleLaw = PolarAngleLaw()
    azimuth: AzimuthLaw = AzimuthLaw()

    def __post_init__(self):
        if not (math.isfinite(self.d_min) and math.isfinite(self.d_max) and 0 <= self.d_min < self.d_max):
            raise CaseError("fractions.d_max", self.d_max, f"need 0 <= d_min < d_max (d_min = {self.d_min} m)")

    def sample(self, rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(speed [m/s], polar angle [rad], azimuth [rad]) for n particles of this fraction.
        Draw order (fixed, for reproducibility): n uniforms for the speed, n for the polar angle,
        then the azimuths."""
        u = rng.random((2, n))
        return self.speed.ppf(u[0]), self.polar_angle.ppf(u[1]), self.azimuth.sample(rng, n)

    def to_dict(self) -> dict[str, Any]:
        return {
            "d_min": self.d_min,
            "d_max": self.d_max,
            "speed": self.speed.to_dict(),
            "polar_angle": self.polar_angle.to_dict(),
            "azimuth": self.azimuth.to_dict(),
        }


def _get(obj: Any, name: str) -> Any:
    return obj[name] if isinstance(obj, dict) else getattr(obj, name)


class OutletBC:
    """The outlet boundary condition: one :class:`FractionBC` per size fraction, sorted by size."""

    def __init__(self, fractions: list[FractionBC], source: str | None = None):
        if not fractions:
            raise CaseError("powder.outlet_bc.fractions", [], "need at least one size fraction")
        fr = sorted(fractions, key=lambda f: f.d_min)
        for i, (a, b) in enumerate(zip(fr, fr[1:])):
            if not math.isclose(a.d_max, b.d_min, rel_tol=1e-9):
                raise CaseError(
                    f"powder.outlet_bc.fractions[{i + 1}].d_min", b.d_min,
                    f"fractions must be contiguous without overlap: previous d_max = {a.d_max} m",
                )
        self.fractions = fr
        self.source = source
        self._lower = np.array([f.d_min for f in fr])
        self._upper = fr[-1].d_max

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_spec(cls, spec: Any, source: str | None = None) -> OutletBC:
        """From a validated case spec (``case.powder.outlet_bc``) or a plain dict of the file
        schema (``{"fractions": [{d_min, d_max, speed: {...}, polar_angle: {...}, azimuth: {...}}]}``,
        SI numbers)."""
        out = []
        for f in _get(spec, "fractions"):
            sp, po, az = _get(f, "speed"), _get(f, "polar_angle"), _get(f, "azimuth")

            def opt(o, k):
                try:
                    v = _get(o, k)
                except (KeyError, AttributeError):
                    return None
                return None if v is None else float(v)

            out.append(
                FractionBC(
                    d_min=float(_get(f, "d_min")),
                    d_max=float(_get(f, "d_max")),
                    speed=SpeedLaw(_get(sp, "law"), float(_get(sp, "mean")), float(_get(sp, "std"))),
                    polar_angle=PolarAngleLaw(_get(po, "law"), opt(po, "sigma"), opt(po, "max")),
                    azimuth=AzimuthLaw(_get(az, "law"), opt(az, "mean"), opt(az, "kappa")),
                )
            )
        if source is None and not isinstance(spec, dict):
            source = getattr(spec, "source", None)
        return cls(out, source=source)

    @classmethod
    def from_case(cls, case: Any) -> OutletBC:
        """From ``case.powder.outlet_bc`` (inline or read from its file by the case loader)."""
        return cls.from_spec(case.powder.outlet_bc)

    @classmethod
    def load(cls, path: str | Path) -> OutletBC:
        """Read a BC file (module docstring); errors are :class:`CaseError` naming the file,
        the key and the rule (validation by the case model, one schema for both)."""
        from ..case.model import load_outlet_bc

        spec = load_outlet_bc(Path(path))
        return cls.from_spec(spec, source=str(path))

    def to_dict(self) -> dict[str, Any]:
        """The file schema with SI numbers."""
        return {"fractions": [f.to_dict() for f in self.fractions]}

    def dump(self, path: str | Path, header: str | None = None) -> None:
        """Write the BC file (module docstring): lengths in um, speeds in m/s, angles in deg,
        each written so that it reads back to exactly the same double; ``header`` is written as
        comment lines at the top."""
        import tomli_w

        from ..case.units import format_quantity

        def q(v, si, disp):
            return format_quantity(v, si, disp)

        def law(d: dict[str, Any], kind: str) -> dict[str, Any]:
            out = {}
            for k, v in d.items():
                if k == "law" or v is None:
                    out[k] = v
                elif kind == "speed":
                    out[k] = q(v, "m/s", None)
                elif k == "kappa":
                    out[k] = v
                else:
                    out[k] = q(v, "rad", "deg")
            return out

        rows = []
        for f in self.fractions:
            d = f.to_dict()
            rows.append(
                {
                    "d_min": q(d["d_min"], "m", "um"),
                    "d_max": q(d["d_max"], "m", "um"),
                    "speed": law(d["speed"], "speed"),
                    "polar_angle": law(d["polar_angle"], "angle"),
                    "azimuth": law(d["azimuth"], "angle"),
                }
            )
        text = tomli_w.dumps({"fractions": rows})
        if header:
            text = "".join(f"# {line}\n" for line in header.splitlines()) + "\n" + text
        Path(path).write_text(text)

    # ------------------------------------------------------------------ use
    def fraction_of(self, diameters: np.ndarray) -> np.ndarray:
        """Index (n,) int of the fraction of each diameter [m] (d_min <= d < d_max; the top
        fraction also holds d = its d_max); -1 for a diameter outside every fraction."""
        d = np.asarray(diameters, dtype=float)
        i = np.searchsorted(self._lower, d, side="right") - 1
        # The outer ends accept a relative round-off of 1e-9 (edges written in different units).
        i = np.where((i < 0) & (d >= self._lower[0] * (1 - _END_TOL)), 0, i)
        out = np.where((i >= 0) & (d <= self._upper * (1 + _END_TOL)), i, -1)
        return out.astype(np.int64)

    def covers(self, lo: float, hi: float) -> bool:
        """Whether every diameter in [lo, hi] [m] belongs to a fraction (ends to 1e-9 relative)."""
        return self._lower[0] * (1 - _END_TOL) <= lo and hi <= self._upper * (1 + _END_TOL)

    def __len__(self) -> int:
        return len(self.fractions)

    def __repr__(self) -> str:
        rows = []
        for f in self.fractions:
            s = f.speed
            p = f.polar_angle
            pa = (
                f"|N(0, {math.degrees(p.sigma):.3g} deg)|" if p.law == "folded_normal"
                else f"cone {math.degrees(p.max):.3g} deg"
            )
            az = "uniform" if f.azimuth.law == "uniform" else (
                f"von Mises({math.degrees(f.azimuth.mean):.3g} deg, {f.azimuth.kappa:.3g})"
            )
            rows.append(
                f"{f.d_min * 1e6:g}-{f.d_max * 1e6:g} um: speed {s.law} {s.mean:.4g} +- {s.std:.3g} m/s, "
                f"polar {pa}, azimuth {az}"
            )
        src = f" from {self.source}" if self.source else ""
        return f"OutletBC ({len(self.fractions)} size fractions{src})\n" + "\n".join(
            f"{'└──' if i == len(rows) - 1 else '├──'} {r}" for i, r in enumerate(rows)
        )
