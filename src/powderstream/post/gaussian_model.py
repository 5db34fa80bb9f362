# SPDX-License-Identifier: GPL-3.0-or-later
"""The analytical Gaussian powder-stream model: a sum of diverging Gaussian jets.

Model (the classical analytical DED powder-stream models, references [5]-[9] of the reference
paper: Pinkerton, J. Laser Appl., doi:10.2351/1.4815992 (review); Liu et al. 2019 Addit. Manuf.
30:100848; Wu et al. 2018 Powder Technol. 340:449 for discontinuous (discrete-jet) coaxial
nozzles; Huang et al., J. Laser Appl., doi:10.2351/1.2164476): every particle
leaves its outlet and flies on a ballistic path (a straight line, or with ``gravity`` the parabola
of constant acceleration g), without drag or collisions. Each powder outlet k and size fraction j
gives one jet whose cross-section on a plane z = const is a 2-D Gaussian of mass flux:

    q_kj(x, y; z) = mdot s_k f_j / (2 pi sqrt(det S)) exp(-(x - mu)^T S^-1 (x - mu) / 2)  [kg/(m^2 s)]

with mdot the powder mass flow [kg/s], s_k the outlet's share (by area), f_j the fraction's mass
share. mu(z) is where the mean trajectory (outlet centre, direction = outlet axis tilted by the mean
deviation, mean speed of the fraction) crosses the plane; S(z) = J Sigma J^T propagates the
exit-state covariance Sigma (position on the outlet, 2 direction deviations, speed) to the plane
through the Jacobian J of the crossing point (central differences of the exact ballistic crossing):
the first-order ("linearised") Gaussian propagation, with the mean corrected to second order in
the speed (the sag under gravity goes as 1/v^2). Without gravity J is exact in position and the
speed drops out; for the directions it is the small-angle limit (relative error O(theta^2), below
1e-3 for the 1-3 deg spreads of DED jets). Under gravity the model's concentration-weighted
moments neglect the correlation of the 1/v_z weight with the sag inside one fraction (a
relative error of about 2 (sigma_v/v)^2 of the sag: 2 % of a sag that is itself ~20 um at 1 g).

Moment matching (stated assumptions): the outlet disk (uniform in area, diameter d) has per-axis
variance d^2/16; a polar angle theta (from the outlet axis) with azimuth psi (from e_r toward
e_t) gives the deviation vector theta (cos psi, sin psi), whose mean and covariance are computed
from the laws: folded normal E[theta] = sigma sqrt(2/pi), E[theta^2] = sigma^2; uniform over the
solid angle of a cone of half angle a: exact integrals over cos(theta) uniform; azimuth uniform or
von Mises (E[cos n(psi - m)] = I_n(kappa)/I_0(kappa)). The jets are Gaussian with those moments:
the second moments (hence D4sigma, centroids) are those of the ballistic stream to first order,
while the shape near the outlet (a uniform disk) and a folded-normal angle law (a cusp on the jet
axis) are not Gaussian; the 1/e^2 diameter and the peak are the Gaussian model's.

The concentration is q / v_z with v_z the axial velocity of the fraction's mean trajectory at the
plane (the flux-to-concentration relation, as the simulated maps). D4sigma, the 1/e^2 diameter
and FWHM of the model are computed with the same definitions as the simulated stream
(:mod:`powderstream.post.metrics`): second moments of the concentration, a fit of
C0 exp(-2 r^2/w^2) to its radial profile around the centroid, and the outer half-maximum radius.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Sequence

import numpy as np
from scipy.optimize import minimize_scalar
from scipy.special import i0e, i1e, ive

from powderstream.errors import PowderstreamError

__all__ = ["GaussianJet", "FractionSpec", "GaussianStreamModel", "polar_angle_moments", "ModelError"]


class ModelError(PowderstreamError):
    """Parameters of the analytical stream model that break a rule."""


# ---------------------------------------------------------------------------- parameters
def polar_angle_moments(law: str, *, sigma: float | None = None, max: float | None = None) -> tuple[float, float]:
    """(E[theta], E[theta^2]) [rad, rad^2] of the polar angle of an outlet-BC law.

    folded_normal: theta = |N(0, sigma^2)|: E = sigma sqrt(2/pi), E2 = sigma^2.
    uniform_cone: directions uniform over the solid angle of half angle a: cos(theta) uniform on
    [cos a, 1], so E[g(theta)] = int_0^a g sin(theta) dtheta / (1 - cos a) (Gauss-Legendre, 64 nodes).
    """
    if law == "folded_normal":
        if sigma is None or not (0 < sigma < math.pi / 2):
            raise ModelError(f"polar_angle.sigma = {sigma!r}: need 0 < sigma < pi/2 [rad]")
        return sigma * math.sqrt(2.0 / math.pi), sigma * sigma
    if law == "uniform_cone":
        if max is None or not (0 < max < math.pi / 2):
            raise ModelError(f"polar_angle.max = {max!r}: need 0 < max < pi/2 [rad]")
        x, wq = np.polynomial.legendre.leggauss(64)
        th = 0.5 * max * (x + 1.0)
        wt = 0.5 * max * wq * np.sin(th) / (1.0 - math.cos(max))
        return float(np.sum(wt * th)), float(np.sum(wt * th * th))
    raise ModelError(f"polar_angle.law = {law!r}: accepted 'folded_normal', 'uniform_cone'")


def _deviation_moments(mean_theta: float, mean_theta2: float, azimuth_law: str, mean_azimuth: float | None,
                       kappa: float | None) -> tuple[np.ndarray, np.ndarray]:
    """Mean (2,) and covariance (2, 2) [rad, rad^2] of theta (cos psi, sin psi) in (e_r, e_t),
    theta and psi independent."""
    if azimuth_law == "uniform" or (azimuth_law == "von_mises" and kappa == 0):
        return np.zeros(2), 0.5 * mean_theta2 * np.eye(2)
    if azimuth_law != "von_mises" or mean_azimuth is None or kappa is None or kappa < 0:
        raise ModelError(f"azimuth law = {azimuth_law!r} (mean {mean_azimuth!r}, kappa {kappa!r}): accepted "
                         "'uniform' or 'von_mises' with a mean [rad] and kappa >= 0")
    # von Mises: E[cos(psi - m)] = I1/I0, E[cos 2(psi - m)] = I2/I0 (exponentially scaled: ratios exact)
    a1 = float(i1e(kappa) / i0e(kappa))
    a2 = float(ive(2, kappa) / i0e(kappa))
    c, s = math.cos(mean_azimuth), math.sin(mean_azimuth)
    mean = mean_theta * a1 * np.array([c, s])
    # E[u u^T] for u = (cos psi, sin psi): 1/2 I + a2/2 R(2m) diag(1,-1)
    c2, s2 = math.cos(2 * mean_azimuth), math.sin(2 * mean_azimuth)
    euu = 0.5 * np.eye(2) + 0.5 * a2 * np.array([[c2, s2], [s2, -c2]])
    cov = mean_theta2 * euu - np.outer(mean, mean)
    return mean, cov


@dataclasses.dataclass(frozen=True)
class GaussianJet:
    """One powder outlet as the model sees it (SI): ``centre`` (3,) [m] where particles leave,
    ``axis`` (3,) unit, ``e_r`` (3,) unit perpendicular to the axis (azimuth origin), ``spot_cov``
    (2, 2) [m^2] covariance of the exit point in (e_r, e_t), ``share`` [-] of the powder mass flow.

    Optionally the outlet's shape, so that the exit spot can shrink by a particle margin m (the
    injector keeps a sphere of radius r clear of the bore: centres within R - m, m = r (1 + c)):
    ``disk_radius`` R [m] (uniform disk: per-axis variance (R - m)^2 / 4) or ``slit_width`` w [m]
    with ``arc`` a [m] (a sector of an annular slit: (w - 2 m)^2 / 12 across, a^2 / 12 along)."""

    centre: np.ndarray
    axis: np.ndarray
    e_r: np.ndarray
    spot_cov: np.ndarray
    share: float
    disk_radius: float = math.nan
    slit_width: float = math.nan
    arc: float = math.nan

    @property
    def e_t(self) -> np.ndarray:
        return np.cross(self.axis, self.e_r)

    def spot_cov_for(self, margin: float) -> np.ndarray:
        """Exit-point covariance (2, 2) [m^2] for centres kept ``margin`` [m] from the outlet rim."""
        if margin <= 0:
            return self.spot_cov
        if math.isfinite(self.disk_radius):
            return (max(self.disk_radius - margin, 0.0) ** 2 / 4.0) * np.eye(2)
        if math.isfinite(self.slit_width):
            return np.diag([max(self.slit_width - 2 * margin, 0.0) ** 2 / 12.0, self.arc**2 / 12.0])
        return self.spot_cov


@dataclasses.dataclass(frozen=True)
class FractionSpec:
    """One size fraction (SI): mass ``share`` [-], ``speed_mean`` / ``speed_std`` [m/s], deviation
    of the direction from the outlet axis as a mean (2,) [rad] and covariance (2, 2) [rad^2] in
    (e_r, e_t) (see :func:`polar_angle_moments`), representative ``diameter`` [m] (for the record)."""

    share: float
    speed_mean: float
    speed_std: float
    deviation_mean: np.ndarray
    deviation_cov: np.ndarray
    diameter: float = math.nan

    @classmethod
    def from_laws(cls, share: float, speed_mean: float, speed_std: float, *, polar_law: str = "folded_normal",
                  sigma: float | None = None, max: float | None = None, azimuth_law: str = "uniform",
                  azimuth_mean: float | None = None, kappa: float | None = None, diameter: float = math.nan) -> FractionSpec:
        m1, m2 = polar_angle_moments(polar_law, sigma=sigma, max=max)
        mean, cov = _deviation_moments(m1, m2, azimuth_law, azimuth_mean, kappa)
        return cls(share=share, speed_mean=speed_mean, speed_std=speed_std, deviation_mean=mean,
                   deviation_cov=cov, diameter=diameter)


# ---------------------------------------------------------------------------- ballistics
def _crossing(p0: np.ndarray, v0: np.ndarray, g: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Crossing of planes z (nz,) by p(t) = p0 + v0 t + g t^2 / 2: points (nz, 2) [m] and vz (nz,)
    [m/s] at the first crossing with t > 0 (NaN where the path never reaches the plane)."""
    dz = z - p0[2]
    a, b = 0.5 * g[2], v0[2]
    if abs(a) * np.max(np.abs(dz), initial=0.0) < 1e-12 * max(b * b, 1e-300):
        t = dz / b
    else:
        disc = b * b + 4.0 * a * dz
        sq = np.sqrt(np.where(disc >= 0, disc, np.nan))
        # numerically stable roots of a t^2 + b t - dz = 0; choose the smallest positive
        qq = -0.5 * (b + np.copysign(sq, b))
        with np.errstate(divide="ignore", invalid="ignore"):
            r1 = qq / a
            r2 = -dz / qq
        r1 = np.where(r1 > 0, r1, np.inf)
        r2 = np.where(r2 > 0, r2, np.inf)
        t = np.minimum(r1, r2)
        t = np.where(np.isfinite(t), t, np.nan)
    t = np.where(t > 0, t, np.nan)
    xy = p0[:2] + v0[:2] * t[:, None] + 0.5 * g[:2] * (t * t)[:, None]
    return xy, v0[2] + g[2] * t


