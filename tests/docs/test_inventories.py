"""The offline intersphinx inventories (docs/_inv) hold the names the site links to, at their documented pages."""

from __future__ import annotations

import io
from pathlib import Path

import make_inventories
import pytest
from sphinx.util.inventory import InventoryFile

INV = Path(__file__).resolve().parents[2] / "docs" / "_inv"


def load(path: Path) -> dict:
    with path.open("rb") as f:
        return InventoryFile.load(f, "https://example.org/", lambda base, uri: base + uri)


@pytest.mark.parametrize(("project", "name", "kind", "page"), [
    ("numpy", "numpy.ndarray", "py:class", "reference/generated/numpy.ndarray.html"),
    ("numpy", "numpy.zeros", "py:function", "reference/generated/numpy.zeros.html"),
    ("scipy", "scipy.sparse.csr_array", "py:class", "reference/generated/scipy.sparse.csr_array.html"),
    ("scipy", "scipy.optimize.least_squares", "py:function", "reference/generated/scipy.optimize.least_squares.html"),
    ("scipy", "scipy.linalg.solveh_banded", "py:function", "reference/generated/scipy.linalg.solveh_banded.html"),
    ("h5py", "h5py.File", "py:class", "high/file.html#h5py.File"),
    ("python", "ValueError", "py:exception", "library/exceptions.html#ValueError"),
    ("python", "pathlib.Path", "py:class", "library/pathlib.html#pathlib.Path"),
])  # fmt: skip
def test_committed_inventories_hold_the_names(project, name, kind, page):
    inv = load(INV / f"{project}.inv")
    assert name in inv[kind]
    assert inv[kind][name].uri == "https://example.org/" + page


def test_the_script_writes_inventories_sphinx_reads(tmp_path):
    paths = make_inventories.main(tmp_path)
    assert sorted(p.name for p in paths) == ["h5py.inv", "numpy.inv", "python.inv", "scipy.inv"]
    for path in paths:
        inv = load(path)
        assert sum(len(v) for v in inv.values()) > 50
    assert io.BytesIO(paths[0].read_bytes()).readline() == b"# Sphinx inventory version 2\n"
