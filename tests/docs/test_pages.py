"""The examples of the site's pages (the ``>>>`` blocks of docs/**/*.rst) run as written, one test per page.

Each page is one doctest, its examples sharing a namespace in order, as a reader runs them. ELLIPSIS is on,
so that a line of output that varies (a wall time) can be written ``...``. Pages that a build writes (the
gallery's, the API reference's generated stubs, _build) are not the site's own text and are left out.
"""

from __future__ import annotations

import doctest
from pathlib import Path

import pytest

DOCS = Path(__file__).resolve().parents[2] / "docs"
WRITTEN_BY_A_BUILD = {"_build", "auto_examples", "generated"}
PAGES = [page for page in sorted(DOCS.rglob("*.rst"))
         if not WRITTEN_BY_A_BUILD & set(page.relative_to(DOCS).parts) and ">>>" in page.read_text()]  # fmt: skip


def test_pages_have_examples():
    names = {page.relative_to(DOCS).as_posix() for page in PAGES}
    assert {"getting-started.rst", "guide/terms.rst", "guide/integrators.rst"} <= names


@pytest.mark.parametrize("page", PAGES, ids=[page.relative_to(DOCS).as_posix() for page in PAGES])
def test_the_examples_of_a_page_run(page, monkeypatch, tmp_path):
    monkeypatch.chdir(tmp_path)  # whatever an example writes stays out of the tree
    text = page.read_text()
    test = doctest.DocTestParser().get_doctest(text, {"__name__": page.stem}, page.name, str(page), 0)
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS)
    report: list[str] = []
    runner.run(test, out=report.append)
    assert runner.failures == 0, "".join(report)
    assert runner.tries > 0
