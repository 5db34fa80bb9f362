# SPDX-License-Identifier: GPL-3.0-or-later
"""Sphinx configuration of the powderstream documentation (Sphinx + MyST).

Built in CI with warnings as errors: ``python -m sphinx -W -b html docs docs/_build/html``.
"""

project = "powderstream"
author = "powderstream developers"
copyright = "2026, powderstream developers (GPL-3.0-or-later)"

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
    "sphinx.ext.mathjax",
    "sphinx.ext.viewcode",
]
myst_enable_extensions = ["dollarmath", "amsmath", "colon_fence", "deflist"]
myst_heading_anchors = 3
source_suffix = {".md": "markdown", ".rst": "restructuredtext"}
exclude_patterns = ["_build", "**/.ipynb_checkpoints"]
autodoc_member_order = "bysource"
autodoc_typehints = "description"
html_theme = "alabaster"
html_static_path: list[str] = []