# ---------------------------------------------------------------------------- the model
class GaussianStreamModel:
    """Sum of diverging Gaussian jets (see the module docstring).

    Parameters (SI): ``jets`` (list of :class:`GaussianJet`), ``fractions`` (list of
    :class:`FractionSpec`), ``mass_flow`` [kg/s], ``gravity`` (3,) [m/s^2] in the nozzle frame or
    None (straight lines), ``particle_margin`` [-]: exit centres kept that multiple of the
    fraction's particle radius from the outlet rim (the injector's 1 + clearance; 0 = whole outlet).
    """

    def __init__(self, jets: Sequence[GaussianJet], fractions: Sequence[FractionSpec], mass_flow: float,
                 gravity: Sequence[float] | None = None, particle_margin: float = 0.0):
        if not jets:
            raise ModelError("jets = []: the model needs at least one powder outlet")
        if not fractions:
            raise ModelError("fractions = []: the model needs at least one size fraction")
        if not (mass_flow > 0 and math.isfinite(mass_flow)):
            raise ModelError(f"powder.mass_flow = {mass_flow!r}: must be > 0 [kg/s]")
        js = np.array([j.share for j in jets], float)
        fs = np.array([f.share for f in fractions], float)
        for name, s in (("jet shares", js), ("fraction shares", fs)):
            if np.any(s < 0) or not abs(s.sum() - 1.0) < 1e-6:
                raise ModelError(f"{name} = {s.tolist()}: must be >= 0 and sum to 1")
        for f in fractions:
            if not (f.speed_mean > 0) or f.speed_std < 0:
                raise ModelError(f"fraction speed = {f.speed_mean!r} +- {f.speed_std!r} m/s: need mean > 0, std >= 0")
        self.jets = list(jets)
        self.fractions = list(fractions)
        self.mass_flow = float(mass_flow)
        self.gravity = np.zeros(3) if gravity is None else np.asarray(gravity, float).reshape(3)
        if not particle_margin >= 0:
            raise ModelError(f"particle_margin = {particle_margin!r}: must be >= 0 (multiple of the particle radius)")
        #: exit centres are kept particle_margin x (fraction diameter / 2) from the outlet rim
        self.particle_margin = float(particle_margin)

    # ------------------------------------------------------------ constructors
    @classmethod
    def discrete(cls, *, jets: int, ring_radius: float, jet_angle: float, outlet_diameter: float,
                 fractions: Sequence[FractionSpec], mass_flow: float, gravity=None, azimuth0: float = 0.0,
                 recess: bool = True, particle_margin: float = 0.0) -> GaussianStreamModel:
        """N equal round jets on a ring of radius R_o [m], inclined by ``jet_angle`` [rad] toward
        the axis, aimed at the focus H_f = R_o / tan(alpha). Jet i at azimuth azimuth0 + 2 pi i / N.
        The outlet is the bore section perpendicular to the axis, recessed by (d/2) tan(alpha)
        behind the ring point when ``recess`` (the geometry of :mod:`powderstream.nozzle`)."""
        if jets < 1 or not (ring_radius > 0 and 0 <= jet_angle < math.pi / 2 and outlet_diameter > 0):
            raise ModelError(f"nozzle (jets {jets}, R_o {ring_radius}, alpha {jet_angle}, d_o {outlet_diameter}): "
                             "need jets >= 1, R_o > 0, 0 <= alpha < pi/2, d_o > 0")
        out = []
        sa, ca = math.sin(jet_angle), math.cos(jet_angle)
        for i in range(jets):
            phi = azimuth0 + 2.0 * math.pi * i / jets
            radial = np.array([math.cos(phi), math.sin(phi), 0.0])
            axis = np.array([-sa * radial[0], -sa * radial[1], ca])
            ring_point = ring_radius * radial
            centre = ring_point - (0.5 * outlet_diameter * math.tan(jet_angle) if recess else 0.0) * axis
            e_r = radial - (radial @ axis) * axis
            e_r /= np.linalg.norm(e_r)
            out.append(GaussianJet(centre=centre, axis=axis, e_r=e_r,
                                   spot_cov=(outlet_diameter**2 / 16.0) * np.eye(2), share=1.0 / jets,
                                   disk_radius=0.5 * outlet_diameter))
        return cls(out, fractions, mass_flow, gravity, particle_margin)

    @classmethod
    def from_nozzle(cls, nozzle: Any, fractions: Sequence[FractionSpec], mass_flow: float, gravity=None,
                    annulus_sectors: int = 72, particle_margin: float = 0.0) -> GaussianStreamModel:
        """Jets from a :class:`powderstream.nozzle.Nozzle`'s powder outlets: a disk outlet is one
        jet (spot variance d^2/16 per axis); the annular slit is ``annulus_sectors`` jets, each
        with the slit width's variance gap^2/12 across and its arc's (2 pi rho_c / n)^2 / 12 along
        the ring. Shares by area."""
        outs = [o for o in nozzle.outlets if o.carries_powder]
        jets, areas = [], []
        for o in outs:
            if o.kind == "annulus":
                n = int(annulus_sectors)
                phis = 2.0 * math.pi * (np.arange(n) + 0.5) / n
                pts = np.stack([o.mid_radius * np.cos(phis), o.mid_radius * np.sin(phis), np.full(n, o.mid_z)], 1)
                ax, er, _et = o.frame_at(pts)
                arc = 2.0 * math.pi * o.mid_radius / n
                cov = np.diag([o.gap**2 / 12.0, arc**2 / 12.0])
                for i in range(n):
                    jets.append(GaussianJet(centre=pts[i], axis=ax[i], e_r=er[i], spot_cov=cov, share=0.0,
                                            slit_width=o.gap, arc=arc))
                    areas.append(o.area / n)
            else:
                jets.append(GaussianJet(centre=np.asarray(o.centre, float), axis=np.asarray(o.axis, float),
                                        e_r=np.asarray(o.e_r, float), spot_cov=(o.diameter**2 / 16.0) * np.eye(2),
                                        share=0.0, disk_radius=0.5 * o.diameter))
                areas.append(o.area)
        a = np.asarray(areas) / np.sum(areas)
        jets = [dataclasses.replace(j, share=float(s)) for j, s in zip(jets, a)]
        return cls(jets, fractions, mass_flow, gravity, particle_margin)

    @classmethod
    def from_case(cls, case: Any, *, gravity: bool = True, particle_margin: float | None = None) -> GaussianStreamModel:
        """The model of a :class:`powderstream.case.Case`: the nozzle's powder outlets, the outlet
        BC's fractions (speed mean/std, polar-angle and azimuth laws), their mass shares from the
        size distribution, the case's powder mass flow and (if ``gravity``) gravity vector.

        Mass shares: the mass fraction of the size distribution in [d_min, d_max) of each BC
        fraction (mass-basis CDF of :class:`powderstream.powder.SizeDistribution`), renormalised
        over the BC fractions. Exit spots shrink by the injector's margin, r (1 + clearance), with r
        the fraction's mid radius (``particle_margin`` overrides the factor; 0 = whole outlet).
        """
        from powderstream.nozzle import Nozzle

        nozzle = Nozzle.from_case(case)
        bc = case.powder.outlet_bc.fractions
        shares = _fraction_mass_shares(case, [(f.d_min, f.d_max) for f in bc])
        fracs = []
        for f, s in zip(bc, shares):
            pa, az = f.polar_angle, f.azimuth
            fracs.append(FractionSpec.from_laws(
                float(s), float(f.speed.mean), float(f.speed.std), polar_law=pa.law, sigma=pa.sigma, max=pa.max,
                azimuth_law=az.law, azimuth_mean=az.mean, kappa=az.kappa, diameter=0.5 * (f.d_min + f.d_max)))
        g = np.asarray(case.head.gravity_vector, float) if gravity else None
        if particle_margin is None:
            # the injector keeps centres r (1 + clearance) from the rim, clearance 0.01 by default
            # (powderstream.powder.injector); the 1 % of r is far below anything measurable here
            particle_margin = 1.01
        return cls.from_nozzle(nozzle, fracs, float(case.powder.mass_flow), g, particle_margin=particle_margin)

    # ------------------------------------------------------------ per-plane Gaussian components
    def components(self, z: float | np.ndarray) -> dict:
        """Gaussian components on planes z (nz,) [m]: ``flow`` (nz, K) [kg/s], ``mean`` (nz, K, 2)
        [m], ``cov`` (nz, K, 2, 2) [m^2], ``vz`` (nz, K) [m/s]; K = jets x fractions. A component
        whose mean path does not reach a plane has NaN there and zero flow."""
        z = np.atleast_1d(np.asarray(z, float))
        cache = self.__dict__.setdefault("_components_cache", {})
        key = z.tobytes()
        if key not in cache:
            if len(cache) > 256:  # bounded: the focus search asks for many single planes
                cache.clear()
            cache[key] = self._components(z)
        return {k: v.copy() for k, v in cache[key].items()}

    def _components(self, z: np.ndarray) -> dict:
        K = len(self.jets) * len(self.fractions)
        flow = np.zeros((z.size, K))
        mean = np.full((z.size, K, 2), np.nan)
        cov = np.full((z.size, K, 2, 2), np.nan)
        vz = np.full((z.size, K), np.nan)
        g = self.gravity
        k = 0
        for jet in self.jets:
            e_r, e_t = jet.e_r, jet.e_t
            for fr in self.fractions:
                d0 = fr.deviation_mean

                def cross(xi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
                    # xi = (u_r, u_t [m], eps_r, eps_t [rad], dv [m/s]) around the mean exit state
                    p0 = jet.centre + xi[0] * e_r + xi[1] * e_t
                    d = jet.axis + (d0[0] + xi[2]) * e_r + (d0[1] + xi[3]) * e_t
                    d = d / np.linalg.norm(d)
                    return _crossing(p0, (fr.speed_mean + xi[4]) * d, g, z)

                xy0, vz0 = cross(np.zeros(5))
                sig = np.zeros((5, 5))
                margin = self.particle_margin * 0.5 * fr.diameter if math.isfinite(fr.diameter) else 0.0
                sig[:2, :2] = jet.spot_cov_for(margin)
                sig[2:4, 2:4] = fr.deviation_cov
                sig[4, 4] = fr.speed_std**2
                steps = (1e-6, 1e-6, 1e-4, 1e-4, 1e-3 * fr.speed_mean)
                J = np.zeros((z.size, 2, 5))
                for a, h in enumerate(steps):
                    e = np.zeros(5)
                    e[a] = h
                    J[:, :, a] = (cross(e)[0] - cross(-e)[0]) / (2.0 * h)
                # Second-order mean in the speed: E[F] ~ F(0) + F''(v) sigma_v^2 / 2. Under gravity the
                # sag goes as 1/v^2, so E[sag] exceeds the sag at the mean speed by ~3 (sigma_v/v)^2;
                # the sigma-point difference (step sigma_v) keeps the higher even orders too.
                if fr.speed_std > 0 and np.any(g != 0):
                    e = np.zeros(5)
                    e[4] = fr.speed_std
                    xy0 = xy0 + 0.5 * (cross(e)[0] - 2.0 * xy0 + cross(-e)[0])
                ok = np.isfinite(vz0) & np.all(np.isfinite(J), axis=(1, 2)) & np.all(np.isfinite(xy0), axis=1)
                flow[ok, k] = self.mass_flow * jet.share * fr.share
                mean[ok, k] = xy0[ok]
                cov[ok, k] = np.einsum("nia,ab,njb->nij", J[ok], sig, J[ok])
                vz[ok, k] = vz0[ok]
                k += 1
        return dict(z=z, flow=flow, mean=mean, cov=cov, vz=vz)

    def _plane(self, z: float) -> dict:
        c = self.components(np.array([float(z)]))
        ok = c["flow"][0] > 0
        return dict(flow=c["flow"][0][ok], mean=c["mean"][0][ok], cov=c["cov"][0][ok], vz=c["vz"][0][ok])

    @staticmethod
    def _gauss_sum(x: np.ndarray, y: np.ndarray, weight: np.ndarray, mean: np.ndarray, cov: np.ndarray) -> np.ndarray:
        out = np.zeros(np.broadcast(x, y).shape)
        for w, m, S in zip(weight, mean, cov):
            det = S[0, 0] * S[1, 1] - S[0, 1] ** 2
            if not det > 0:
                continue
            inv = np.array([[S[1, 1], -S[0, 1]], [-S[0, 1], S[0, 0]]]) / det
            dx, dy = x - m[0], y - m[1]
            q = inv[0, 0] * dx * dx + 2 * inv[0, 1] * dx * dy + inv[1, 1] * dy * dy
            out = out + w / (2 * math.pi * math.sqrt(det)) * np.exp(-0.5 * q)
        return out

    def mass_flux(self, x, y, z: float) -> np.ndarray:
        """Mass flux through plane z at (x, y) [kg/(m^2 s)] (x, y broadcast, [m])."""
        p = self._plane(z)
        return self._gauss_sum(np.asarray(x, float), np.asarray(y, float), p["flow"], p["mean"], p["cov"])

    def concentration(self, x, y, z: float) -> np.ndarray:
        """Mass concentration at (x, y, z) [kg/m^3]: sum of component flux / v_z."""
        p = self._plane(z)
        return self._gauss_sum(np.asarray(x, float), np.asarray(y, float), p["flow"] / p["vz"], p["mean"], p["cov"])

    # ------------------------------------------------------------ stream figures
    def moments(self, z: float | np.ndarray, weighting: str = "concentration") -> dict:
        """Centroid and D4sigma of the mixture on planes z [m] (exact mixture moments:
        M2 = sum w_k (S_k + mu_k mu_k^T) / W - c c^T; D4sigma = 2 sqrt(2) sqrt(tr M2), ISO 11146)."""
        c = self.components(z)
        if weighting == "concentration":
            w = np.where(c["flow"] > 0, c["flow"] / np.where(c["flow"] > 0, c["vz"], 1.0), 0.0)
        elif weighting == "mass_flux":
            w = c["flow"]
        else:
            raise ModelError(f"weighting = {weighting!r}: accepted 'concentration', 'mass_flux'")
        mean = np.nan_to_num(c["mean"])
        cov = np.nan_to_num(c["cov"])
        W = w.sum(axis=1)
        with np.errstate(invalid="ignore", divide="ignore"):
            cen = np.einsum("nk,nki->ni", w, mean) / W[:, None]
            m2 = np.einsum("nk,nkij->nij", w, cov + np.einsum("nki,nkj->nkij", mean, mean)) / W[:, None, None]
        m2 = m2 - np.einsum("ni,nj->nij", cen, cen)
        tr = m2[:, 0, 0] + m2[:, 1, 1]
        return dict(z=c["z"], centroid=cen, m2=m2, d4sigma=2 * math.sqrt(2) * np.sqrt(tr),
                    d4sigma_x=4 * np.sqrt(m2[:, 0, 0]), d4sigma_y=4 * np.sqrt(m2[:, 1, 1]), weight=W)

    def d4sigma(self, z) -> np.ndarray:
        """D4sigma [m] of the concentration on planes z [m]."""
        return self.moments(z)["d4sigma"]

    def profile_figures(self, z: float, n_bins: int = 30, n_phi: int = 256) -> dict:
        """1/e^2 diameter, FWHM and peaks at plane z, with the definitions of the simulated stream:
        the concentration averaged over ``n_bins`` equal-area annuli about the centroid out to
        0.75 D4sigma, fitted with C0 exp(-2 r^2/w^2) (weights as for counts: variance ~ value);
        FWHM = the outer radius where the azimuthal mean profile equals C0/2 (regula falsi), x 2;
        ``peak_max`` = maximum of C on a polar grid about the centroid. Values in SI."""
        key = (float(z), int(n_bins), int(n_phi))
        cache = self.__dict__.setdefault("_profile_cache", {})
        if key not in cache:  # the summary and the figures ask for the same planes
            cache[key] = self._profile_figures(*key)
        return dict(cache[key])

    def _profile_figures(self, z: float, n_bins: int, n_phi: int) -> dict:
        from powderstream.post.metrics import _annulus_mean_gaussian  # same fit model as the data

        mo = self.moments(z)
        d4 = float(mo["d4sigma"][0])
        cx, cy = mo["centroid"][0]
        p = self._plane(z)
        nan = dict(d_1e2=math.nan, fwhm=math.nan, peak_concentration=math.nan, peak_max=math.nan, d4sigma=d4)
        if not np.isfinite(d4) or d4 <= 0 or p["flow"].size == 0:
            return nan
        wc = p["flow"] / p["vz"]
        r_max = 0.75 * d4
        phi = 2 * math.pi * (np.arange(n_phi) + 0.5) / n_phi

        def ring_mean(r: np.ndarray) -> np.ndarray:
            xx = cx + r[:, None] * np.cos(phi)[None, :]
            yy = cy + r[:, None] * np.sin(phi)[None, :]
            return self._gauss_sum(xx, yy, wc, p["mean"], p["cov"]).mean(axis=1)

        edges2 = r_max**2 * np.arange(n_bins + 1) / n_bins
        xg, wg = np.polynomial.legendre.leggauss(8)
        # annulus mean = (1/(s1 - s0)) int_{s0}^{s1} Cbar(sqrt(s)) ds with s = r^2 (8-node Gauss-Legendre)
        s_nodes = edges2[:-1, None] + 0.5 * np.diff(edges2)[:, None] * (xg[None, :] + 1)
        prof = 0.5 * (ring_mean(np.sqrt(s_nodes.ravel())).reshape(n_bins, xg.size) @ wg)
        lo, hi = edges2[:-1], edges2[1:]
        from scipy.optimize import curve_fit

        if prof[:3].mean() < 0.5 * prof.max():  # hollow: same rejection as the simulated fit
            return nan
        # The weights of the simulated fit in expectation: bin variance proportional to the
        # bin's value (counts), first from the profile, then from the fitted Gaussian (passes 2-3).
        sig = np.sqrt(np.maximum(prof, prof.max() * 1e-9))
        p0 = (prof[0], d4 / 2)
        for _pass in range(3):
            try:
                popt, _ = curve_fit(lambda _x, c0, w: _annulus_mean_gaussian(lo, hi, c0, abs(w)), np.zeros(n_bins),
                                    prof, p0=p0, sigma=sig, maxfev=4000)
            except (RuntimeError, ValueError):
                return nan
            c0, w = float(popt[0]), abs(float(popt[1]))
            if not (c0 > 0 and w <= r_max):  # same rejection as the simulated fit
                return nan
            p0 = (c0, w)
            fitted = _annulus_mean_gaussian(lo, hi, c0, w)
            sig = np.sqrt(np.maximum(fitted, fitted.max() * 1e-9))
        rr = np.linspace(0.0, 2.0 * d4, 201)
        cb = ring_mean(rr)
        above = np.nonzero(cb >= 0.5 * c0)[0]
        fwhm = math.nan
        if above.size and above[-1] + 1 < rr.size:
            # outer half-maximum crossing: bracket on the 201-point grid (step d4/100), then three
            # regula-falsi steps on the exact profile (error far below 1e-6 relative)
            i = int(above[-1])
            a_, b_, fa, fb = rr[i], rr[i + 1], cb[i] - 0.5 * c0, cb[i + 1] - 0.5 * c0
            for _ in range(3):
                x_ = a_ - fa * (b_ - a_) / (fb - fa)
                fx = ring_mean(np.array([x_]))[0] - 0.5 * c0
                if fx >= 0:
                    a_, fa = x_, fx
                else:
                    b_, fb = x_, fx
            fwhm = 2.0 * (a_ - fa * (b_ - a_) / (fb - fa))
        peak = float(cb.max())
        return dict(d_1e2=2 * w, fwhm=fwhm, peak_concentration=c0, peak_max=peak, d4sigma=d4)

    def focus(self, z_min: float, z_max: float, n_scan: int = 241) -> dict:
        """Standoff [m] of least D4sigma in [z_min, z_max] and that diameter [m] (dense scan, then
        bounded Brent refinement); ``at_boundary`` when the least value is at an end of the range."""
        zz = np.linspace(z_min, z_max, n_scan)
        d = self.d4sigma(zz)
        if not np.any(np.isfinite(d)):
            return dict(standoff=math.nan, diameter=math.nan, at_boundary=True)
        i = int(np.nanargmin(d))
        lo, hi = zz[max(i - 1, 0)], zz[min(i + 1, n_scan - 1)]
        res = minimize_scalar(lambda t: float(self.d4sigma(t)[0]), bounds=(lo, hi), method="bounded",
                              options=dict(xatol=1e-9 * max(abs(z_max), 1e-3)))
        return dict(standoff=float(res.x), diameter=float(res.fun), at_boundary=i in (0, n_scan - 1))

    def catchment(self, z: float, radii: Sequence[float], center=(0.0, 0.0), n_r: int = 64, n_phi: int = 256) -> np.ndarray:
        """Mass fraction of the powder flow crossing plane z within each radius [m] of ``center``
        (polar Gauss-Legendre quadrature of the mass flux, n_r x n_phi nodes)."""
        p = self._plane(z)
        out = []
        xg, wg = np.polynomial.legendre.leggauss(n_r)
        phi = 2 * math.pi * (np.arange(n_phi) + 0.5) / n_phi
        for R in np.atleast_1d(radii):
            r = 0.5 * R * (xg + 1)
            xx = center[0] + r[:, None] * np.cos(phi)[None, :]
            yy = center[1] + r[:, None] * np.sin(phi)[None, :]
            q = self._gauss_sum(xx, yy, p["flow"], p["mean"], p["cov"])
            mass = np.sum(0.5 * R * wg[:, None] * r[:, None] * q) * (2 * math.pi / n_phi)
            out.append(mass / self.mass_flow)
        return np.asarray(out)

    def describe(self) -> dict:
        """The model's parameters, for the summary (SI)."""
        return dict(
            n_jets=len(self.jets), mass_flow=self.mass_flow, gravity=self.gravity.tolist(),
            fractions=[dict(share=f.share, speed_mean=f.speed_mean, speed_std=f.speed_std, diameter=f.diameter,
                            angle_rms=math.sqrt(float(np.trace(f.deviation_cov) + f.deviation_mean @ f.deviation_mean)))
                       for f in self.fractions],
        )


def _fraction_mass_shares(case: Any, ranges: list[tuple[float, float]]) -> np.ndarray:
    """Mass share of each diameter range [d_min, d_max) [m] under the case's size distribution
    (its mass-basis CDF), renormalised over the ranges."""
    from powderstream.powder import SizeDistribution

    sd = SizeDistribution.from_case(case)
    lo = np.array([r[0] for r in ranges], float)
    hi = np.array([r[1] for r in ranges], float)
    shares = np.asarray(sd.cdf(hi, basis="mass"), float) - np.asarray(sd.cdf(lo, basis="mass"), float)
    if not shares.sum() > 0:
        raise ModelError(f"powder.outlet_bc fractions {ranges!r}: no mass of the size distribution falls in them")
    return shares / shares.sum()
