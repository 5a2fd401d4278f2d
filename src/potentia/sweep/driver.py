"""Running a sweep: members submitted to Dask, followed to the end, summarised.

The sweep itself holds no state that a rerun needs: each member's folder does (its trajectory, and
``result.json`` once it is complete), so running the same sweep again skips the complete members and
resumes the others from their files. A member a killed worker was running is given to another worker
by Dask, and continues from its file there.
"""

from __future__ import annotations

import dataclasses
import os
import secrets
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

from ..io.atomic import fresh_sibling
from ..scenes import Scene, load_scene, scene_from_text
from . import summary
from .cluster import check, client_for, dashboard, host_threads, require, running
from .members import Member, SweepError, expand

if TYPE_CHECKING:
    import pandas

#: After Ctrl-C, how long (s) the members running are given to close their files at a frame.
STOP_GRACE = 10.0
#: The keys that set a run's length, which --steps and --duration set for every member.
_LENGTH_KEYS = ("simulation.steps", "simulation.duration")


def _writable(out: Path) -> Path:
    """``out`` as an absolute folder this process can write (created if needed); SweepError if not."""
    out = Path(out).absolute()
    try:
        out.mkdir(parents=True, exist_ok=True)
        fresh_sibling(out / "probe").unlink()
    except OSError as exc:
        raise SweepError(f"--out {out}: cannot write there ({exc.strerror or exc}); the sweep's folder must be "
                         "writable by this process and by every worker") from None  # fmt: skip
    return out


def _base(scene, settings: dict) -> Scene:
    """The base scene, built once with the run settings, so that they are checked before anything runs."""
    if isinstance(scene, Scene):
        return scene_from_text(scene.text, scene.label, scene.base_dir, overrides=settings)
    return load_scene(scene, settings)


def _failure_row(future) -> dict:
    """The row of a member whose task ended in an exception (a worker that kept dying, a bug)."""
    try:
        exc = future.exception(timeout=5)
    except Exception as err:  # the cluster went away: the member is not known to be done
        return {"status": "pending", "reason": f"the cluster lost the member ({type(err).__name__})"}
    if exc is None:  # it finished, but its row could not be fetched
        return {"status": "pending", "reason": "its result was lost with its worker; the sweep run again reports it"}
    if type(exc).__name__ == "KilledWorker":
        reason = ("its worker died each time it ran it (Dask's KilledWorker: out of memory, or a crash); "
                  "running the sweep again continues it from its file")  # fmt: skip
    else:
        reason = " ".join(f"{type(exc).__name__}: {exc}".split())
    return {"status": "failed", "reason": reason}


def _row(future) -> dict:
    """The row a member's task returned, or the failure it ended in."""
    if future.status == "finished":
        try:
            return future.result(timeout=30)
        except Exception:  # the result could not be fetched (the worker holding it died)
            pass
    return _failure_row(future)


def _follow(client, futures: dict, rows: dict, progress) -> None:
    """Wait for every future, filling ``rows`` as members finish and redrawing the progress bar."""
    pending = dict(futures)
    keys = {f.key for f in pending}
    polled = 0.0
    count = 0
    while pending:
        for future in [f for f in pending if f.done()]:
            name = pending.pop(future).member.name
            keys.discard(future.key)
            rows[name] = _row(future)
        now = time.perf_counter()
        if progress.enabled and now - polled > 0.5:
            polled, count = now, running(client, {str(k) for k in keys})
        done = sum(r.get("status") == "done" for r in rows.values())
        progress.update(done, len(rows) - done, min(count, len(pending)))
        if pending:
            time.sleep(0.05)


def _stop(client, futures: dict, rows: dict, stop_file: Path) -> None:
    """After Ctrl-C: ask the running members to stop at their next frame, and collect what they return.

    Members still queued are cancelled; the running ones get :data:`STOP_GRACE` seconds to close their
    files. A second Ctrl-C stops waiting (those members are then killed with their workers, and resume
    from their files all the same).
    """
    try:
        stop_file.touch()
    except OSError:
        pass
    end = time.monotonic() + STOP_GRACE
    try:
        active = _processing(client)
        for future in futures:
            if not future.done() and str(future.key) not in active:
                future.cancel()
        while time.monotonic() < end:
            active = _processing(client)
            if not any(not f.done() and str(f.key) in active for f in futures):
                break
            time.sleep(0.1)
    except KeyboardInterrupt:
        pass
    for future, run in futures.items():
        if future.status == "finished" and run.member.name not in rows:
            rows[run.member.name] = _row(future)


def _processing(client) -> set[str]:
    """The keys the workers hold now (running, or about to)."""
    try:
        return {str(k) for tasks in client.processing().values() for k in tasks}
    except (OSError, TimeoutError):
        return set()


