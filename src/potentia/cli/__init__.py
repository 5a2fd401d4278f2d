"""The ``potentia`` command: run scenes, resume, render, inspect and check them."""

from __future__ import annotations

import argparse
import os
import signal
import sys
import threading
import tomllib
import traceback
import warnings
from pathlib import Path

import numpy as np

from .. import __version__, runs
from .._compile import watch_compilation
from .._text import one_line, unit
from ..diagnostics import check_derivatives
from ..errors import SimulationError
from ..integrators import INTEGRATORS
from ..io import TrajectoryFile, TrajectoryFileError, TrajectoryWriter
from ..io.exports import FORMATS, ExportError, export
from ..io.h5md import PRECISIONS, acquire_lock
from ..runs import Failure, box_text
from ..scenes import Scene, SceneError, builtin_names, builtin_text, load_scene, reference, scene_from_text
from ..simulator import Simulator
from ..viz.viewer import LOOPBACK, MAX_SEGMENTS
from .progress import Progress


class UsageError(ValueError):
    """A mistake on the command line (reported in one line, exit code 2)."""


#: Exit codes, as the README documents them.
EXIT_DONE, EXIT_FAILED, EXIT_BAD_INPUT, EXIT_BUG, EXIT_INTERRUPTED = 0, 1, 2, 70, 130


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, no usage dump
        raise UsageError(f"{self.prog}: {message} (see {self.prog} --help)")


