"""One member of a sweep, run on a Dask worker: an ordinary run, resumed from its file when it has one.

:func:`run_member` is the task a sweep submits for each member. It writes ``OUT/<member>/<scene>.h5``
as ``potentia run`` does (the same writer, frames, parameters and previews), with the member's overrides
and seed under ``/parameters`` as well, and continues a file an earlier attempt left (a killed worker, an
interrupted sweep) from its last frame as ``potentia resume`` does, so a resumed member is the same, bit
for bit, as one that ran without a stop. Whatever goes wrong with the member itself (a bad value, a step
that blows up, a full disk) is returned as a failed result with its one-line reason; the sweep goes on.
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import numba
import numpy as np

from .._text import one_line
from ..errors import SimulationError
from ..io import TrajectoryFile, TrajectoryFileError, TrajectoryWriter
from ..io.atomic import replacing
from ..runs import Failure, append, resume_or_begin, run_parameters, write_failed
from ..scenes import Scene, SceneError, scene_from_text
from ..simulator import Simulator
from .members import Member
from .summary import METRICS, file_stretch, max_stretch, metrics

#: The record of a member's last attempt, beside its trajectory.
RESULT = "result.json"
#: A member looks for the sweep's stop file at most this often (s).
STOP_POLL = 0.25


@dataclass(frozen=True)
class MemberRun:
    """What a worker needs to run one member (plain data, sent to the worker).

    Attributes
    ----------
    member : Member
    out : str
        The sweep's folder; the member writes ``out/<member.name>/``.
    label, base_dir : str
        The base scene's label (for messages and its name) and the folder its relative files are in.
    settings : dict
        ``steps`` or ``duration`` from the command line (None: the scene's).
    preview : bool
        Draw the animation and the energy plot, as ``potentia run`` does.
    stop_file : str or None
        A file whose appearance asks the member to stop at its next frame (the sweep was interrupted).
    host_threads : dict
        The Dask threads of all the workers on each host (by address), which share its cores.
    """

    member: Member
    out: str
    label: str
    base_dir: str
    settings: dict = field(default_factory=dict)
    preview: bool = True
    stop_file: str | None = None
    host_threads: dict = field(default_factory=dict)

    @property
    def folder(self) -> Path:
        return Path(self.out) / self.member.name

    @property
    def fingerprint(self) -> str:
        """What makes two attempts the same member: its scene and run settings."""
        return json.dumps([self.member.text, self.settings], sort_keys=True)


def _worker() -> str:
    try:
        from distributed import get_worker

        return get_worker().address
    except (ImportError, ValueError):
        return f"local (pid {os.getpid()})"


def _threads(run: MemberRun, worker: str) -> int:
    """The Numba threads a member may use: its share of the host's cores among the Dask threads running there.

    Every worker process has a Numba thread pool as large as the machine; two members whose pools
    both spin on the same cores slow each other down severalfold (measured: 9.4 s instead of 1.9 s for two
    rope members on two workers of a two-core machine). A member never uses more than its share.
    """
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        cores = os.cpu_count() or 1
    host = worker.rpartition("://")[2].rpartition(":")[0].strip("[]")
    sharing = run.host_threads.get(host) or 1
    return max(1, min(cores // sharing, numba.config.NUMBA_NUM_THREADS))


def read_result(run: MemberRun) -> dict | None:
    """The member's result from an earlier attempt if it completed that member as it is now, else None."""
    try:
        result = json.loads((run.folder / RESULT).read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(result, dict) or result.get("fingerprint") != run.fingerprint or result.get("status") != "done":
        return None
    if not (run.folder / str(result.get("file", ""))).is_file():
        return None
    return result


def _write_result(run: MemberRun, result: dict) -> None:
    with replacing(run.folder / RESULT) as tmp:
        tmp.write_text(json.dumps({**result, "fingerprint": run.fingerprint}, indent=1, default=float))


def run_member(run: MemberRun) -> dict:
    """Run (or continue, or just report) one member; returns its row of the summary.

    The row has ``member``, ``status`` ("done", "failed", or "stopped" when the sweep asked it to stop),
    ``reason`` (one line, empty when done), ``steps`` and ``time`` reached, ``wall_time`` of this attempt,
    ``worker``, ``resumed_from`` (the step it continued from, 0 for a fresh run) and the metrics of
    :data:`~potentia.sweep.summary.METRICS`.
    """
    t0 = time.perf_counter()
    row = {"member": run.member.name, "status": "failed", "reason": "", "steps": 0, "time": 0.0,
           "wall_time": 0.0, "worker": _worker(), "resumed_from": 0, "file": ""}  # fmt: skip
    row.update(dict.fromkeys(METRICS, float("nan")))
    threads = numba.get_num_threads()
    try:
        numba.set_num_threads(_threads(run, row["worker"]))
        with np.errstate(all="ignore"):
            row.update(_run(run, row))
    except (Failure, SceneError, TrajectoryFileError, SimulationError) as exc:
        row["reason"] = one_line(exc)
        _reached(run, row)
    except OSError as exc:
        row["reason"] = one_line(f"{exc.filename or run.folder}: {exc.strerror or exc}")
        _reached(run, row)
    except MemoryError:
        row["reason"] = "out of memory: the member needs more memory than its worker has"
    finally:
        numba.set_num_threads(threads)
    row["wall_time"] = time.perf_counter() - t0
    if row["status"] != "stopped":
        try:
            _write_result(run, row)
        except OSError:
            pass  # the row still reaches the summary; a later sweep runs the member again
    return row


def _reached(run: MemberRun, row: dict) -> None:
    """The step and time of the last frame a failed member's file holds, into its row."""
    if not row["file"]:
        return
    try:
        with TrajectoryFile(run.folder / row["file"]) as f:
            if f.n_frames:
                row["steps"], row["time"] = int(f.steps[-1]), float(f.times[-1])
    except (TrajectoryFileError, OSError):
        pass


def _scene(run: MemberRun) -> Scene:
    return scene_from_text(run.member.text, label=run.label, base_dir=Path(run.base_dir), overrides=run.settings)


def _parameters(scene: Scene, run: MemberRun) -> dict:
    """``potentia run``'s run settings, and the member's name and overrides."""
    return run_parameters(scene, sweep_member=run.member.name, sweep_overrides=run.member.description)


def _run(run: MemberRun, row: dict) -> dict:
    if run.stop_file and os.path.exists(run.stop_file):  # started after Ctrl-C: leave it for the next sweep
        return {"status": "stopped", "reason": "the sweep was interrupted"}
    scene = _scene(run)  # a bad value of this member is a SceneError: the member fails, in one line
    folder = run.folder
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{scene.name}.h5"
    row["file"] = path.name
    # locked first: another attempt at this member may still be writing it; a file an earlier attempt
    # left is continued as `potentia resume` continues it, with its frames' largest stretch
    started = resume_or_begin(scene, path, _parameters(scene, run), inspect=lambda f: file_stretch(scene, f))
    if started.complete:  # only the summary is missing
        return {"status": "done", **_report(scene, path, started.found)}
    sim, writer, resumed_from = started.sim, started.writer, started.step
    stretch = max_stretch(scene, scene.system.x) if started.found is None else started.found
    stopped, stretch = _record(scene, sim, writer, run.stop_file, stretch)
    end = {"steps": sim.step_count, "time": sim.time, "resumed_from": resumed_from}
    if stopped:
        return {"status": "stopped", "reason": "the sweep was interrupted", **end}
    if run.preview:
        _previews(path)
    s = scene.system
    return {"status": "done", **end, **metrics(s.x, s.kinetic_energy(), s.potential_energy(), stretch)}


def _record(scene: Scene, sim: Simulator, writer: TrajectoryWriter, stop_file: str | None,
            stretch: float) -> tuple[bool, float]:  # fmt: skip
    """Step to the end, a frame every record_every steps and at the last; closes the writer.

    Returns whether the sweep's stop file stopped it, and the largest spring stretch of the frames,
    ``stretch`` and those recorded here. The frames are those of ``potentia run`` (the same steps, in the
    same chunks of the integrator). Dask runs members in worker threads, where no signal handler can be
    set: a member stops between frames when the sweep's stop file appears, and a killed worker leaves the
    file as a killed run does.
    """
    total, every = scene.steps, scene.record_every
    polled = -float("inf")  # look once before the first step: a member started after Ctrl-C stops at once
    try:
        while sim.step_count < total:
            if stop_file and time.perf_counter() - polled >= STOP_POLL:
                polled = time.perf_counter()
                if os.path.exists(stop_file):
                    writer.close()
                    return True, stretch
            target = min((sim.step_count // every + 1) * every, total)
            sim.step(target - sim.step_count)
            try:
                append(writer, sim)
            except OSError as exc:  # DiskFullError included
                raise write_failed(writer, exc) from None
            stretch = float(np.fmax(stretch, max_stretch(scene, sim.system.x)))
    except SimulationError as exc:
        writer.close()
        raise Failure(f"{exc} Frames recorded so far: {writer.frames}, in {writer.path}.") from None
    except BaseException:
        writer.close()
        raise
    writer.close()
    return False, stretch


def _previews(path: Path) -> None:
    """The animation (and MP4) and the energy plot of ``potentia run``."""
    from ..viz import mp4_available, plot_energy, render_animation

    try:
        render_animation(path, path.with_suffix(".gif"))
        if mp4_available():
            render_animation(path, path.with_suffix(".mp4"))
        plot_energy(path, path.with_name(path.stem + "_energy.png"))
    except OSError as exc:
        raise Failure(
            f"the run is complete in {path}, but its preview could not be written "
            f"({exc.strerror or exc}); draw it later with: potentia render {path}"
        ) from None


def _report(scene: Scene, path: Path, stretch: float) -> dict:
    """The end of a member whose file is complete already (a worker died after its last frame).

    ``stretch``: the largest spring stretch over the file's frames (:func:`~.summary.file_stretch`).
    """
    with TrajectoryFile(path) as f:
        x, _ = f.frame(-1)
        found = metrics(x, f.kinetic_energy[-1], f.potential_energy[-1], stretch)
        return {"steps": int(f.steps[-1]), "time": float(f.times[-1]), **found}
