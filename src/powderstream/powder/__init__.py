# SPDX-License-Identifier: GPL-3.0-or-later
"""Powder: size distribution, outlet boundary condition per size fraction, and the seeded
insertion sampler (DESIGN section 3).

>>> import powderstream
>>> from powderstream.powder import Injector
>>> inj = Injector.from_case(powderstream.case.Case.default())   # doctest: +SKIP
>>> ev = inj.events(0.0, 1e-3)                                    # doctest: +SKIP
"""

from .injector import InsertionEvents, Injector
from .outlet_bc import AzimuthLaw, FractionBC, OutletBC, PolarAngleLaw, SpeedLaw
from .size_distribution import SizeDistribution

__all__ = [
    "SizeDistribution",
    "OutletBC",
    "FractionBC",
    "SpeedLaw",
    "PolarAngleLaw",
    "AzimuthLaw",
    "Injector",
    "InsertionEvents",
]
