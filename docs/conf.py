# SPDX-License-Identifier: GPL-3.0-or-later
"""Sphinx configuration of the powderstream documentation (Sphinx + MyST).

Built in CI with warnings as errors (from the repository root, with powderstream importable —
installed by ``pip install .`` or from the source tree with ``PYTHONPATH=src`` after a build):
``python -m sphinx -W --keep-going -b html docs docs/_build/html``.

Generated at every build, before Sphinx reads the sources (so they can never be stale):
``reference/cli.md`` (``scripts/gen_cli.py``: the ``--help`` of every command),
``verification/records/`` (``scripts/collect_records.py``: the committed benchmark and
verification records), ``_generated/*.md`` (toctree entries for the pages other engineers own,
listed only when the file exists, so a page still being written does not break the build).
"""

from __future__ import annotations

import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent
sys.path.insert(0, str(DOCS / "scripts"))

import collect_records  # noqa: E402
import gen_cli  # noqa: E402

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
exclude_patterns = ["_build", "**/.ipynb_checkpoints", "scripts", "_generated", "README.md"]
autodoc_member_order = "bysource"
autodoc_typehints = "description"
autodoc_default_options = {"members": True, "show-inheritance": False}
html_theme = "alabaster"
html_static_path: list[str] = []
html_theme_options = {"description": "DED powder-stream simulation", "page_width": "1100px"}

# Pages owned by other engineers (docs/developer/contract.md section 3): listed in the toctrees
# only when present. Key: the generated include file; value: the documents it may list.
OPTIONAL_TOC = {
    "toc-bc.md": ["bc-input-format"],
    "toc-backends.md": ["backends/yade-openfoam"],
    "toc-fields.md": ["reference/case-fields"],
}


def _write_if_changed(path: Path, text: str) -> None:
    if not path.exists() or path.read_text(encoding="utf-8") != text:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")


def _generate() -> None:
    gen_cli.main(DOCS / "reference" / "cli.md")
    collect_records.main(DOCS / "verification" / "records")
    for name, docs in OPTIONAL_TOC.items():
        present = [d for d in docs if (DOCS / f"{d}.md").is_file()]
        # paths are relative to the including document: every include sits one level down
        body = "\n".join(f"/{d}" for d in present)
        text = "```{toctree}\n:maxdepth: 1\n\n" + body + "\n```\n" if present else ""
        _write_if_changed(DOCS / "_generated" / name, text)


_generate()
