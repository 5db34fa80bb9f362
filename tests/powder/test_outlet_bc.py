# SPDX-License-Identifier: GPL-3.0-or-later
"""Outlet boundary condition: the laws per size fraction and the TOML file format."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from powderstream.errors import CaseError
from powderstream.powder import AzimuthLaw, FractionBC, OutletBC, PolarAngleLaw, SpeedLaw

N = 4000
P_MIN = 1e-3  # KS acceptance at a fixed seed (false-failure probability 1e-3 per test if the seed changed)


def _ks(x, cdf):
    return stats.kstest(x, cdf).pvalue


def test_speed_laws_match_scipy():
    """Speed laws against scipy.stats (independent implementations): truncated normal at 0
    (scipy.stats.truncnorm) and log-normal with the given own mean and std
    (scipy.stats.lognorm, s^2 = ln(1 + cv^2), scale = mean / sqrt(1 + cv^2)). KS p > 1e-3;
    a wide truncated normal (mean 1, std 2) tests the truncation itself."""
    rng = np.random.default_rng(1)
    for mean, std in ((8.0, 0.8), (1.0, 2.0)):
        law = SpeedLaw("normal", mean, std)
        ref = stats.truncnorm(-mean / std, np.inf, loc=mean, scale=std)
        v = law.ppf(rng.random(N))
        assert v.min() > 0 and _ks(v, ref.cdf) > P_MIN
        assert np.allclose(law.cdf(v[:50]), ref.cdf(v[:50]), atol=1e-12)
    law = SpeedLaw("lognormal", 7.0, 1.4)
    cv2 = 0.2**2
    ref = stats.lognorm(math.sqrt(math.log1p(cv2)), scale=7.0 / math.sqrt(1 + cv2))
    assert ref.mean() == pytest.approx(7.0, rel=1e-12) and ref.std() == pytest.approx(1.4, rel=1e-12)
    v = law.ppf(rng.random(N))
    assert _ks(v, ref.cdf) > P_MIN
    assert np.all(SpeedLaw("normal", 5.0, 0.0).ppf(rng.random(10)) == 5.0)


def test_angle_laws_match_scipy():
    """Polar angle: folded normal |N(0, s)| truncated at pi/2 against scipy.stats.halfnorm
    renormalised; uniform cone by solid angle: cos(theta) uniform on [cos max, 1]. Azimuth:
    von Mises against scipy.stats.vonmises, uniform on [0, 2 pi). KS p > 1e-3."""
    rng = np.random.default_rng(2)
    s = math.radians(20)
    law = PolarAngleLaw("folded_normal", sigma=s)
    th = law.ppf(rng.random(N))
    top = stats.halfnorm.cdf(math.pi / 2, scale=s)
    assert th.max() < math.pi / 2
    assert _ks(th, lambda x: stats.halfnorm.cdf(x, scale=s) / top) > P_MIN
    cone = PolarAngleLaw("uniform_cone", max=math.radians(5))
    th = cone.ppf(rng.random(N))
    assert _ks((1 - np.cos(th)) / (1 - math.cos(math.radians(5))), "uniform") > P_MIN
    vm = AzimuthLaw("von_mises", mean=0.5, kappa=3.0)
    psi = vm.sample(rng, N)
    assert _ks(psi, stats.vonmises(3.0, loc=0.5).cdf) > P_MIN
    psi = AzimuthLaw().sample(rng, N)
    assert _ks(psi / (2 * math.pi), "uniform") > P_MIN


def _two_fraction_bc():
    return OutletBC(
        [
            FractionBC(45e-6, 63e-6, SpeedLaw("normal", 9.0, 1.0), PolarAngleLaw("folded_normal", sigma=0.03)),
            FractionBC(
                63e-6, 106e-6, SpeedLaw("lognormal", 6.0, 1.2), PolarAngleLaw("uniform_cone", max=0.08),
                AzimuthLaw("von_mises", mean=0.4, kappa=2.5),
            ),
        ]
    )


def test_fraction_of():
    """d_min inclusive, d_max exclusive except the top fraction's d_max; outside -> -1."""
    bc = _two_fraction_bc()
    d = np.array([44.9e-6, 45e-6, 62.99e-6, 63e-6, 106e-6, 106.1e-6])
    assert bc.fraction_of(d).tolist() == [-1, 0, 0, 1, 1, -1]
    assert bc.covers(45e-6, 106e-6) and not bc.covers(40e-6, 106e-6)


def test_dump_load_round_trip(tmp_path):
    """dump then load gives back exactly the same doubles (quantity strings written so that they
    parse back bit-exact), through the case's validation of the same schema."""
    bc = _two_fraction_bc()
    f = tmp_path / "bc.toml"
    bc.dump(f, header="test BC\nsecond line")
    text = f.read_text()
    assert text.startswith("# test BC\n# second line\n") and "um" in text and "deg" in text
    back = OutletBC.load(f)
    assert back.to_dict() == bc.to_dict()
    assert back.source == str(f)


def test_load_docstring_example(tmp_path):
    """The example of the module docstring is a valid file (the documented format is real)."""
    import powderstream.powder.outlet_bc as mod

    doc = mod.__doc__
    block = doc[doc.index("Example::") + len("Example::"):]
    text = "\n".join(line[4:] for line in block.splitlines() if line.startswith("    ") or not line.strip())
    f = tmp_path / "example.toml"
    f.write_text(text)
    bc = OutletBC.load(f)
    assert len(bc) == 2
    a, b = bc.fractions
    assert a.d_min == pytest.approx(45e-6) and a.speed.mean == pytest.approx(8.1)
    assert a.polar_angle.sigma == pytest.approx(math.radians(1.6))
    assert b.speed.law == "lognormal" and b.azimuth.law == "von_mises" and b.azimuth.kappa == 2.0


@pytest.mark.parametrize(
    "text",
    [
        "not toml [[[",
        '[[fractions]]\nd_min = "45 um"\nd_max = "63 um"\nspeed = {law = "normal", mean = "8 mm", std = 1}\n',
        '[[fractions]]\nd_min = "45 um"\nd_max = "63 um"\ncolour = "red"\n',
        '[[fractions]]\nd_min = "45 um"\nd_max = "53 um"\n[[fractions]]\nd_min = "63 um"\nd_max = "75 um"\n',
    ],
)
def test_bad_files_are_case_errors(tmp_path, text):
    f = tmp_path / "bad.toml"
    f.write_text(text)
    with pytest.raises(CaseError):
        OutletBC.load(f)


def test_missing_file_is_a_case_error(tmp_path):
    with pytest.raises(CaseError):
        OutletBC.load(tmp_path / "nope.toml")


def test_from_case_matches_spec():
    """from_case reads the case's (default, generic) BC: 5 fractions covering 45-106 um."""
    from powderstream.case import Case

    bc = OutletBC.from_case(Case.default())
    assert len(bc) == 5 and bc.covers(45e-6, 106e-6)
    assert bc.fractions[0].speed.mean == pytest.approx(8.0)