def sweep(scene, vary: dict | None = None, seeds: int = 1, out: str | os.PathLike = "sweep", client=None,
          zip: bool = False, *, steps: int | None = None, duration: float | None = None, workers: int | None = None,
          scheduler: str | None = None, preview: bool = True, progress: bool | None = None,
          echo: Callable[[str], None] | None = None) -> pandas.DataFrame:  # fmt: skip
    """Run a scene many times, varying some of its keys and seeds, on a Dask cluster; one row per member.

    Each member is an ordinary run that writes ``out/<member>/<scene>.h5`` (see
    :func:`~potentia.sweep.members.member_name`), with its overrides and seed under ``/parameters``.
    Running the same sweep again skips complete members and resumes the others from their files.

    Parameters
    ----------
    scene : str, Path or Scene
        A built-in scene's name, a scene file, or a loaded :class:`~potentia.scenes.Scene`.
    vary : dict of str -> list, optional
        Dotted keys of the scene (``"rope.stiffness"``, ``"simulation.dt"``, ``"terms.0.stiffness"``) and the
        values each takes. Every combination is a member, or with ``zip`` the values paired in order.
    seeds : int, default 1
        Each point runs with ``[simulation] seed`` = 0 … seeds − 1.
    out : str or Path, default "sweep"
        The sweep's folder, which every worker must be able to write (a shared file system on a cluster).
    client : distributed.Client, optional
        A client of your own, used as it is. Without it, ``scheduler`` or a LocalCluster of ``workers``.
    zip : bool, default False
        Pair the values of the keys element by element instead of forming their grid.
    steps : int, optional
        The number of steps of every member's run (replacing the scene's length).
    duration : float, optional
        The simulated time of every member's run (s), replacing the scene's length; give ``steps``
        or ``duration``, not both.
    workers : int, optional
        Worker processes of the LocalCluster started when no client or scheduler is given (default: one per core).
    scheduler : str, optional
        The address of a running Dask scheduler, ``tcp://HOST:PORT``.
    preview : bool, default True
        Draw each member's animation and energy plot, as ``potentia run`` does.
    progress : bool, optional
        Draw a progress bar over the members on stderr (default: when stderr is a terminal).
    echo : callable, optional
        Called with lines for the user (the dashboard's address); default: printed on stderr with the progress bar.

    Returns
    -------
    pandas.DataFrame
        The summary (:mod:`potentia.sweep.summary`), also written as ``out/summary.csv`` and ``out/summary.parquet``.

    Raises
    ------
    SweepError
        For bad input: an unknown key (with the closest valid one), a bad value list, --zip with unequal
        lengths, seeds < 1, a folder that cannot be written, an unreachable scheduler. Nothing has run then.
    SceneError
        When the base scene cannot be built.
    """
    require()
    check(client, scheduler, workers)
    from .progress import MemberProgress  # these import the command line, which imports potentia whole
    from .run import MemberRun, read_result, run_member

    if steps is not None and duration is not None:
        raise SweepError("give either steps or duration, not both")
    settings = {k: v for k, v in (("steps", steps), ("duration", duration)) if v is not None}
    vary = dict(vary or {})
    clash = [k for k in vary if k in _LENGTH_KEYS and settings]
    if clash:
        raise SweepError(f"{clash[0]} is varied, and --steps/--duration sets it for every member: give one of them")
    base = _base(scene, settings)
    members = expand(base.text, base.label, vary, seeds, zip)
    out = _writable(Path(out))
    stop_file = out / f".stop-{secrets.token_hex(6)}"
    runs = [MemberRun(m, str(out), base.label, str(base.base_dir), settings, preview, str(stop_file)) for m in members]
    rows = {}
    for run in runs:
        previous = read_result(run)
        if previous is not None:
            rows[run.member.name] = {**previous, "wall_time": previous.get("wall_time", float("nan"))}
    show = sys.stderr.isatty() if progress is None else progress
    if echo is None:
        echo = (lambda line: print(line, file=sys.stderr, flush=True)) if show else (lambda line: None)
    bar = MemberProgress(len(runs), len(rows), show)
    todo = [run for run in runs if run.member.name not in rows]
    futures: dict = {}
    try:
        if todo:
            with client_for(client, scheduler, workers) as c:
                link = dashboard(c)
                if link:
                    echo(f"dashboard: {link}")
                tag = stop_file.name.removeprefix(".stop-")
                shared = host_threads(c)
                todo = [dataclasses.replace(run, host_threads=shared) for run in todo]
                futures = {c.submit(run_member, run, key=f"potentia-sweep-{tag}-{run.member.name}", pure=False): run
                           for run in todo}  # fmt: skip
                bar.start()
                try:
                    _follow(c, futures, rows, bar)
                except KeyboardInterrupt:
                    _stop(c, futures, rows, stop_file)
                    raise
    except BaseException:
        bar.close()
        if futures:  # members ran: the summary says which are done (bad input or no cluster: nothing written)
            _summarise(members, vary, rows, out)
        raise
    finally:
        stop_file.unlink(missing_ok=True)
    bar.close()
    return _summarise(members, vary, rows, out)


def _summarise(members: list[Member], vary: dict, rows: dict, out: Path):
    """The summary table of every member (pending where no row came back), written into ``out``."""
    ordered = []
    for m in members:
        row = dict(rows.get(m.name) or {"status": "pending", "reason": "not run to the end (the sweep stopped)"})
        if row.get("status") == "stopped":
            row["status"] = "pending"
        row["member"] = m.name
        ordered.append(row)
    df = summary.table(list(vary), [m.overrides for m in members], [m.seed for m in members], ordered)
    try:
        summary.write(df, out)
    except OSError as exc:
        raise SweepError(f"cannot write the summary in {out}: {exc.strerror or exc}") from None
    return df
