# SPDX-License-Identifier: GPL-3.0-or-later
"""Discrete elements for the powder (DESIGN section 3): spheres, contact laws, walls, global and
multi-rate stepping, collision and plane-crossing recorders. See :class:`System`."""

from .system import BOX_FACES, LAWS, Material, System, WallMaterial, critical_timestep

__all__ = ["System", "Material", "WallMaterial", "critical_timestep", "LAWS", "BOX_FACES"]
