# SPDX-License-Identifier: GPL-3.0-or-later
"""Results of a run (DESIGN section 7): stream metrics from plane crossings, the focus and its
convergence, the analytical Gaussian stream model, the ``summary.json`` stream figures and PNG
figures.

Pipeline: :class:`powderstream.outputs.planes.PlaneCrossings` (recorded by the simulation) ->
:mod:`.metrics` (per plane) -> :mod:`.focus` -> :func:`.report.stream_summary` (+ the model of
:mod:`.gaussian_model`) -> :func:`powderstream.outputs.summary.write_summary`; :mod:`.figures`.
"""

from powderstream.post.focus import focus_convergence, focus_from_profile, stream_focus
from powderstream.post.gaussian_model import FractionSpec, GaussianJet, GaussianStreamModel, polar_angle_moments
from powderstream.post.metrics import (
    MetricsError,
    PlaneStats,
    all_plane_stats,
    catchment_efficiency,
    collision_fraction,
    plane_maps,
    plane_stats,
    radial_gaussian_fit,
    velocity_stats,
)
from powderstream.post.report import (add_stream_results, model_summary, stream_summary, stream_window,
                                      write_stream_results)

__all__ = [
    "FractionSpec", "GaussianJet", "GaussianStreamModel", "MetricsError", "PlaneStats", "all_plane_stats",
    "catchment_efficiency", "collision_fraction", "focus_convergence", "focus_from_profile", "model_summary",
    "plane_maps", "plane_stats", "polar_angle_moments", "radial_gaussian_fit", "stream_focus", "stream_summary",
    "velocity_stats", "write_figures", "write_stream_results", "add_stream_results", "stream_window",
]


def write_figures(*args, **kwargs):
    """See :func:`powderstream.post.figures.write_figures` (imported lazily: matplotlib is slow to load)."""
    from powderstream.post.figures import write_figures as _w

    return _w(*args, **kwargs)
