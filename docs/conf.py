"""Sphinx configuration of the faultcast documentation (``make docs``)."""
from __future__ import annotations

import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import toolbox  # noqa: E402

project = "faultcast"
author = "the faultcast developers"
copyright = "faultcast developers, MIT licence"
release = version = toolbox.__version__

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "sphinx.ext.viewcode",
    "numpydoc",
    "myst_parser",
    "sphinx_gallery.gen_gallery",
]

source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
root_doc = "index"
exclude_patterns = ["_build", "examples", "sg_execution_times.rst", "guide/sg_execution_times.rst"]
templates_path = ["_templates"]

# API reference: one page per public module of toolbox and models, from the numpydoc docstrings
autosummary_generate = True
autosummary_imported_members = False
autodoc_default_options = {"members": True, "undoc-members": False, "show-inheritance": True}
autodoc_member_order = "bysource"
autodoc_typehints = "none"
numpydoc_show_class_members = False
numpydoc_validation_checks: set = set()
numpydoc_xref_param_type = False

myst_enable_extensions = ["dollarmath", "colon_fence"]
myst_heading_anchors = 3

# Links into numpy, scipy, pandas, python-control and CasADi need their inventories, which
# are fetched over the network: DOCS_INTERSPHINX=1 turns them on where they are reachable.
if os.environ.get("DOCS_INTERSPHINX") == "1":
    extensions.append("sphinx.ext.intersphinx")
    intersphinx_mapping = {
        "python": ("https://docs.python.org/3", None),
        "numpy": ("https://numpy.org/doc/stable", None),
        "scipy": ("https://docs.scipy.org/doc/scipy", None),
        "pandas": ("https://pandas.pydata.org/docs", None),
        "control": ("https://python-control.readthedocs.io/en/latest", None),
        "casadi": ("https://web.casadi.org/python-api", None),
    }

# The user guide: every example under docs/examples runs when the site is built, with its
# figures. DOCS_QUICK=1 (CI) keeps their settings small; each example reads it itself.
sphinx_gallery_conf = {
    "examples_dirs": ["examples"],
    "gallery_dirs": ["guide"],
    "filename_pattern": r"/",          # run every example, not only plot_*.py
    "download_all_examples": False,
    "remove_config_comments": True,
    "abort_on_example_error": True,
    "only_warn_on_example_error": False,
    "within_subsection_order": "FileNameSortKey",
    "matplotlib_animations": False,
    "image_scrapers": ("matplotlib",),
    "reset_modules": ("matplotlib",),
    "show_memory": False,
    "show_signature": False,
}

html_theme = "alabaster"
html_title = f"faultcast {release}"
html_static_path: list = []
html_theme_options = {"description": "Fault detection and forecast in dynamical systems, on CasADi",
                      "fixed_sidebar": True, "page_width": "1100px", "sidebar_width": "240px"}

nitpicky = False
suppress_warnings = ["myst.header"]
