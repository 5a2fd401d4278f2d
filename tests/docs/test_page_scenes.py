"""The scenes the site's pages show (``.. code-block:: toml``) load, the .hair one with a generated model beside it."""

from __future__ import annotations

import re
import textwrap
from pathlib import Path

import pytest

DOCS = Path(__file__).resolve().parents[2] / "docs"
BLOCK = re.compile(r"^\.\. code-block:: toml\n\n((?:(?:   .*)?\n)+)", flags=re.M)
SCENES = [(page.relative_to(DOCS), textwrap.dedent(text)) for page in sorted(DOCS.rglob("*.rst"))
          if "_build" not in page.parts for text in BLOCK.findall(page.read_text())]  # fmt: skip


def test_the_pages_show_scenes():
    assert SCENES


@pytest.mark.parametrize(("page", "text"), SCENES, ids=[f"{p}:{i}" for i, (p, _) in enumerate(SCENES)])
def test_a_scene_of_the_pages_builds(page, text, tmp_path):
    from hair_models import curly_strands

    from potentia.io import write_hair
    from potentia.scenes import load_scene

    write_hair(tmp_path / "model.hair", curly_strands())
    (tmp_path / "scene.toml").write_text(text)
    scene = load_scene(tmp_path / "scene.toml")
    assert scene.system.n > 0 and scene.steps > 0
