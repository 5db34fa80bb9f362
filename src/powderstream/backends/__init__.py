# SPDX-License-Identifier: GPL-3.0-or-later
"""Backends other than the native engine (DESIGN section 8).

- :mod:`powderstream.backends.yade_openfoam`: the paper's own stack, YADE + OpenFOAM over MPI.
"""
