"""Imports flow one way: the terms (and the motion they share with the system) import nothing above them.

The system imports the terms (``Term``, the kernels); a term may name the system in a type hint, under
``if TYPE_CHECKING:``, but never imports it, or anything that imports it, when it runs.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import potentia

SRC = Path(potentia.__file__).parent
#: The modules above the terms: the system and everything built on it.
ABOVE = (
    "system",
    "simulator",
    "integrators",
    "io",
    "scenes",
    "cli",
    "runs",
    "sweep",
    "viz",
    "diagnostics",
    "conformance",
    "warmup",
)
LOWER = sorted([*(SRC / "terms").glob("*.py"), SRC / "motion.py", SRC / "assembly.py", SRC / "_validate.py"])


def _runtime_imports(path: Path, src: Path = SRC) -> list[tuple[int, str]]:
    """(line, absolute module) of every import in ``path`` that runs: all but those under ``if TYPE_CHECKING:``.

    ``src`` is the package's folder (``potentia/``); relative imports are resolved from it.
    """
    package = path.parent.relative_to(src.parent).parts  # ("potentia", "terms") or ("potentia",)
    found: list[tuple[int, str]] = []

    def visit(node: ast.AST) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.If) and "TYPE_CHECKING" in ast.unparse(child.test):
                for other in child.orelse:
                    visit(other)
                continue
            if isinstance(child, ast.ImportFrom):
                base = package[: len(package) - child.level + 1] if child.level else ()
                module = ".".join([*base, *(child.module.split(".") if child.module else [])])
                names = [module] if child.module else [f"{module}.{a.name}" for a in child.names]
                found.extend((child.lineno, name) for name in names)
            elif isinstance(child, ast.Import):
                found.extend((child.lineno, a.name) for a in child.names)
            visit(child)

    visit(ast.parse(path.read_text()))
    return found


@pytest.mark.parametrize("path", LOWER, ids=lambda p: p.relative_to(SRC).as_posix())
def test_a_term_imports_nothing_above_it_when_it_runs(path):
    for line, module in _runtime_imports(path):
        parts = module.split(".")
        if parts[0] == "potentia":
            assert len(parts) < 2 or parts[1] not in ABOVE, f"{path.name}:{line} imports {module}"


def test_the_check_sees_an_import_of_the_system_and_spares_one_under_type_checking(tmp_path):
    terms = tmp_path / "potentia" / "terms"
    terms.mkdir(parents=True)
    bad = terms / "bad.py"
    bad.write_text("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from ..system import A\n"
                   "def f():\n    from ..system import ParticleSystem\n")  # fmt: skip
    assert _runtime_imports(bad, tmp_path / "potentia") == [(1, "typing"), (5, "potentia.system")]
