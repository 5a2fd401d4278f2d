"""What a run leaves behind and says: no user name in its file unless asked, each warning once in one line,
and a clear line where the platform lacks a POSIX part (file locks, file-size limits)."""

from __future__ import annotations

import subprocess
import sys
import textwrap
import warnings

import h5py
import numpy as np

import potentia as pt
from potentia.cli import main
from potentia.cli.common import shown_warnings
from potentia.io.h5md import ANONYMOUS

RUN = ["--steps", "2", "--no-preview", "--quiet"]


def test_run_records_an_author_only_when_asked(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("USER", "zq_user_name_xq")
    assert main(["run", "rope", *RUN, "--out", str(tmp_path / "a")]) == 0
    assert main(["run", "rope", *RUN, "--out", str(tmp_path / "b"), "--author", "Ada Lovelace"]) == 0
    with h5py.File(tmp_path / "a" / "rope.h5", "r") as f:
        assert f["h5md/author"].attrs["name"] == ANONYMOUS
    assert b"zq_user_name_xq" not in (tmp_path / "a" / "rope.h5").read_bytes()
    with h5py.File(tmp_path / "b" / "rope.h5", "r") as f:
        assert f["h5md/author"].attrs["name"] == "Ada Lovelace"
    capsys.readouterr()
    assert main(["run", "rope", *RUN, "--out", str(tmp_path / "c"), "--author", ""]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "argument --author: author must be a name" in err
    assert not (tmp_path / "c").exists()


class Leash(pt.Term):
    """A user's term (not one of potentia's classes): U = k |p_i − p_j|² / 2 between two particles."""

    def __init__(self, i: int, j: int, k: float):
        self.i, self.j, self.k = i, j, k

    def energy(self, x, v):
        return 0.5 * self.k * float(np.sum((x[self.i] - x[self.j]) ** 2))

    def add_forces(self, x, v, f):
        pull = self.k * (x[self.i] - x[self.j])
        f[self.i] -= pull
        f[self.j] += pull

    def add_jacobians(self, x, v, jac, definite):
        jac.add_pair_blocks(np.array([[self.i, self.j]]), dfdx=-self.k * np.eye(3)[None])


def test_the_strand_solvers_fallback_warning_reaches_the_user_once_in_one_line(tmp_path, monkeypatch, capsys):
    """A hair scene with a user's term that ties two strands together is not strand-shaped: the implicit
    step falls back to the general solve and says so, once, however many steps take the general path."""
    import potentia.cli.run as command

    load_scene = command.load_scene

    def with_a_tether(name, overrides):
        scene = load_scene(name, overrides)
        scene.system.add(Leash(1, scene.system.n - 1, 1e-3))  # the first strand to the last
        return scene

    monkeypatch.setattr(command, "load_scene", with_a_tether)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # whatever the caller's filters, the CLI shows its warnings itself
        assert main(["run", "hair", "--steps", "3", "--record-every", "1", "--out", str(tmp_path), "--no-preview",
                     "--quiet"]) == 0  # fmt: skip
    err = capsys.readouterr().err.splitlines()
    shown = [line for line in err if "strand solver does not apply" in line]
    assert len(shown) == 1, err
    assert shown[0].startswith("potentia: warning: ImplicitEuler: the strand solver does not apply (Leash element 0")
    assert shown[0].endswith("using the general sparse solve")
    assert err == shown  # nothing else on stderr (a quiet run)


def test_a_warning_is_shown_once_as_one_line_however_often_and_wherever_it_is_raised(capsys):
    def somewhere_else():
        warnings.warn("the same\nthing", UserWarning, stacklevel=1)

    with shown_warnings():
        for _ in range(3):
            warnings.warn("the same\nthing", RuntimeWarning, stacklevel=1)
        somewhere_else()
        warnings.warn("another thing", RuntimeWarning, stacklevel=1)
        warnings.warn("old API", DeprecationWarning, stacklevel=1)  # for developers: hidden, as Python hides it
    assert capsys.readouterr().err.splitlines() == ["potentia: warning: the same thing",
                                                    "potentia: warning: another thing"]  # fmt: skip


def test_without_fcntl_and_resource_potentia_imports_and_writing_says_what_is_missing(tmp_path):
    """As on a platform without POSIX's modules (Windows): importing, reading and the room check work;
    taking a trajectory's lock, and so ``potentia run``, fails in one line that names fcntl."""
    assert main(["run", "rope", *RUN, "--out", str(tmp_path)]) == 0
    script = textwrap.dedent(f"""
        import sys
        sys.modules["fcntl"] = sys.modules["resource"] = None  # import fcntl, import resource: ImportError
        import potentia
        from pathlib import Path
        from potentia.cli import main
        from potentia.io.h5md import TrajectoryFile, room_left
        from potentia.io.lock import LockUnavailableError, WriterLock
        with TrajectoryFile({str(tmp_path / "rope.h5")!r}) as f:
            assert f.n_frames == 2  # steps 0 and 2
        room, limit = room_left(Path({str(tmp_path)!r}), 0)
        assert room > 0 and "free space" in limit
        try:
            WriterLock(Path({str(tmp_path)!r}) / "t.h5")
        except LockUnavailableError as exc:
            assert "fcntl" in str(exc), exc
        else:
            raise AssertionError("took a lock without fcntl")
        sys.exit(main(["run", "rope", "--steps", "2", "--no-preview", "--quiet", "--out", {str(tmp_path / "w")!r}]))
    """)
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300)
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in result.stderr, result.stderr
    assert lines[0].startswith("potentia: error: cannot write") and "fcntl" in lines[0]
    assert not (tmp_path / "w" / "rope.h5").exists()
