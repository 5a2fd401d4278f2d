"""Sphinx configuration of potentia's documentation site (``make docs`` builds it into docs/_build/html)."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import potentia

HERE = Path(__file__).parent
sys.path.insert(0, str(HERE / "_ext"))

project = "potentia"
author = "the potentia developers"
copyright = "2026, the potentia developers"
release = version = potentia.__version__

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.doctest",
    "sphinx.ext.intersphinx",
    "sphinx.ext.mathjax",
    "sphinx-mathjax-offline",  # MathJax 3 shipped with the site, so its formulas render with no internet
    "sphinx.ext.viewcode",
    "numpydoc",
    "sphinx_gallery.gen_gallery",
    "potentia_sphinx",  # docs/_ext: the scene keys, the command line and the benchmark tables, from the code
]

exclude_patterns = ["_build", "**.ipynb_checkpoints", "examples/GALLERY_HEADER.rst"]
templates_path = ["_templates"]
html_static_path = ["_static"] if (HERE / "_static").is_dir() else []

# Quotes and ellipses only: "--out" and "--force" stay two hyphens, not an en dash.
smartquotes_action = "qe"

html_theme = "pydata_sphinx_theme"
html_title = "potentia"
html_theme_options = {"navigation_depth": 2, "show_toc_level": 2}

intersphinx_mapping = {
    "python": ("https://docs.python.org/3", None),
    "numpy": ("https://numpy.org/doc/stable/", None),
    "scipy": ("https://docs.scipy.org/doc/scipy/", None),
    "h5py": ("https://docs.h5py.org/en/stable/", None),
}
# The machines that build the site have no internet: intersphinx reads the inventories kept in docs/_inv
# (objects.inv of each project) when they are there, and links nothing otherwise. Those files are written
# offline by docs/_ext/make_inventories.py from the installed NumPy, SciPy and h5py and Python's standard
# library (each name with the address its project documents it at) and committed; rerun it after upgrading.
_inv = HERE / "_inv"
intersphinx_mapping = {
    name: (url, str(_inv / f"{name}.inv"))
    for name, (url, _) in intersphinx_mapping.items()
    if (_inv / f"{name}.inv").is_file()
}
intersphinx_timeout = 5

autosummary_generate = True
autodoc_default_options = {"members": True, "show-inheritance": True}
autodoc_typehints = "none"
numpydoc_show_class_members = False
numpydoc_xref_param_type = False

# The gallery: plain scripts in docs/examples (plot_*.py), run on every build. POTENTIA_DOCS_GALLERY=cached runs
# only the examples changed since the last build (sphinx-gallery's md5 cache), as CI does.
sphinx_gallery_conf = {
    "examples_dirs": "examples",
    "gallery_dirs": "auto_examples",
    "filename_pattern": r"/plot_",
    "run_stale_examples": os.environ.get("POTENTIA_DOCS_GALLERY", "full") != "cached",
    "abort_on_example_error": True,
    "remove_config_comments": True,
    "within_subsection_order": "FileNameSortKey",
    "matplotlib_animations": True,
    "show_memory": False,
}
