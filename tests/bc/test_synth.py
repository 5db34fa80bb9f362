# SPDX-License-Identifier: GPL-3.0-or-later
"""The synthetic generator: exact light budget, lit intervals, determinism, refusals."""

from __future__ import annotations

import math

import numpy as np
import pytest

from powderstream.bc import synth
from powderstream.bc.synth import SynthConfig, _lit_interval, _on_time, _render_view, generate
from powderstream.errors import CaseError


def test_on_time_is_the_duty_cycle():
    """Cumulative on-time of the square wave: exactly D / f per full period and exact on a
    partial period (closed form, any phase)."""
    f, d = 50e3, 0.3
    for phase in (0.0, 0.25, 0.9):
        t = np.array([0.0, 1 / f, 5 / f, 5.5 / f])
        c = _on_time(t, f, d, phase)
        assert c[0] == 0.0
        assert c[1] == pytest.approx(d / f, rel=1e-12)
        assert c[2] == pytest.approx(5 * d / f, rel=1e-12)
    # phase 0: light on during the first D of each period, so half a period holds min(0.5, D)
    assert _on_time(np.array([0.5 / f]), f, d, 0.0)[0] == pytest.approx(d / f, rel=1e-12)
    assert _on_time(np.array([0.2 / f]), f, d, 0.0)[0] == pytest.approx(0.2 / f, rel=1e-12)


def test_lit_interval_slab():
    """Entry / exit times of a straight path through the lit box (analytic)."""
    box = (-1.0, 1.0, -1.0, 1.0, 0.0, 2.0)
    p0 = np.array([[0.0, 0.0, -1.0], [0.5, 0.0, 1.5], [5.0, 0.0, 1.0]])
    v = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    t_in, t_out = _lit_interval(p0, v, box, 10.0)
    np.testing.assert_allclose(t_in[:2], [1.0, 0.0])
    np.testing.assert_allclose(t_out[:2], [3.0, 0.5])
    assert t_out[2] <= t_in[2]  # never lit


def test_rendered_light_budget_is_exact(small_config):
    """Total noise-free signal of one particle = rate x on-time, to the PSF truncation at >= 4
    sigma per axis (mass outside < 2 x 6.4e-5): the line integration loses and invents no light."""
    cfg = small_config(traces_per_image=1, psf_sigma=1.2)
    rng = np.random.default_rng(3)
    part = synth.draw_particles(cfg, rng)
    # a particle well inside the image and lit volume during the whole exposure
    part["position"][0] = [0.0, 0.0, 1.5e-3]
    part["t_in"], part["t_out"] = _lit_interval(part["position"], part["velocity"], cfg.lit_box,
                                                cfg.exposure)
    assert part["t_in"][0] == 0.0 and part["t_out"][0] == cfg.exposure
    acq = cfg.acquisition()
    for name in ("front", "side"):
        img = _render_view(cfg, acq.camera(name), part, phase=0.37)
        sig = math.hypot(cfg.psf_sigma, part["diameter"][0] / (4 * cfg.pixel_size))
        d_ref = 0.5 * sum(cfg.size_fraction)
        rate = (cfg.peak_signal * math.sqrt(2 * math.pi) * sig * (part["diameter"][0] / d_ref) ** 2
                * part["speed"][0] / cfg.pixel_size)
        on = float(np.diff(_on_time(np.array([part["t_in"][0], part["t_out"][0]]),
                                    cfg.modulation_frequency, cfg.duty_cycle, 0.37))[0])
        assert img.sum() == pytest.approx(rate * on, rel=1.3e-4)
        assert img.sum() <= rate * on * (1 + 1e-12)


def test_generate_is_deterministic_and_writes_the_format(tmp_path, small_config):
    cfg = small_config(pairs=1, traces_per_image=5, image_format="png", bit_depth=8)
    t1 = generate(cfg, tmp_path / "a")
    t2 = generate(cfg, tmp_path / "b")
    assert t1 == t2
    for name in ("front_0000.png", "side_0000.png", "acquisition.toml", "truth.json"):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes()
    import imageio.v3 as iio

    img = iio.imread(tmp_path / "a" / "front_0000.png")
    assert img.dtype == np.uint8 and img.shape == cfg.shape
    parts = t1["frames"][0]["particles"]
    assert len(parts) == 5
    for p in parts:
        assert p["fully_inside"] == (p["t_in"] == 0.0 and p["t_out"] == cfg.exposure)
        assert p["periods"] == pytest.approx((p["t_out"] - p["t_in"]) * cfg.modulation_frequency)


def test_refuses_unresolvable_dashes_with_the_numbers():
    with pytest.raises(CaseError, match=r"0.5 px, is below 2 px") as err:
        SynthConfig(modulation_frequency=2e6).check()
    assert "modulation_frequency" in err.value.key
    with pytest.raises(CaseError, match="lit volume must lie inside"):
        SynthConfig(lit_box=(-9e-3, 9e-3, -4e-3, 4e-3, 0.6e-3, 9e-3)).check()
    with pytest.raises(CaseError, match="unknown key"):
        SynthConfig.from_dict({"pixelsize": 1})
    cfg = SynthConfig.from_dict({"pixel_size": "12 um", "speed_mean": "8 m/s",
                                 "size_fraction": ["63 um", "75 um"]})
    assert cfg.pixel_size == pytest.approx(12e-6) and cfg.size_fraction == pytest.approx((63e-6, 75e-6))
