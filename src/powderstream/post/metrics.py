# SPDX-License-Identifier: GPL-3.0-or-later
"""Per-plane stream metrics from plane crossings (DESIGN section 7).

Estimators (each crossing i of a plane during the recorded window of duration T [s], particle
mass m_i = rho pi d_i^3 / 6 [kg]):

- mass flux through a bin of area A: sum_i m_i / (A T) [kg/(m^2 s)];
- time-averaged mass concentration in the bin: sum_i m_i / (|vz_i| A T) [kg/m^3]. A particle
  crossing a slab of thickness dz with normal speed |vz| spends dz/|vz| in it, so its time-averaged
  contribution to the slab's mass density is m/(|vz| A T) (flux = concentration x normal
  velocity, summed particle by particle);
- the beam-diameter definitions of ISO 11146-1 (second moments, "D4sigma") applied to a weight
  distribution in the plane: by default the concentration weights m_i/|vz_i| (what a camera or a
  laser beam sees, as in the Gaussian stream models of Liu et al. 2019 Addit. Manuf. 30:100848),
  or the mass-flux weights m_i (what a substrate collects) with ``weighting="mass_flux"``. For a
  stream whose vz does not vary across the section the two coincide.

For an axisymmetric Gaussian C(r) = C0 exp(-2 r^2 / w^2) (per-axis standard deviation
sigma = w/2): D4sigma = 4 sigma = 2 w (the 1/e^2 diameter), FWHM = w sqrt(2 ln 2), and the
fraction of the mass within r is 1 - exp(-2 r^2 / w^2).

Only crossings in +z (toward the workpiece) are used unless ``direction=0`` (both ways): a
particle rebounding from the substrate would otherwise be counted twice.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Iterable, Sequence

import numpy as np
from scipy.optimize import curve_fit

from powderstream.errors import PowderstreamError
from powderstream.outputs.planes import PlaneCrossings

__all__ = [
    "PlaneStats",
    "plane_stats",
    "all_plane_stats",
    "plane_maps",
    "radial_gaussian_fit",
    "catchment_efficiency",
    "velocity_stats",
    "collision_fraction",
    "MetricsError",
    "sort_by_plane_time",
]

WEIGHTINGS = ("concentration", "mass_flux")
#: minimum number of crossings on a plane for moments and fits (fewer gives NaN)
MIN_CROSSINGS = 30


class MetricsError(PowderstreamError):
    """An argument of a metric that breaks a rule (window, weighting, grid, radii)."""


def _duration(t_window: tuple[float, float]) -> float:
    t0, t1 = float(t_window[0]), float(t_window[1])
    if not (np.isfinite(t0) and np.isfinite(t1) and t1 > t0):
        raise MetricsError(f"t_window = {t_window!r}: need finite t_start < t_end [s]")
    return t1 - t0


def _direction_mask(pc: PlaneCrossings, direction: int) -> np.ndarray:
    if direction == 1:
        return pc.vz > 0
    if direction == -1:
        return pc.vz < 0
    if direction == 0:
        return pc.vz != 0
    raise MetricsError(f"direction = {direction!r}: accepted +1 (toward the workpiece), -1, 0 (both)")


def _window(pc: PlaneCrossings, t_window, direction: int) -> PlaneCrossings:
    """Crossings inside [t0, t1) going the chosen way (no copy when all rows qualify)."""
    _duration(t_window)
    mask = (pc.time >= float(t_window[0])) & (pc.time < float(t_window[1])) & _direction_mask(pc, direction)
    return pc if mask.all() else pc.take(mask)


def _weights(pc: PlaneCrossings, density: float, duration: float, weighting: str) -> np.ndarray:
    """Per-crossing weight: m/|vz| / T [kg/m] (concentration) or m / T [kg/s] (mass flux)."""
    m = pc.mass(density)
    if weighting == "concentration":
        return m / (np.abs(pc.vz) * duration)
    if weighting == "mass_flux":
        return m / duration
    raise MetricsError(f"weighting = {weighting!r}: accepted {WEIGHTINGS}")


# ---------------------------------------------------------------------------- Gaussian fit
def _annulus_mean_gaussian(r2_lo: np.ndarray, r2_hi: np.ndarray, c0: float, w: float) -> np.ndarray:
    """Mean of C0 exp(-2 r^2/w^2) over the annulus r_lo <= r < r_hi (exact integral):
    (1/(pi (r_hi^2 - r_lo^2))) int 2 pi r C dr = C0 w^2 (e^{-2 r_lo^2/w^2} - e^{-2 r_hi^2/w^2}) / (2 (r_hi^2 - r_lo^2))."""
    a = 2.0 / (w * w)
    return c0 * (np.exp(-a * r2_lo) - np.exp(-a * r2_hi)) / (a * (r2_hi - r2_lo))


def radial_gaussian_fit(r: np.ndarray, weight: np.ndarray, r_max: float, n_bins: int = 30) -> dict:
    """Fit C0 exp(-2 r^2 / w^2) to the radial profile of weights around the centre.

    The profile is the weight per unit area in ``n_bins`` equal-area annuli out to ``r_max`` [m]
    (equal areas keep the counts per bin comparable); each bin value is fitted with the exact
    annulus mean of the Gaussian, so the bin width causes no bias. The standard error of a bin is
    that of a compound-Poisson sum, sqrt(sum w_i^2) / A, floored by one mean weight so that empty
    bins count. Weighted least squares (scipy ``curve_fit``, absolute sigma) gives C0 and w with
    their standard errors.

    The FWHM is measured from the same profile without the Gaussian assumption: the outermost
    crossing of half the fitted peak, located by a weighted straight-line fit of ln C against r^2
    over the four bins around it (exact for a Gaussian), with its error propagated from that
    fit and the peak.

    A hollow profile (mean of the 3 central bins below half the maximum bin: jets not merged) is
    not fitted, and a fit with w > r_max (the 1/e^2 radius outside the fitted range) is
    rejected: NaN. Returns a dict of SI floats: ``c0``, ``c0_err`` [weight/m^2], ``w``, ``w_err`` [m],
    ``fwhm``, ``fwhm_err`` [m], ``chi2_reduced`` [-], and the profile arrays.
    """
    nan = dict(c0=math.nan, c0_err=math.nan, w=math.nan, w_err=math.nan, fwhm=math.nan,
               fwhm_err=math.nan, chi2_reduced=math.nan)
    if r.size < MIN_CROSSINGS or not (r_max > 0):
        return nan
    n_bins = int(n_bins)
    edges2 = r_max**2 * np.arange(n_bins + 1) / n_bins  # equal-area annuli: r^2 equally spaced
    r2 = r * r
    idx = np.minimum((r2 / edges2[-1] * n_bins).astype(np.int64), n_bins)  # n_bins = outside
    inside = idx < n_bins
    area = np.pi * np.diff(edges2)
    sw = np.bincount(idx[inside], weights=weight[inside], minlength=n_bins)
    sw2 = np.bincount(idx[inside], weights=weight[inside] ** 2, minlength=n_bins)
    wbar = float(np.mean(weight))
    prof = sw / area
    err = np.sqrt(sw2 + wbar * wbar) / area
    lo, hi = edges2[:-1], edges2[1:]
    out = dict(nan)
    out.update(r2_edges=edges2, profile=prof, profile_err=err)
    c_start = max(float(prof[:3].mean()), wbar / area[0])
    # Gaussian start values: <r^2> = w^2 / 2 for C0 exp(-2 r^2/w^2)
    w_start = math.sqrt(max(2.0 * float(np.sum(weight * r2) / np.sum(weight)), 1e-30))
    # A hollow profile (separate jets before they merge: the centre below half the profile's
    # maximum) has no centred Gaussian to fit.
    if prof[:3].mean() < 0.5 * prof.max():
        return out
    # Pass 1 weights the bins by their observed variance; passes 2-3 by the variance the fitted
    # model predicts (compound Poisson: lambda E[w^2] with lambda E[w] = model x area), which
    # removes the low bias that data-derived weights give (Neyman's chi^2; Baker & Cousins 1984,
    # Nucl. Instrum. Meth. 221:437).
    w2_over_w = float(np.sum(weight**2) / np.sum(weight))
    sigma = err
    p0 = (c_start, w_start)
    for _pass in range(3):
        try:
            popt, pcov = curve_fit(
                lambda _x, c0, w: _annulus_mean_gaussian(lo, hi, c0, abs(w)),
                np.zeros(n_bins), prof, p0=p0, sigma=sigma, absolute_sigma=True, maxfev=2000,
            )
        except (RuntimeError, ValueError):
            return out
        c0, w = float(popt[0]), abs(float(popt[1]))
        # A fit whose 1/e^2 radius lies beyond the fitted range (a hollow or flat profile, e.g.
        # separate jets near the nozzle) measures nothing: NaN (for a Gaussian, w = r_max / 1.5).
        if not (np.all(np.isfinite(pcov)) and c0 > 0 and 0 < w <= r_max):
            return out
        p0 = (c0, w)
        model = _annulus_mean_gaussian(lo, hi, c0, w)
        sigma = np.sqrt(model * area * w2_over_w + wbar * wbar) / area
    err = sigma
    out.update(profile_err=err)
    resid = (prof - _annulus_mean_gaussian(lo, hi, c0, w)) / err
    out.update(c0=c0, c0_err=float(math.sqrt(pcov[0, 0])), w=w, w_err=float(math.sqrt(pcov[1, 1])),
               chi2_reduced=float(np.sum(resid**2) / max(n_bins - 2, 1)))
    # FWHM: around the outermost bin at or above half the fitted peak (a) and the next (b), a
    # weighted straight-line fit of ln C against r^2 over the bins a-1..b+1 (exact for a
    # Gaussian, and robust to one noisy bin); r_half^2 where the line meets ln(C0/2).
    half = 0.5 * c0
    above = np.nonzero(prof >= half)[0]
    if above.size and above[-1] + 1 < n_bins:
        a = int(above[-1])
        ks = np.arange(max(a - 1, 0), min(a + 3, n_bins))
        ks = ks[prof[ks] > 0]
        s_c = 0.5 * (lo + hi)  # r^2 at which a profile linear in r^2 takes its annulus mean
        if ks.size >= 2:
            yv = np.log(prof[ks])
            wv = (prof[ks] / err[ks]) ** 2  # 1 / Var(ln C)
            X = np.stack([np.ones(ks.size), s_c[ks]], 1)
            cov_ab = np.linalg.inv(X.T @ (wv[:, None] * X))
            alpha, beta = cov_ab @ (X.T @ (wv * yv))
            if beta < 0:
                lh = math.log(half)
                s_h = (lh - alpha) / beta
                # d s_h / d(alpha, beta, ln h), linear propagation
                jac = np.array([-1.0 / beta, -(lh - alpha) / beta**2])
                var_s = float(jac @ cov_ab @ jac) + (out["c0_err"] / c0 / beta) ** 2
                if s_h > 0:
                    r_h = math.sqrt(s_h)
                    out.update(fwhm=2.0 * r_h, fwhm_err=math.sqrt(var_s) / r_h)  # d(2 sqrt s) = ds / sqrt s
    return out


# ---------------------------------------------------------------------------- plane statistics
@dataclasses.dataclass(frozen=True)
class PlaneStats:
    """Metrics of one plane (SI units; see :data:`PlaneStats.UNITS`). ``*_err``: 1-sigma
    sampling standard errors (delta method for moments, least-squares covariance for the fit)."""

    z: float
    n_crossings: int
    mass: float
    mass_flow: float
    centroid_x: float
    centroid_y: float
    d4sigma: float
    d4sigma_err: float
    d4sigma_x: float
    d4sigma_y: float
    d_1e2: float
    d_1e2_err: float
    fwhm: float
    fwhm_err: float
    peak_concentration: float
    peak_concentration_err: float
    fit_chi2_reduced: float
    weighting: str

    UNITS = {
        "z": "m", "n_crossings": "1", "mass": "kg", "mass_flow": "kg/s", "centroid_x": "m", "centroid_y": "m",
        "d4sigma": "m", "d4sigma_err": "m", "d4sigma_x": "m", "d4sigma_y": "m", "d_1e2": "m", "d_1e2_err": "m",
        "fwhm": "m", "fwhm_err": "m", "peak_concentration": "kg/m^3", "peak_concentration_err": "kg/m^3",
        "fit_chi2_reduced": "1", "weighting": "",
    }


def _moments(x: np.ndarray, y: np.ndarray, w: np.ndarray) -> dict:
    """Weighted centroid and second central moments (ISO 11146-1 section 3) with the delta-method
    standard error of D4sigma = 2 sqrt(2) sqrt(sigma_x^2 + sigma_y^2)."""
    W = float(np.sum(w))
    cx = float(np.sum(w * x) / W)
    cy = float(np.sum(w * y) / W)
    dx, dy = x - cx, y - cy
    sxx = float(np.sum(w * dx * dx) / W)
    syy = float(np.sum(w * dy * dy) / W)
    s = sxx + syy
    # Var(S_hat) ~ sum w_i^2 (r_i^2 - S)^2 / W^2 (ratio estimator, centroid noise neglected: O(1/N))
    var_s = float(np.sum(w * w * (dx * dx + dy * dy - s) ** 2) / (W * W))
    d = 2.0 * math.sqrt(2.0) * math.sqrt(s)
    d_err = d / 2.0 * math.sqrt(var_s) / s if s > 0 else math.nan
    return dict(cx=cx, cy=cy, sxx=sxx, syy=syy, d4=d, d4_err=d_err, r=np.sqrt(dx * dx + dy * dy))


def plane_stats(
    crossings: PlaneCrossings,
    plane: int,
    density: float,
    t_window: tuple[float, float],
    *,
    weighting: str = "concentration",
    direction: int = 1,
    n_radial_bins: int = 30,
    fit: bool = True,
) -> PlaneStats:
    """Metrics of plane index ``plane`` over the time window [t0, t1) [s].

    ``density`` is the particle material density [kg/m^3]. The Gaussian fit uses the
    concentration profile around the centroid out to r_max = 0.75 D4sigma (3 sigma for a
    Gaussian), in ``n_radial_bins`` equal-area annuli (see :func:`radial_gaussian_fit`); its C0
    is the peak concentration (``fit=False`` skips it: NaN). With fewer than ``MIN_CROSSINGS``
    crossings the shape figures are NaN.
    """
    if weighting not in WEIGHTINGS:
        raise MetricsError(f"weighting = {weighting!r}: accepted {WEIGHTINGS}")
    T = _duration(t_window)
    pc = _window(crossings.select(plane=plane), t_window, direction)
    return _stats(pc, float(crossings.planes_z[plane]), density, T, weighting, n_radial_bins, fit)


def _stats(pc: PlaneCrossings, z: float, density: float, T: float, weighting: str, n_radial_bins: int,
           fit: bool) -> PlaneStats:
    m = pc.mass(density) if len(pc) else np.empty(0)
    nan = math.nan
    base = dict(z=z, n_crossings=len(pc), mass=float(m.sum()), mass_flow=float(m.sum()) / T, weighting=weighting)
    if len(pc) < MIN_CROSSINGS:
        return PlaneStats(**base, centroid_x=nan, centroid_y=nan, d4sigma=nan, d4sigma_err=nan, d4sigma_x=nan,
                          d4sigma_y=nan, d_1e2=nan, d_1e2_err=nan, fwhm=nan, fwhm_err=nan, peak_concentration=nan,
                          peak_concentration_err=nan, fit_chi2_reduced=nan)
    w = _weights(pc, density, T, weighting)
    mo = _moments(pc.x, pc.y, w)
    if fit:
        # The fit is always on the concentration profile (the peak is a concentration [kg/m^3]).
        wc = w if weighting == "concentration" else _weights(pc, density, T, "concentration")
        g = radial_gaussian_fit(mo["r"], wc, r_max=0.75 * mo["d4"], n_bins=n_radial_bins)
    else:
        g = dict(c0=nan, c0_err=nan, w=nan, w_err=nan, fwhm=nan, fwhm_err=nan, chi2_reduced=nan)
    return PlaneStats(
        **base,
        centroid_x=mo["cx"], centroid_y=mo["cy"],
        d4sigma=mo["d4"], d4sigma_err=mo["d4_err"],
        d4sigma_x=4.0 * math.sqrt(mo["sxx"]), d4sigma_y=4.0 * math.sqrt(mo["syy"]),
        d_1e2=2.0 * g["w"], d_1e2_err=2.0 * g["w_err"],
        fwhm=g["fwhm"], fwhm_err=g["fwhm_err"],
        peak_concentration=g["c0"], peak_concentration_err=g["c0_err"],
        fit_chi2_reduced=g["chi2_reduced"],
    )


def all_plane_stats(crossings: PlaneCrossings, density: float, t_window, *, weighting: str = "concentration",
                    direction: int = 1, n_radial_bins: int = 30, fit: bool = True) -> list[PlaneStats]:
    """:func:`plane_stats` for every plane, in order of standoff (one pass over the records)."""
    if weighting not in WEIGHTINGS:
        raise MetricsError(f"weighting = {weighting!r}: accepted {WEIGHTINGS}")
    T = _duration(t_window)
    pc = _window(crossings, t_window, direction)
    return [_stats(on, float(crossings.planes_z[i]), density, T, weighting, n_radial_bins, fit)
            for i, on in enumerate(_by_plane(pc, crossings.n_planes))]


# ---------------------------------------------------------------------------- maps
def plane_maps(
    crossings: PlaneCrossings,
    plane: int,
    density: float,
    t_window,
    *,
    half_width: float,
    bin_size: float,
    center: tuple[float, float] = (0.0, 0.0),
    direction: int = 1,
) -> dict:
    """Mass-flux [kg/(m^2 s)] and concentration [kg/m^3] maps of one plane on a square grid.

    The grid covers |x - cx|, |y - cy| <= half_width [m] with square bins of ``bin_size`` [m]
    (rounded so that an integer number of bins fits). Arrays are indexed [iy, ix] (image order);
    ``x_edges``/``y_edges`` [m]; ``counts`` the crossings per bin.
    """
    if not (half_width > 0 and bin_size > 0 and bin_size <= 2 * half_width):
        raise MetricsError(
            f"map half_width = {half_width!r} m, bin_size = {bin_size!r} m: need 0 < bin_size <= 2 half_width"
        )
    T = _duration(t_window)
    n = max(1, int(round(2 * half_width / bin_size)))
    if n > 4096:
        raise MetricsError(f"map bins per side = {n}: at most 4096 (increase bin_size)")
    xe = center[0] + np.linspace(-half_width, half_width, n + 1)
    ye = center[1] + np.linspace(-half_width, half_width, n + 1)
    pc = _window(crossings.select(plane=plane), t_window, direction)
    a = (xe[1] - xe[0]) * (ye[1] - ye[0])
    m = pc.mass(density) if len(pc) else np.empty(0)
    flux, _, _ = np.histogram2d(pc.y, pc.x, bins=(ye, xe), weights=m / (a * T))
    conc, _, _ = np.histogram2d(pc.y, pc.x, bins=(ye, xe), weights=m / (np.abs(pc.vz) * a * T) if len(pc) else None)
    counts, _, _ = np.histogram2d(pc.y, pc.x, bins=(ye, xe))
    return dict(z=float(crossings.planes_z[plane]), x_edges=xe, y_edges=ye, mass_flux=flux, concentration=conc,
                counts=counts.astype(np.int64), bin_size=float(xe[1] - xe[0]))


# ---------------------------------------------------------------------------- catchment
def catchment_efficiency(
    crossings: PlaneCrossings,
    plane: int,
    density: float,
    radii: Sequence[float],
    t_window,
    *,
    center: tuple[float, float] = (0.0, 0.0),
    reference_mass: float | None = None,
    direction: int = 1,
) -> dict:
    """Mass fraction of the powder crossing plane ``plane`` within r of the nozzle axis.

    eta(r) = sum_i m_i [|x_i - c| <= r] / M, with M the mass crossing the plane in the window, or
    ``reference_mass`` [kg] (e.g. the mass injected in the window, so that powder lost sideways
    counts as not caught). Standard error of the weighted fraction:
    sqrt(sum_i m_i^2 (I_i - eta)^2) / M (binomial for equal masses). For a Gaussian stream
    eta = 1 - exp(-2 r^2 / w^2). Returns ``radius`` [m], ``efficiency`` and ``efficiency_err`` [-].
    """
    radii = np.asarray(radii, dtype=np.float64).reshape(-1)
    if radii.size == 0 or np.any(~np.isfinite(radii)) or np.any(radii <= 0):
        raise MetricsError(f"melt_pool_radii = {radii.tolist()!r}: need one or more radii > 0 [m]")
    pc = _window(crossings.select(plane=plane), t_window, direction)
    m = pc.mass(density) if len(pc) else np.empty(0)
    M = float(m.sum()) if reference_mass is None else float(reference_mass)
    if reference_mass is not None and not (reference_mass > 0):
        raise MetricsError(f"reference_mass = {reference_mass!r}: must be > 0 [kg]")
    r = np.hypot(pc.x - center[0], pc.y - center[1])
    eff, err = [], []
    for rr in radii:
        inside = r <= rr
        if M <= 0:
            eff.append(math.nan)
            err.append(math.nan)
            continue
        e = float(m[inside].sum()) / M
        eff.append(e)
        err.append(float(math.sqrt(np.sum(m * m * (inside - e) ** 2)) / M))
    return dict(z=float(crossings.planes_z[plane]), radius=radii, efficiency=np.array(eff), efficiency_err=np.array(err))


# ---------------------------------------------------------------------------- velocity / collisions
def _group_stats(v: np.ndarray) -> tuple[float, float]:
    if v.size == 0:
        return math.nan, math.nan
    return float(v.mean()), float(v.std(ddof=1)) if v.size > 1 else math.nan


def sort_by_plane_time(pc: PlaneCrossings) -> PlaneCrossings:
    """The rows ordered by plane, then time (one copy, none if already so ordered); per-plane work
    on the result uses views."""
    dp = np.diff(pc.plane)
    if np.all(dp >= 0) and np.all((dp > 0) | (np.diff(pc.time) >= 0)):
        return pc
    return pc.take(np.lexsort((pc.time, pc.plane)))


def _by_plane(pc: PlaneCrossings, n_planes: int) -> list[PlaneCrossings]:
    """The rows of each plane index 0..n_planes-1: slices (views) when the rows are ordered by
    plane already, else one stable sort and a copy."""
    if pc.plane.size and np.any(np.diff(pc.plane) < 0):
        pc = pc.take(np.argsort(pc.plane, kind="stable"))
    bounds = np.searchsorted(pc.plane, np.arange(n_planes + 1))
    return [pc.take(slice(int(bounds[i]), int(bounds[i + 1]))) for i in range(n_planes)]


def velocity_stats(crossings: PlaneCrossings, t_window, *, fractions: Iterable[int] | None = None, direction: int = 1) -> list[dict]:
    """Per plane and size fraction (and ``fraction = None`` for all): number of crossings, mean and
    sample standard deviation of the speed |v| and of vz [m/s], mean diameter [m]. Number-weighted
    (each crossing counts once): these are particle statistics, comparable with the outlet BC."""
    pc = _window(crossings, t_window, direction)
    fr = sorted(set(pc.fraction.tolist())) if fractions is None else list(fractions)
    rows = []
    for i, on in enumerate(_by_plane(pc, crossings.n_planes)):
        speed = on.speed
        for f in [None] + fr:
            sel = slice(None) if f is None else on.fraction == f
            n = int(on.plane[sel].size)
            ms, ss = _group_stats(speed[sel])
            mz, sz = _group_stats(on.vz[sel])
            rows.append(dict(z=float(crossings.planes_z[i]), fraction=f, n=n, speed_mean=ms, speed_std=ss,
                             vz_mean=mz, vz_std=sz,
                             diameter_mean=float(on.diameter[sel].mean()) if n else math.nan))
    return rows


def collision_fraction(crossings: PlaneCrossings, t_window, *, fractions: Iterable[int] | None = None, direction: int = 1) -> list[dict]:
    """Per plane and size fraction (``None`` = all): fraction of the crossings whose particle had
    collided at least once before, with the binomial standard error sqrt(p (1 - p) / n)."""
    pc = _window(crossings, t_window, direction)
    fr = sorted(set(pc.fraction.tolist())) if fractions is None else list(fractions)
    rows = []
    for i, on in enumerate(_by_plane(pc, crossings.n_planes)):
        for f in [None] + fr:
            sel = slice(None) if f is None else on.fraction == f
            n = int(on.plane[sel].size)
            k = int(on.collided[sel].sum())
            p = k / n if n else math.nan
            rows.append(dict(z=float(crossings.planes_z[i]), fraction=f, n=n, n_collided=k, collided_fraction=p,
                             collided_fraction_err=math.sqrt(p * (1 - p) / n) if n else math.nan))
    return rows