def _formatter(prog):
    return argparse.RawDescriptionHelpFormatter(prog, max_help_position=32)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="potentia",
        formatter_class=_formatter,
        description="Particle systems from potential functions and their exact derivatives.",
        epilog="examples:\n  potentia run                 # the default hair scene into out/\n"
        "  potentia scenes\n  potentia scene rope > my_rope.toml\n  potentia run my_rope.toml --duration 5\n"
        "  potentia info out/rope.h5\n\n'potentia COMMAND --help' describes each command.",
    )
    parser.add_argument("--version", action="version", version=f"potentia {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    def command(name, help, epilog):
        return sub.add_parser(
            name, help=help, description=help, epilog="examples:\n" + epilog, formatter_class=_formatter
        )

    p = command(
        "run",
        "run a scene and write its trajectory, a preview and an energy plot",
        "  potentia run                          # the built-in hair scene\n"
        "  potentia run cloth --duration 1 --out results\n"
        "  potentia run my_scene.toml --dt 0.001 --integrator rk4 --quiet\n"
        "  potentia run rope --pause-at 100 && potentia resume out/rope.h5   # in two halves\n",
    )
    p.add_argument("scene", nargs="?", default="hair", help="a built-in scene name or a .toml file (default: hair)")
    p.add_argument("--out", type=Path, default=Path("out"), help="output folder (default: out)")
    length = p.add_mutually_exclusive_group()
    length.add_argument("--steps", type=int, help="number of steps (replaces the scene's)")
    length.add_argument("--duration", type=float, help="simulated seconds (replaces the scene's)")
    p.add_argument("--dt", type=float, help="time step in seconds")
    p.add_argument("--integrator", choices=list(INTEGRATORS), help="time integrator")
    p.add_argument("--record-every", type=int, help="record a frame every N steps (default: the scene's, else "
                   "60 frames per simulated second)")  # fmt: skip
    p.add_argument("--precision", choices=PRECISIONS, help="store positions and velocities as float64 or float32 "
                   "(half the size; resume stays exact) (default: the scene's, else float64)")  # fmt: skip
    p.add_argument("--seed", type=int, help="seed of the scene's random parts and of checks")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--no-preview", action="store_true", help="write no animation and no energy plot")
    p.add_argument("--force", action="store_true", help="overwrite an existing trajectory file")
    p.add_argument("--pause-at", type=int, metavar="STEP", help="stop after STEP steps as if interrupted; "
                   "'potentia resume' continues")  # fmt: skip

    p = command(
        "resume",
        "continue a run that stopped early, from its last recorded frame",
        "  potentia resume out/hair.h5\n",
    )
    p.add_argument("file", type=Path, help="a trajectory written by 'potentia run'")
    p.add_argument("--pause-at", type=int, metavar="STEP", help="stop again after STEP steps")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--no-preview", action="store_true", help="write no animation and no energy plot")

    p = command(
        "render",
        "draw the animated preview of a trajectory",
        "  potentia render out/cloth.h5                 # out/cloth.gif\n"
        "  potentia render out/cloth.h5 -o cloth.mp4    # needs ffmpeg\n",
    )
    p.add_argument("file", type=Path, help="a trajectory file")
    p.add_argument("-o", "--output", type=Path, help="the .gif or .mp4 to write (default: beside the file)")
    p.add_argument("--frames", type=int, default=120, help="at most this many frames (default: 120)")

    p = command(
        "export",
        "export a trajectory to USD (Blender, Houdini), VTK (ParaView) or .hair files",
        "  potentia export out/hair.h5 --format usd             # out/hair.usdc\n"
        "  potentia export out/cloth.h5 --format vtk --frames ::5 # out/cloth.pvd + out/cloth/*.vtp\n"
        "  potentia export out/hair.h5 --format hair -o frames    # frames/hair_000000.hair ...\n",
    )
    p.add_argument("file", type=Path, help="a trajectory file")
    p.add_argument("--format", required=True, choices=FORMATS, help="usd, vtk or hair")
    p.add_argument("-o", "--output", type=Path, help="the .usd/.usda/.usdc, the .pvd, or the folder of .hair files "
                   "(default: beside the trajectory)")  # fmt: skip
    p.add_argument("--frames", metavar="A:B:STEP", help="frames to export, Python slice rules (default: all)")
    p.add_argument("--width", type=float, help="drawn width of strands and points in metres "
                   "(default: 0.2%% of the scene's extent)")  # fmt: skip
    p.add_argument("--fps", type=float, help="USD: time codes per second (default: the trajectory's frame rate; "
                   "24 for Blender at its default frame rate)")  # fmt: skip
    p.add_argument("--unwrap", action="store_true", help="a periodic box's positions as never wrapped into it, so "
                   "that strands across its faces are drawn whole (default: as stored, in the box)")  # fmt: skip
    p.add_argument("--force", action="store_true", help="replace an existing export")

    p = command(
        "view",
        "show a trajectory in the browser: 3D view, play / pause, frame slider, energy plot",
        "  potentia view out/hair.h5              # prints the address, e.g. http://127.0.0.1:40125\n"
        "  potentia view out/cloth.h5 --port 8080 --open\n",
    )
    p.add_argument("file", type=Path, help="a trajectory file")
    p.add_argument("--port", type=int, default=0, help="port (default: a free one)")
    p.add_argument("--host", help="address to listen on (default: 127.0.0.1, this machine only; another "
                   "address makes the page reachable from the network)")  # fmt: skip
    p.add_argument("--open", action="store_true", help="open the page in the default browser")
    p.add_argument("--max-segments", type=int, default=MAX_SEGMENTS, metavar="N",
                   help=f"draw every k-th strand above N line segments (default: {MAX_SEGMENTS:,})")  # fmt: skip

    p = command("info", "describe a trajectory file", "  potentia info out/hair.h5\n")
    p.add_argument("file", type=Path, help="a trajectory file")

    p = command(
        "check",
        "check every term's derivatives against central differences (exit 1 on a failure)",
        "  potentia check hair\n  potentia check my_scene.toml --seed 3\n",
    )
    p.add_argument("scene", help="a built-in scene name or a .toml file")
    p.add_argument("--seed", type=int, default=0, help="seed of the random perturbation (default: 0)")

    command("scenes", "list the built-in scenes", "  potentia scenes\n")
    p = command(
        "scene",
        "print a built-in scene as TOML, a starting point for your own",
        "  potentia scene rope > my_rope.toml\n  potentia scene --reference   # every key, default and unit\n",
    )
    p.add_argument("name", nargs="?", help="a built-in scene name")
    p.add_argument("--reference", action="store_true", help="list every table and key of the format")
    from .sweep import add_parser as add_sweep

    add_sweep(command)
    return parser


# -- commands -----------------------------------------------------------------------------
def cmd_run(args) -> int:
    overrides = {
        "steps": args.steps, "duration": args.duration, "dt": args.dt, "integrator": args.integrator,
        "record_every": args.record_every, "seed": args.seed, "precision": args.precision,
    }  # fmt: skip
    scene = load_scene(args.scene, overrides)  # validates everything before any output exists
    path = args.out / f"{scene.name}.h5"
    if path.parent != args.out:  # the scene refuses names that are not plain file names
        raise AssertionError(f"the scene name {scene.name!r} leaves the output folder")
    if path.is_dir():
        raise UsageError(f"{path} is a folder; remove it, or choose another --out")
    try:
        args.out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UsageError(f"--out {args.out}: cannot create the folder ({exc.strerror or exc})") from None
    try:
        lock = acquire_lock(path)  # before looking at the file: another run may be about to create it
    except OSError as exc:
        raise UsageError(f"cannot write {path}: {exc.strerror or exc}") from None
    if path.exists() and not args.force:
        lock.release()
        raise UsageError(f"{path} exists; pass --force to overwrite it, or choose another --out")
    try:
        sim, writer = runs.start(scene, path, runs.run_parameters(scene), lock)
    except OSError as exc:
        raise UsageError(f"cannot write {path}: {exc.strerror or exc}") from None
    with sim.stepping():  # the run's threads, set once
        return _record(scene, sim, writer, args)


def cmd_resume(args) -> int:
    if not args.file.is_file():
        TrajectoryFile(args.file)  # says what the path is instead
    try:
        lock = acquire_lock(args.file)  # first: another process may be writing it
    except OSError as exc:
        raise UsageError(f"{args.file}: cannot be opened for writing ({exc.strerror or exc})") from None
    try:
        return _resume(args, lock)
    finally:
        lock.release()  # the writer releases it when it closes; this is for an error before


def _resume(args, lock) -> int:
    with TrajectoryFile(args.file) as f:
        p = f.parameters
        missing = [k for k in ("dt", "steps", "integrator", "record_every", "seed", "scene_dir") if k not in p]
        if missing or not f.scene:
            raise TrajectoryFileError(f"{args.file}: has no run settings to resume from (missing {missing or 'scene'})")
        checkpoint = runs.Checkpoint.read(f)  # exact, also in a float32 file (its float64 checkpoint)
    overrides = {k: p[k] for k in ("dt", "steps", "integrator", "record_every", "seed")}
    scene = scene_from_text(f.scene, label=p.get("scene_label", str(args.file)), base_dir=Path(p["scene_dir"]),
                            overrides=overrides)  # fmt: skip
    sim = checkpoint.simulator(scene)  # first: a scene that no longer builds the file's particles is refused
    step = checkpoint.step
    if step >= scene.steps:
        print(f"{args.file}: already complete ({step} of {scene.steps} steps); nothing to resume")
        return 0
    try:
        writer = runs.reopen(args.file, lock)
    except OSError as exc:
        raise UsageError(f"{args.file}: cannot be opened for writing ({exc.strerror or exc})") from None
    print(f"resuming {args.file} at step {step} of {scene.steps} (t = {sim.time:.6g} {unit(scene.units, 'time')})")
    args.out = args.file.parent
    with sim.stepping():  # the run's threads, set once
        return _record(scene, sim, writer, args)


def _record(scene: Scene, sim: Simulator, writer: TrajectoryWriter, args) -> int:
    """Step to the end, appending a frame every record_every steps and at the last step."""
    s, total, every = scene.system, scene.steps, scene.record_every
    stop = {"signal": None}
    pause = getattr(args, "pause_at", None)
    if pause is not None and pause < 0:
        raise UsageError(f"--pause-at must be >= 0, got {pause}")

    def request_stop(signum, _frame):
        stop["signal"] = signum

    handlers = {sig: signal.signal(sig, request_stop) for sig in (signal.SIGINT, signal.SIGTERM)}
    progress = Progress(total, sim.step_count, scene.dt, enabled=not args.quiet and sys.stderr.isatty(),
                        time_unit=unit(scene.units, "time"))  # fmt: skip
    start_step = sim.step_count
    try:
        while sim.step_count < total and stop["signal"] is None:
            target = min((sim.step_count // every + 1) * every, total)
            while sim.step_count < target and stop["signal"] is None:
                sim.step()
                progress.update(sim.step_count)
                if pause is not None and sim.step_count >= pause:
                    stop["signal"] = "pause"
            if sim.step_count == target:
                try:
                    runs.append(writer, sim)
                except OSError as exc:  # DiskFullError included
                    progress.close()
                    raise runs.write_failed(writer, exc) from None
    except SimulationError as exc:
        progress.close()
        writer.close()
        raise Failure(f"{exc} Frames recorded so far: {writer.frames}, in {writer.path}.") from None
    finally:
        for sig, handler in handlers.items():
            signal.signal(sig, handler)
    progress.close()
    frames = writer.frames
    writer.close()
    steps = sim.step_count - start_step
    energy, seconds = unit(scene.units, "energy"), unit(scene.units, "time")
    timing = progress.timing(steps)  # the stepping and writing, not the preview below; compilation apart
    speed = f"{steps} steps {timing}"
    if stop["signal"] is not None:
        paused = stop["signal"] == "pause"
        name = "paused" if paused else signal.Signals(stop["signal"]).name
        print(f"{name}: stopped at step {sim.step_count} of {total} (t = {sim.time:.6g} {seconds}) after {speed}; "
              f"{writer.path} holds {frames} frames, the last at step {writer.last_step}. Continue with: "
              f"potentia resume {writer.path}", file=sys.stderr)  # fmt: skip
        return 0 if paused else 128 + stop["signal"]
    with TrajectoryFile(writer.path) as f:
        E = f.kinetic_energy + f.potential_energy
    E0 = E[0]
    written = [writer.path]
    if not args.no_preview:
        from ..viz import mp4_available, plot_energy, render_animation

        try:
            written.append(render_animation(writer.path, writer.path.with_suffix(".gif")))
            if mp4_available():
                written.append(render_animation(writer.path, writer.path.with_suffix(".mp4")))
            written.append(plot_energy(writer.path, writer.path.with_name(writer.path.stem + "_energy.png")))
        except OSError as exc:
            raise Failure(
                f"the run is complete in {writer.path}, but its preview could not be written "
                f"({exc.strerror or exc}); draw it later with: potentia render {writer.path}"
            ) from None
    drift = (E[-1] - E0) / abs(E0) if E0 != 0 else float("nan")
    print(f"{scene.name}: {s.n} particles ({int(s.fixed.sum())} fixed), {len(s.terms)} terms: "
          + ", ".join(t.label for t in s.terms))  # fmt: skip
    print(f"  {steps} steps of {scene.dt:.4g} {seconds} with {scene.integrator} {timing}, "
          f"t = {sim.time:.6g} {seconds}")  # fmt: skip
    print(f"  energy {E0:.6g} {energy} -> {E[-1]:.6g} {energy} (relative drift {drift:+.3g})")
    print("  wrote " + ", ".join(str(p) for p in written) + f" ({frames} frames)")
    return 0


def cmd_render(args) -> int:
    from ..viz import render_animation

    out = args.output or args.file.with_suffix(".gif")
    if args.frames < 1:
        raise UsageError("potentia render: --frames must be >= 1")
    TrajectoryFile(args.file).close()  # a clear error for a bad file before drawing
    try:
        render_animation(args.file, out, max_frames=args.frames)
    except TrajectoryFileError:
        raise
    except ValueError as exc:  # a bad output name, or MP4 without ffmpeg
        raise UsageError(str(exc)) from None
    except OSError as exc:
        raise Failure(f"cannot write {out}: {exc.strerror or exc}") from None
    print(f"wrote {out}")
    return 0


def cmd_export(args) -> int:
    try:
        written = export(args.file, args.format, args.output, frames=args.frames, width=args.width, fps=args.fps,
                         force=args.force, unwrap=args.unwrap)  # fmt: skip
    except ExportError as exc:
        raise UsageError(str(exc)) from None
    except OSError as exc:
        raise Failure(f"cannot write the export: {exc.strerror or exc}") from None
    print(f"wrote {written}")
    return 0


def cmd_view(args) -> int:
    from ..viz.viewer import TrajectoryViewer

    if args.max_segments < 1:
        raise UsageError(f"potentia view: --max-segments {args.max_segments} must be >= 1")
    if not 0 <= args.port <= 65535:
        raise UsageError(f"potentia view: --port {args.port} is not a port number (0 … 65535; 0 picks a free one)")
    host = LOOPBACK if args.host is None else args.host
    try:  # a bad file is a TrajectoryFileError, a ValueError
        viewer = TrajectoryViewer(args.file, host=host, port=args.port, max_segments=args.max_segments)
    except ValueError as exc:  # also an address or port this machine cannot listen on
        raise UsageError(str(exc)) from None
    stop = threading.Event()  # Ctrl-C and SIGTERM end the loop below, from the moment the server runs
    previous = {sig: signal.signal(sig, lambda *_: stop.set()) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        if args.host is not None and not _is_loopback(host):
            print(f"potentia view: warning: listening on {host}: the page, and the trajectory it shows, can be "
                  "reached from the network", file=sys.stderr, flush=True)  # fmt: skip
        print(f"potentia view: {args.file} ({viewer.n_frames} frames) at {viewer.url}", flush=True)
        print("  press Ctrl-C to stop", flush=True)
        if args.open:
            import webbrowser

            webbrowser.open(viewer.url)
        while not stop.wait(0.5):
            pass
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        viewer.close()
    print("potentia view: stopped", flush=True)
    return 0


def _is_loopback(host: str) -> bool:
    import ipaddress

    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return host == "localhost"


def cmd_info(args) -> int:
    with TrajectoryFile(args.file) as f:
        p = f.parameters
        energy, seconds, mass = (unit(f.units, q) for q in ("energy", "time", "mass"))
        total = p.get("steps")
        last = int(f.steps[-1]) if f.n_frames else 0
        print(f"{args.file}: potentia trajectory (H5MD), written by potentia {p.get('potentia_version', '?')}")
        print(f"  scene       {p.get('scene_name', '?')} ({p.get('scene_label', '?')})")
        print(f"  particles   {f.n_particles} ({int(f.fixed.sum())} fixed), total mass {f.masses.sum():.6g} {mass}")
        print(f"  integrator  {p.get('integrator', '?')}, dt = {p.get('dt', float('nan')):.6g} {seconds}, "
              f"a frame every {p.get('record_every', '?')} steps")  # fmt: skip
        exact = ", the last frame also in float64 (resume stays exact)" if f.precision != "float64" else ""
        print(f"  precision   positions and velocities stored as {f.precision}{exact}")
        if f.n_frames:
            E = f.kinetic_energy + f.potential_energy
            span = f"steps {int(f.steps[0])}..{last}, t = {f.times[0]:.6g}..{f.times[-1]:.6g} {seconds}"
            print(f"  frames      {f.n_frames}: {span}")
            print(f"  energy      {E[0]:.6g} {energy} -> {E[-1]:.6g} {energy}")
        if f.box is not None:
            kept = "image counts kept per frame" if f.has_images else "no image counts (cannot be unwrapped)"
            print(f"  box         {box_text(f.box)}, {kept}")
        print(f"  connectivity {', '.join(f'{k} {v.shape}' for k, v in f.connectivity.items()) or 'none'}")
        if total is not None and last < total:
            print(f"  incomplete: {last} of {total} steps; continue with: potentia resume {args.file}")
        else:
            print(f"  complete: {last} steps")
    return 0


def cmd_check(args) -> int:
    scene = load_scene(args.scene, {"seed": args.seed})  # validates the seed with the scene's
    s = scene.system
    rng = np.random.default_rng(scene.seed)
    extent = float(np.ptp(s.x, axis=0).max()) or 1.0
    perturbed = s.x + 1e-3 * extent * rng.standard_normal(s.x.shape)
    velocities = 0.1 * rng.standard_normal(s.x.shape)
    velocities[s.fixed] = 0.0
    ok, failed = True, []
    for title, x, v in (("initial state", None, None), ("perturbed state", perturbed, velocities)):
        try:
            report = check_derivatives(s, x=x, v=v, seed=scene.seed)
        except ValueError as exc:  # a term that cannot be evaluated at all there (an overflowing constant)
            raise Failure(f"{scene.name}, {title}: the derivatives cannot be checked: {exc}") from None
        print(f"{scene.name}, {title}:")
        print("  " + str(report).replace("\n", "\n  "))
        ok &= report.ok
        failed += [f"{r.term} ({title})" for r in report.rows if not r.ok]
    print("all terms pass" if ok else "some terms FAIL")
    if not ok:
        raise Failure(f"{scene.name}: derivative check failed for {', '.join(failed)}; the report is above")
    return 0


def cmd_scenes(args) -> int:
    for name in builtin_names():
        description = tomllib.loads(builtin_text(name)).get("scene", {}).get("description", "")
        print(f"{name:<12} {description}")
    return 0


def cmd_scene(args) -> int:
    if args.reference:
        print(reference())
        return 0
    if not args.name:
        raise UsageError("potentia scene: name a built-in scene (see potentia scenes), or pass --reference")
    sys.stdout.write(builtin_text(args.name))
    return 0


def cmd_sweep(args) -> int:
    from .sweep import cmd_sweep as sweep

    return sweep(args)


COMMANDS = {
    "run": cmd_run, "resume": cmd_resume, "render": cmd_render, "export": cmd_export, "view": cmd_view,
    "info": cmd_info,
    "check": cmd_check, "scenes": cmd_scenes, "scene": cmd_scene, "sweep": cmd_sweep,
}  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``potentia`` console script; returns the exit code."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        if args.command is None:
            parser.print_help()
            return 0
        watch_compilation(sys.stderr if sys.stderr.isatty() else None)  # says so once when kernels compile
        with np.errstate(all="ignore"), warnings.catch_warnings():
            # Floating-point trouble in the user's numbers shows up as the non-finite values that
            # validation and the simulator report in one line; NumPy's warnings would only add lines.
            warnings.simplefilter("ignore", RuntimeWarning)
            return COMMANDS[args.command](args)
    except (UsageError, SceneError, TrajectoryFileError) as exc:
        print(f"potentia: error: {one_line(exc)}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except Failure as exc:
        print(f"potentia: error: {one_line(exc)}", file=sys.stderr)
        return EXIT_FAILED
    except MemoryError:
        print("potentia: error: out of memory: the scene or file needs more memory than this machine has",
              file=sys.stderr)  # fmt: skip
        return EXIT_FAILED
    except KeyboardInterrupt:
        print("potentia: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:  # the reader of the output went away (potentia info ... | head)
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_DONE
    except Exception:
        traceback.print_exc()
        print(
            "potentia: this is a bug in potentia, not a mistake in your input. Please report it with the "
            "command you ran and the traceback above.",
            file=sys.stderr,
        )
        return EXIT_BUG


if __name__ == "__main__":
    sys.exit(main())
