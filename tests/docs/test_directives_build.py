"""The three directives in a real Sphinx build of a small page, with warnings as errors."""

from __future__ import annotations

from potentia_sphinx import benchmarks
from sphinx.application import Sphinx

PAGE = """Test
====

Scenes
------

.. potentia-scene-keys::

Just two
--------

.. potentia-scene-keys:: simulation material

Commands
--------

.. potentia-cli::

Benchmarks
----------

.. potentia-benchmarks::
"""


def test_a_page_with_every_directive_builds_without_warnings(tmp_path):
    src = tmp_path / "src"
    src.mkdir()
    (src / "conf.py").write_text("extensions = ['potentia_sphinx']\n")
    (src / "index.rst").write_text(PAGE)
    app = Sphinx(str(src), str(src), str(tmp_path / "html"), str(tmp_path / "doctrees"), "html",
                 status=None, warningiserror=True, freshenv=True)  # fmt: skip
    app.build()
    html = (tmp_path / "html" / "index.html").read_text()
    assert "record_every" in html and "young_modulus" in html  # scene keys
    assert "potentia sweep" in html and "--pause-at" in html  # commands
    assert "cloth-100" in html and "strand-scaling" in html  # benchmarks
    assert benchmarks.RESULTS.name  # the results file the page was made from
