# SPDX-License-Identifier: GPL-3.0-or-later
"""Shared small generated image sets (rendered once per test session, a few seconds)."""

from __future__ import annotations

import warnings

import pytest

from powderstream.bc.pipeline import BCWarning, process_folder
from powderstream.bc.synth import SynthConfig, generate

SMALL = dict(shape=(512, 512), origin_pixel=(255.5, 0.0),
             lit_box=(-2.0e-3, 2.0e-3, -2.0e-3, 2.0e-3, 0.6e-3, 4.5e-3))


def _small_config(**kw) -> SynthConfig:
    base = dict(SMALL, traces_per_image=8, pairs=4, seed=2024)
    base.update(kw)
    return SynthConfig(**base)


@pytest.fixture(scope="session")
def small_config():
    """Factory of a 512 x 512 px config with 8 traces per image, 4 pairs (keywords override)."""
    return _small_config


@pytest.fixture(scope="session")
def small_set(tmp_path_factory):
    """(folder, truth, FolderResult) of a small generated set."""
    folder = tmp_path_factory.mktemp("bc_small")
    truth = generate(_small_config(), folder)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", BCWarning)
        res = process_folder(folder)
    return folder, truth, res
