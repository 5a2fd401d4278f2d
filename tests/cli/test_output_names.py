"""Output names derived from a scene stay in --out; built-in names are not shadowed by folders."""

from __future__ import annotations

import os

import pytest

from potentia.cli import main

ROPE = "[scene]\nname = {name}\n\n[simulation]\nsteps = 2\nrecord_every = 1\n\n[rope]\npoints = 4\n"


def tree(root):
    return sorted(os.path.relpath(os.path.join(d, f), root) for d, _, files in os.walk(root) for f in files)


@pytest.mark.parametrize(
    "name, why",
    [
        ('"a/b"', "contains '/'"),
        ('"../../etc/passwd"', "contains '/'"),
        ('"ABSOLUTE"', "contains '/'"),
        ('"a\\\\b"', "contains '\\\\'"),
        ('"   "', "it is empty"),
        ('"."', "names a folder"),
        ('".."', "names a folder"),
        ('"tab\\there"', "control character '\\t'"),
        ('"nul\\u0000byte"', "control character '\\x00'"),
        ('"' + "x" * 201 + '"', "longer than 200 bytes"),
    ],
)
def test_a_scene_name_that_is_not_a_plain_file_name_is_refused_and_nothing_is_written(tmp_path, capsys, name, why,
                                                                                       monkeypatch):  # fmt: skip
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    name = name.replace("ABSOLUTE", str(elsewhere / "x"))
    scene = tmp_path / "scene.toml"
    scene.write_text(ROPE.format(name=name))
    monkeypatch.chdir(tmp_path)
    for argv in (["run", str(scene), "--out", "out", "--force"], ["check", str(scene)]):
        capsys.readouterr()
        assert main(argv) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1, err
        assert "scene.toml: [scene] name: name = " in err[0] and "is not a plain file name" in err[0], err[0]
        assert why in err[0], err[0]
    assert tree(tmp_path) == ["scene.toml"]


def test_an_empty_name_is_the_default_the_scene_file_s_name(tmp_path, monkeypatch):
    scene = tmp_path / "scene.toml"
    scene.write_text(ROPE.format(name='""'))
    monkeypatch.chdir(tmp_path)
    assert main(["run", str(scene), "--out", "out", "--no-preview", "--quiet"]) == 0
    assert tree(tmp_path) == ["out/scene.h5", "scene.toml"]


def test_a_name_from_the_scene_file_is_checked_too(tmp_path, capsys, monkeypatch):
    scene = tmp_path / "bad\tname.toml"
    scene.write_text(ROPE.replace("[scene]\nname = {name}\n", ""))
    monkeypatch.chdir(tmp_path)
    assert main(["run", str(scene), "--out", "out"]) == 2
    err = capsys.readouterr().err
    assert "taken from the scene file's name; set [scene] name" in err
    assert not (tmp_path / "out").exists()


def test_a_plain_name_writes_every_output_inside_out(tmp_path, monkeypatch):
    scene = tmp_path / "scene.toml"
    scene.write_text(ROPE.format(name='"my rope (v2)"'))
    monkeypatch.chdir(tmp_path)
    assert main(["run", str(scene), "--out", "out", "--quiet"]) == 0
    assert tree(tmp_path) == ["out/my rope (v2).gif", "out/my rope (v2).h5", "out/my rope (v2)_energy.png",
                              "scene.toml"]  # fmt: skip
    assert main(["export", "out/my rope (v2).h5", "--format", "hair"]) == 0
    assert {p.split("/")[2] for p in tree(tmp_path) if p.startswith("out/my rope (v2)_hair/")} == {
        "my rope (v2)_000000.hair", "my rope (v2)_000001.hair", "my rope (v2)_000002.hair"}  # fmt: skip


def test_a_folder_named_like_a_built_in_scene_does_not_shadow_it(tmp_path, capsys, monkeypatch):
    (tmp_path / "rope").mkdir()  # where people keep their rope models
    (tmp_path / "rope" / "model.hair").write_bytes(b"")
    monkeypatch.chdir(tmp_path)
    assert main(["run", "rope", "--steps", "2", "--out", "out", "--no-preview", "--quiet"]) == 0
    assert (tmp_path / "out" / "rope.h5").exists()
    capsys.readouterr()
    for given in ("rope/", "./rope"):
        assert main(["run", given, "--out", "o2"]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "is a directory, not a scene file" in err[0], err
    assert not (tmp_path / "o2").exists()


def test_a_file_named_like_a_built_in_scene_is_the_file(tmp_path, capsys, monkeypatch):
    (tmp_path / "rope").write_text("[simulation]\nsteps = 1\ngravity = [0.0, 0.0, 0.0]\n\n[cloth]\nnx = 3\nny = 3\n")
    monkeypatch.chdir(tmp_path)
    assert main(["run", "rope", "--out", "out", "--no-preview", "--quiet"]) == 0
    assert "9 particles" in capsys.readouterr().out  # the file's cloth, not the built-in rope
