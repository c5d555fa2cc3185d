"""Sphinx configuration of the sb3_fdmarl documentation (``make docs``)."""

import os
import shutil
import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent
REPOSITORY = DOCS.parent
sys.path.insert(0, str(REPOSITORY))

import sb3_fdmarl  # noqa: E402

project = "sb3_fdmarl"
author = "sb3_fdmarl developers"
release = sb3_fdmarl.__version__
version = release

extensions = ["myst_nb", "sphinx.ext.autodoc", "sphinx.ext.viewcode"]
exclude_patterns = ["_build"]

# The notebooks render from copies of notebooks/*.ipynb (the committed files hold no outputs). results_tables runs
# at build time on the committed result files; the others need the reader's own runs and show their code only.
RENDERED_NOTEBOOKS = DOCS / "notebooks"
shutil.rmtree(RENDERED_NOTEBOOKS, ignore_errors=True)
RENDERED_NOTEBOOKS.mkdir()
for notebook in sorted((REPOSITORY / "notebooks").glob("*.ipynb")):
    shutil.copy(notebook, RENDERED_NOTEBOOKS / notebook.name)
os.environ["ZOO_RESULTS_DIR"] = str(REPOSITORY / "benchmarks" / "results")
os.environ["MPLBACKEND"] = "Agg"
nb_execution_mode = "force"
nb_execution_excludepatterns = [
    "notebooks/learning_curves.ipynb",
    "notebooks/optuna_study.ipynb",
    "notebooks/influence_analysis.ipynb",
]
nb_execution_raise_on_error = True
nb_execution_timeout = 300
myst_heading_anchors = 3
myst_enable_extensions = ["dollarmath"]
autodoc_mock_imports = ["jax", "jaxlib", "jaxmarl", "flax", "chex"]  # the smax extra: its modules are documented without it
autodoc_default_options = {"members": True, "show-inheritance": True}
autodoc_member_order = "bysource"
autodoc_typehints = "description"
suppress_warnings = ["myst.header"]  # the results log keeps the README's heading levels as they were
html_theme = "sphinx_rtd_theme"
html_title = f"sb3_fdmarl {release}"
