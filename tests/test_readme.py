"""The README's Python examples run as written."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"
BLOCKS = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)


@pytest.mark.parametrize("code", BLOCKS, ids=[f"block{i}" for i in range(len(BLOCKS))])
def test_readme_example_runs(code, capsys):
    exec(compile(code, str(README), "exec"), {})
    assert "FAIL" not in capsys.readouterr().out


def test_readme_has_examples():
    assert len(BLOCKS) >= 2


TOML = re.findall(r"```toml\n(.*?)```", README.read_text(), flags=re.S)


@pytest.mark.parametrize("text", TOML, ids=[f"toml{i}" for i in range(len(TOML))])
def test_readme_scenes_build(text, tmp_path):
    """The README's scene examples load; the .hair one with a generated model beside it."""
    from hair_models import curly_strands

    from potentia.io import write_hair
    from potentia.scenes import load_scene

    write_hair(tmp_path / "model.hair", curly_strands())
    (tmp_path / "scene.toml").write_text(text)
    scene = load_scene(tmp_path / "scene.toml")
    assert scene.system.n > 0 and scene.steps > 0


def test_readme_has_a_scene_example():
    assert TOML
