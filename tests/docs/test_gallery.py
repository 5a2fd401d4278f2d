"""The gallery (docs/examples): the examples issue 23 asks for, in sphinx-gallery's format, on public names only.

Building the site runs every example (``make docs``); here the examples are read, not run, except the quickest,
which runs as a user would run a downloaded script.
"""

from __future__ import annotations

import ast
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

import potentia as pt

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = sorted((ROOT / "docs" / "examples").glob("plot_*.py"))
#: The examples the issue names, by file.
REQUIRED = {
    "plot_cantilever.py": "the cantilever against Euler–Bernoulli",
    "plot_catenary.py": "a hanging chain against the catenary",
    "plot_kepler.py": "Kepler's orbit and its period",
    "plot_hair.py": "hair falling on a head",
    "plot_headshake.py": "a shaking head",
    "plot_lj_rdf.py": "the Lennard-Jones liquid's radial distribution function",
    "plot_sweep.py": "a sweep plotted from its summary",
    "plot_constraint.py": "your own constraint",
    "plot_check_derivatives.py": "check_derivatives on a term of your own",
    "plot_strand_scaling.py": "the strand solver's scaling",
}
DRAWS = re.compile(r"plt\.subplots\(|plt\.figure\(|animation\.FuncAnimation\(")


def _ids(paths):
    return [p.name for p in paths]


def test_the_gallery_holds_the_examples_the_issue_names():
    names = {p.name for p in EXAMPLES}
    missing = [f"{name} ({what})" for name, what in REQUIRED.items() if name not in names]
    assert not missing, f"missing examples: {missing}"
    assert len(EXAMPLES) >= 10


@pytest.mark.parametrize("path", EXAMPLES, ids=_ids(EXAMPLES))
def test_an_example_has_a_titled_docstring_cells_and_a_figure(path):
    text = path.read_text()
    tree = ast.parse(text)
    doc = ast.get_docstring(tree, clean=False)
    assert doc, f"{path.name}: no module docstring"
    lines = doc.strip("\n").split("\n")
    assert len(lines) >= 4 and set(lines[1]) == {"="} and len(lines[1]) >= len(lines[0]), (
        f"{path.name}: the docstring must open with a title underlined by '=' (got {lines[:2]})"
    )
    assert any(line.strip() for line in lines[2:]), f"{path.name}: the title has no explanation below it"
    cells = text.split("\n# %%\n")[1:]
    assert len(cells) >= 2, f"{path.name}: fewer than two '# %%' cells"
    for cell in cells:
        assert cell.startswith("# "), f"{path.name}: a cell without an rst comment opening it: {cell[:60]!r}"
    assert DRAWS.search(text) and "plt.show()" in text, f"{path.name}: draws no figure or animation"


@pytest.mark.parametrize("path", EXAMPLES, ids=_ids(EXAMPLES))
def test_an_example_uses_public_names_and_asserts_what_it_compares(path):
    tree = ast.parse(path.read_text())
    public = set(pt.__all__)
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id == "pt":
            assert node.attr in public, f"{path.name}:{node.lineno}: pt.{node.attr} is not in potentia.__all__"
        if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("potentia"):
            assert not any(part.startswith("_") for part in node.module.split(".")), (
                f"{path.name}:{node.lineno}: imports from a private module {node.module}"
            )
            assert not any(alias.name.startswith("_") for alias in node.names), (
                f"{path.name}:{node.lineno}: imports a private name from {node.module}"
            )
    assert any(isinstance(node, ast.Assert) for node in ast.walk(tree)), f"{path.name}: asserts nothing it shows"


def test_an_example_runs_as_a_downloaded_script(tmp_path):
    """The catenary example, run in a fresh process outside the repository, prints its comparison and passes."""
    script = ROOT / "docs" / "examples" / "plot_catenary.py"
    env = {**os.environ, "MPLBACKEND": "Agg", "PYTHONPATH": str(ROOT / "src")}
    done = subprocess.run([sys.executable, str(script)], cwd=tmp_path, env=env, capture_output=True, text=True,
                          timeout=120)  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert "from the catenary" in done.stdout
    assert not list(tmp_path.iterdir()), "the example wrote files where it was run"
