"""Sphinx configuration of the sb3_fdmarl documentation (``make docs``)."""

import os
import sys

sys.path.insert(0, os.path.abspath(".."))

import sb3_fdmarl  # noqa: E402

project = "sb3_fdmarl"
author = "sb3_fdmarl developers"
release = sb3_fdmarl.__version__
version = release

extensions = ["myst_parser", "sphinx.ext.autodoc", "sphinx.ext.viewcode"]
source_suffix = {".md": "markdown", ".rst": "restructuredtext"}
exclude_patterns = ["_build"]
myst_heading_anchors = 3
myst_enable_extensions = ["dollarmath"]
autodoc_mock_imports = ["jax", "jaxlib", "jaxmarl", "flax", "chex"]  # the smax extra: its modules are documented without it
autodoc_default_options = {"members": True, "show-inheritance": True}
autodoc_member_order = "bysource"
autodoc_typehints = "description"
suppress_warnings = ["myst.header"]  # the results log keeps the README's heading levels as they were
html_theme = "sphinx_rtd_theme"
html_title = f"sb3_fdmarl {release}"
