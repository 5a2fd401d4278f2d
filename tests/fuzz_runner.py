"""Run ``potentia`` command lines fast and in isolation, for the fuzz tests (``tests/fuzz/``).

A fresh ``python -m potentia`` costs about a second of imports, and calling
``potentia.cli.main`` inside pytest would let a crash in HDF5 or a kernel kill
pytest. So a *worker* process imports potentia (and the optional exporters and
the viewer) once, and forks one child per command line: the child points its
stdin at /dev/null and its stdout / stderr at files, moves into the case's
folder, runs ``potentia.cli.main(argv)`` and ends the way the console script
does (non-daemon threads are joined and atexit handlers run, so a hang at exit
shows as a timeout; the slow teardown of every module is skipped). The worker
reports exit codes, deaths by a signal and timeouts (it kills the child's whole
process group). Children get no core dumps, at most 4 GiB more address space
than the worker (an absurd size fails with MemoryError rather than taking the
machine), and, when a case asks, an RLIMIT_FSIZE that makes writes fail as on
a full disk.

Numba and fork: the worker loads Numba's registries and the cached
*non-parallel* kernels, but never a parallel one. Loading a cached parallel
kernel starts Numba's threading layer, and GNU OpenMP refuses to run in a
child forked after that ("fork() called from a process already using GNU
OpenMP" and SIGTERM). Each child therefore starts its own thread pool;
``test_fuzz_runner.py`` checks that parallel kernels run on several threads in
a child and give the same bits as a fresh interpreter.

Use :func:`run_cases` with :class:`Case` objects; :func:`violations` checks the
command-line contract on a :class:`Result`.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

#: Folders between a case's root and the folder its command runs in, so that
#: a path escaping --out by a few ``..`` still lands inside the case's root.
NEST = ("n1", "n2", "n3", "n4")
#: Written in scene text, replaced by the case's root folder (an absolute path that can be checked).
ROOT_TOKEN = "@ROOT@"
#: An absolute path outside every case's root, a scene name among the fuzzed ones; its own in each test
#: process, so that parallel test workers (and other test runs) do not see each other's files.
ESCAPE = f"{tempfile.gettempdir()}/potentia-fuzz-{os.getpid()}-x"
#: The files a scene named ESCAPE would write: none may appear.
WATCHED = tuple(f"{ESCAPE}{suffix}" for suffix in (".h5", ".gif", ".mp4", "_energy.png", ".usdc", ".pvd"))
#: Extra address space a child may take beyond the worker's, so that an absurd size
#: fails with MemoryError instead of exhausting the machine.
EXTRA_MEMORY = 4 << 30


# -- what the tests see ---------------------------------------------------------------------------
@dataclass
class Case:
    """One command line, run in a fresh folder.

    ``files`` (relative path -> bytes or str) are created in the working folder
    before the run; ``outputs`` are the relative paths (files or folders) the
    command may create or change; every other file must be left unchanged and
    nothing else may appear anywhere under the case's root. ``{root}`` in argv
    and ``ROOT_TOKEN`` in text files are replaced by the case's root.
    """

    argv: list[str]
    files: dict[str, bytes | str] = field(default_factory=dict)
    outputs: tuple[str, ...] = ("out",)
    timeout: float = 20.0
    view: bool = False  # start, wait for the URL line (or an exit), then SIGINT
    file_size_limit: int | None = None  # RLIMIT_FSIZE: writes beyond it fail (EFBIG), as on a full disk
    note: str = ""  # what was mutated, for the report
    exec: str | None = None  # Python code to run instead of the command (the runner's own tests)

    def describe(self) -> str:
        lines = ["potentia " + " ".join(_quote(a) for a in self.argv)]
        if self.note:
            lines.append(f"  mutation: {self.note}")
        if self.file_size_limit is not None:
            lines.append(f"  with RLIMIT_FSIZE = {self.file_size_limit} bytes (a full disk)")
        for name, data in self.files.items():
            if isinstance(data, str) and len(data) < 3000:
                lines.append(f"  --- {name}:\n" + "\n".join("    " + line for line in data.splitlines()))
            else:
                raw = data.encode(errors="surrogatepass") if isinstance(data, str) else data
                lines.append(f"  --- {name}: {len(raw)} bytes, starting {raw[:48].hex(' ', 4)}")
        return "\n".join(lines)


@dataclass
class Result:
    case: Case
    code: int | None  # exit code, None when killed by a signal or timed out
    signal: int | None
    timed_out: bool
    stdout: str
    stderr: str
    elapsed: float
    interrupted: bool = False  # view: SIGINT was sent
    outside: list[str] = field(default_factory=list)  # files written outside the allowed outputs
    changed: list[str] = field(default_factory=list)  # input files that were modified or removed
    root: Path | None = None


def _quote(arg: str) -> str:
    return arg if re.fullmatch(r"[\w./:=@+-]+", arg) else repr(arg)


def violations(result: Result) -> list[str]:
    """The ways ``result`` breaks the command-line contract (empty: none).

    Exit code 0, 1 or 2; for 1 and 2 exactly one line on stderr; never a
    traceback, exit 70, a signal or a hang; nothing written outside the outputs.
    """
    bad = []
    err = result.stderr
    if result.timed_out:
        bad.append(f"did not finish within {result.case.timeout:g} s")
    elif result.signal is not None:
        bad.append(f"killed by signal {signal.Signals(result.signal).name}")
    elif result.code not in (0, 1, 2):
        bad.append(f"exit code {result.code}" + (" (reported as a bug in potentia)" if result.code == 70 else ""))
    if "Traceback" in err:
        bad.append("a traceback on stderr")
    if result.code in (1, 2):
        lines = err.splitlines()
        if len(lines) != 1 or not err.strip():
            bad.append(f"exit {result.code} with {len(lines)} lines on stderr, not one")
    if result.case.view and result.code == 0 and not result.interrupted:
        bad.append("view exited 0 by itself, before it was interrupted")
    if result.outside:
        bad.append("wrote outside its outputs: " + ", ".join(result.outside[:5]))
    if result.changed:
        bad.append("changed or removed its input: " + ", ".join(result.changed[:5]))
    return bad


def signature(result: Result) -> str:
    """A short name of how ``result`` fails, to group failures into classes."""
    parts = [result.case.argv[0] if result.case.argv else "?"]
    err = result.stderr
    if "Traceback" in err:
        frames = re.findall(r'File "([^"]*potentia[^"]*)", line (\d+), in (\w+)', err)
        frames = [f for f in frames if "/tests/" not in f[0]]
        exc = [line for line in err.splitlines() if re.match(r"^[\w.]+(Error|Exception|Warning|Exit)\b", line)]
        where = f"{Path(frames[-1][0]).name}:{frames[-1][2]}" if frames else "?"
        parts.append(f"{exc[-1].split(':')[0] if exc else 'traceback'} in {where}")
    for v in violations(result):
        if "traceback" in v or v.startswith("exit code 70"):
            continue
        parts.append(re.sub(r"\d+ lines", "N lines", v.split(":")[0]))
    if result.code in (1, 2) and "Traceback" not in err and len(err.splitlines()) > 1:
        first = err.splitlines()[0]
        parts.append("first line " + re.sub(r"\d+", "N", first.split(":")[0][:60]))
    return " | ".join(parts)


def report(result: Result) -> str:
    """A failure, with the command, the inputs and the tail of stderr."""
    err = result.stderr.strip()
    tail = "\n".join(err.splitlines()[-12:])
    return (
        f"{'; '.join(violations(result))}\n{result.case.describe()}\n"
        f"  exit {result.code}, signal {result.signal}, {result.elapsed:.2f} s\n  stderr:\n"
        + "\n".join("    " + line for line in tail.splitlines())
    )


# -- running ------------------------------------------------------------------------------------
class Worker:
    """The long-lived process that forks one child per case (see the module docstring)."""

    def __init__(self) -> None:
        self.dir = Path(tempfile.mkdtemp(prefix="potentia-fuzz-worker-"))
        env = dict(os.environ, MPLBACKEND="Agg")
        # Two cases run side by side on two cores (beside whatever else runs): GNU OpenMP's idle threads
        # spinning by default made a small `potentia check` 10 times slower (0.5 s -> 5 s). Results do not
        # depend on it.
        env.setdefault("OMP_WAIT_POLICY", "PASSIVE")
        env.pop("PYTHONFAULTHANDLER", None)
        self.log = open(self.dir / "worker.log", "wb")  # noqa: SIM115
        self.proc = subprocess.Popen([sys.executable, __file__, "--worker"], stdin=subprocess.PIPE,
                                     stdout=subprocess.PIPE, stderr=self.log, cwd=self.dir, env=env)  # fmt: skip
        self.lock = threading.Lock()
        hello = self._read()
        self.warmup = hello.get("warmup", {})

    def _read(self) -> dict:
        line = self.proc.stdout.readline()
        if not line:
            log = (self.dir / "worker.log").read_text(errors="replace")[-3000:]
            raise RuntimeError(f"the fuzz worker died (exit {self.proc.poll()}):\n{log}")
        return json.loads(line)

    def request(self, specs: list[dict]) -> list[dict]:
        with self.lock:
            try:
                self.proc.stdin.write((json.dumps({"cases": specs}) + "\n").encode())
                self.proc.stdin.flush()
            except BrokenPipeError:
                pass  # _read reports the worker's death
            return self._read()["results"]

    def close(self) -> None:
        if self.proc.poll() is None:
            try:
                self.proc.stdin.close()
            except BrokenPipeError:
                pass
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
        self.log.close()
        shutil.rmtree(self.dir, ignore_errors=True)


_worker: Worker | None = None
_base: Path | None = None


def worker() -> Worker:
    """The session's worker, started on first use (again if it died)."""
    global _worker
    if _worker is None or _worker.proc.poll() is not None:
        import atexit

        _worker = Worker()
        atexit.register(_worker.close)
    return _worker


def _case_base() -> Path:
    global _base
    if _base is None:
        import atexit

        _base = Path(tempfile.mkdtemp(prefix="potentia-fuzz-"))
        atexit.register(shutil.rmtree, _base, True)
    return _base


def _snapshot(root: Path) -> dict[str, str]:
    out = {}
    for dirpath, dirnames, filenames in os.walk(root):
        for name in dirnames + filenames:
            p = Path(dirpath) / name
            rel = p.relative_to(root).as_posix()
            if p.is_symlink() or not p.is_file():
                out[rel] = "dir" if p.is_dir() else "other"
            else:
                out[rel] = hashlib.sha1(p.read_bytes()).hexdigest()
    return out


def run_cases(cases: list[Case], keep: bool = False) -> list[Result]:
    """Run the cases, at most two at a time (two cores), each in a fresh folder."""
    base = _case_base()
    roots, specs = [], []
    for case in cases:
        root = Path(tempfile.mkdtemp(dir=base, prefix="case-"))
        cwd = root.joinpath(*NEST)
        cwd.mkdir(parents=True)
        for name, data in case.files.items():
            path = cwd / name
            path.parent.mkdir(parents=True, exist_ok=True)
            if isinstance(data, str):
                path.write_text(data.replace(ROOT_TOKEN, str(root)), encoding="utf-8", errors="surrogatepass")
            else:
                path.write_bytes(data)
        argv = [a.replace("{root}", str(root)) for a in case.argv]
        roots.append((root, _snapshot(root)))
        specs.append({"argv": argv, "cwd": str(cwd), "timeout": case.timeout, "view": case.view,
                      "fsize": case.file_size_limit, "exec": case.exec})  # fmt: skip
    results, escapes = [], []
    for i in range(0, len(specs), 2):
        batch = specs[i : i + 2]
        present = {p for p in WATCHED if os.path.lexists(p)}
        results += worker().request(batch)
        escaped = [p for p in WATCHED if os.path.lexists(p) and p not in present]
        for p in escaped:
            Path(p).unlink(missing_ok=True)
        escapes += [escaped] * len(batch)  # which case of the two wrote it is not known: both are blamed
    out = []
    for case, (root, before), r, escaped in zip(cases, roots, results, escapes, strict=True):
        res = Result(case, r["code"], r["signal"], r["timed_out"], r["stdout"], r["stderr"], r["elapsed"],
                     r["interrupted"], root=root)  # fmt: skip
        after = _snapshot(root)
        prefix = "/".join(NEST) + "/"
        allowed = [prefix + o for o in case.outputs]
        for rel, digest in after.items():
            if rel in before:
                if before[rel] != digest and not _under(rel, allowed):
                    res.changed.append(rel)
            elif not _under(rel, allowed):
                res.outside.append(rel)
        res.changed += [rel for rel in before if rel not in after and not _under(rel, allowed)]
        res.outside += escaped
        if not keep:
            shutil.rmtree(root, ignore_errors=True)
        out.append(res)
    return out


def _under(rel: str, allowed: list[str]) -> bool:
    return any(rel == a or rel.startswith(a + "/") for a in allowed)


# -- the worker process ---------------------------------------------------------------------------
def _warm_up() -> dict:
    """Import everything a command may need and load what Numba can share with forked children."""
    t0 = time.perf_counter()
    import numba
    from numba.core.registry import cpu_target
    from numba.np.ufunc import parallel

    import potentia.cli  # noqa: F401

    cpu_target.target_context.refresh()  # Numba's registries: half a second per process otherwise
    for name in ("scipy.sparse.linalg", "scipy.linalg", "potentia.viz.preview", "potentia.viz.viewer",
                 "potentia.io.usd", "potentia.io.vtk", "viser"):  # fmt: skip
        try:
            __import__(name)
        except ImportError:
            pass
    loaded, cached_parallel, all_parallel = _load_cached_kernels()
    compiled = _compile_in_a_child(cached_parallel, all_parallel)
    if compiled:
        loaded, cached_parallel, all_parallel = _load_cached_kernels()
    return {"seconds": round(time.perf_counter() - t0, 3), "kernels": loaded, "compiled_first": compiled,
            "parallel_kernels_cached": f"{cached_parallel} of {all_parallel}",
            "threads": len(os.listdir("/proc/self/task")), "threading_started": bool(parallel._is_initialized),
            "numba_threads": numba.config.NUMBA_NUM_THREADS}  # fmt: skip


def _load_cached_kernels() -> tuple[int, int, int]:
    """Load potentia's cached non-parallel kernels; returns (loaded, parallel kernels in the cache, parallel kernels)."""
    from numba.core.dispatcher import Dispatcher

    loaded = cached_parallel = all_parallel = 0
    for mod in [m for n, m in list(sys.modules.items()) if n.startswith("potentia") and m is not None]:
        for obj in list(vars(mod).values()):
            if not (isinstance(obj, Dispatcher) and obj.__module__ == mod.__name__ and obj._cache is not None):
                continue
            try:
                index = obj._cache._cache_file._load_index()
                magic = obj.targetctx.codegen().magic_tuple()
                if obj.targetoptions.get("parallel"):
                    # loading it would start the threading layer: not fork-safe (see the module docstring)
                    all_parallel += 1
                    cached_parallel += any(key[1] == magic for key in index)
                    continue
                for key in index:
                    if key[1] == magic:
                        obj.compile(key[0])
                        loaded += 1
            except Exception:  # an internal of Numba that changed: only slower
                pass
    return loaded, cached_parallel, all_parallel


def _compile_in_a_child(cached: int, total: int) -> bool:
    """With Numba's cache cold (a fresh clone), compile the kernels once, in a child that writes the cache.

    Otherwise every forked case would compile them again, for seconds. Returns whether it ran.
    """
    if total == 0 or cached >= total / 2:
        return False
    folder = Path(tempfile.mkdtemp(prefix="potentia-fuzz-compile-"))
    pid = os.fork()
    if pid == 0:
        code = 0
        try:
            devnull = os.open(os.devnull, os.O_RDWR)
            for fd in (0, 1, 2):
                os.dup2(devnull, fd)
            os.chdir(folder)
            sys.path.insert(0, str(Path(__file__).parent))
            from trajectories import SCENES

            import potentia.cli

            for name, text in SCENES.items():
                Path(f"{name}.toml").write_text(text)
                potentia.cli.main(["run", f"{name}.toml", "--out", "out", "--no-preview", "--quiet"])
                potentia.cli.main(["check", f"{name}.toml"])
            for name in ("rope", "oscillator"):
                potentia.cli.main(["run", name, "--steps", "2", "--out", "out", "--no-preview", "--quiet"])
        except BaseException:
            code = 1
        os._exit(code)
    try:
        os.waitpid(pid, 0)
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    return True


def _child(spec: dict, proto_fds: tuple[int, int]) -> None:
    """In the forked child: run the command and exit as the console script would. Never returns."""
    code = 1
    try:
        os.setpgid(0, 0)
        devnull = os.open(os.devnull, os.O_RDWR)
        for fd in proto_fds:  # drop the worker's pipes (the file objects stay valid)
            os.dup2(devnull, fd)
        os.dup2(devnull, 0)
        os.dup2(os.open(spec["stdout_path"], os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644), 1)
        os.dup2(os.open(spec["stderr_path"], os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644), 2)
        os.chdir(spec["cwd"])
        import resource

        resource.setrlimit(resource.RLIMIT_CORE, (0, 0))
        size = int(open("/proc/self/statm").read().split()[0]) * os.sysconf("SC_PAGE_SIZE")
        resource.setrlimit(resource.RLIMIT_AS, (size + EXTRA_MEMORY, size + EXTRA_MEMORY))
        if spec.get("fsize") is not None:
            signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write past the limit fails with EFBIG
            resource.setrlimit(resource.RLIMIT_FSIZE, (spec["fsize"], spec["fsize"]))
        signal.signal(signal.SIGINT, signal.default_int_handler)
        import faulthandler

        faulthandler.enable()  # a fatal signal shows where it struck (the run still counts as killed)
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        if spec.get("exec"):  # the runner's own tests: Python code instead of a command line
            exec(compile(spec["exec"], "<fuzz case>", "exec"), {"__name__": "__fuzz__"})
            code = 0
        else:
            import potentia.cli

            sys.argv = ["potentia", *spec["argv"]]
            code = potentia.cli.main(spec["argv"])
    except SystemExit as exc:
        code = exc.code
    except BaseException:  # what the console script would show: a traceback, exit 1
        import traceback

        traceback.print_exc()
        code = 1
    _exit_like_python(code)


def _exit_like_python(code) -> None:
    """End as ``sys.exit(code)`` at the top of a script would, without tearing down every module.

    Non-daemon threads are joined (a thread that never ends hangs the real command too) and
    the atexit handlers run; the module teardown, seconds with pxr and vtk loaded, is skipped.
    """
    import atexit

    try:
        if code is None:
            code = 0
        elif not isinstance(code, int):
            print(code, file=sys.stderr)
            code = 1
        threading._shutdown()
        atexit._run_exitfuncs()
        sys.stdout.flush()
        sys.stderr.flush()
    except BaseException:
        import traceback

        traceback.print_exc()
        code = 1
    finally:
        os._exit(code & 0xFF)


def _serve() -> None:
    proto_in = os.fdopen(os.dup(0), "rb")
    proto_out = os.fdopen(os.dup(1), "wb")
    devnull = os.open(os.devnull, os.O_RDONLY)
    os.dup2(devnull, 0)
    os.dup2(2, 1)  # stray prints go to the worker's log
    info = _warm_up()
    proto_out.write((json.dumps({"warmup": info}) + "\n").encode())
    proto_out.flush()
    fds = (proto_in.fileno(), proto_out.fileno())
    scratch = Path.cwd() / "io"  # the worker's own folder, removed by Worker.close
    scratch.mkdir()
    n = 0
    for line in proto_in:
        specs = json.loads(line)["cases"]
        running = {}
        for spec in specs:
            n += 1
            spec["stdout_path"] = str(scratch / f"{n}.out")
            spec["stderr_path"] = str(scratch / f"{n}.err")
            sys.stdout.flush()
            sys.stderr.flush()
            pid = os.fork()
            if pid == 0:
                _child(spec, fds)  # never returns
            try:
                os.setpgid(pid, pid)  # as the child does: a timeout's kill reaches its whole group either way
            except OSError:
                pass
            running[pid] = {"spec": spec, "start": time.monotonic(), "seen_url": None, "interrupted": False}
        order = list(running)  # the request's order
        results = {}
        while running:
            for pid, st in list(running.items()):
                spec = st["spec"]
                done, status = os.waitpid(pid, os.WNOHANG)
                now = time.monotonic()
                timed_out = False
                if not done:
                    if spec["view"] and not st["interrupted"]:
                        if st["seen_url"] is None and "http://" in _peek(spec["stdout_path"]):
                            st["seen_url"] = now
                        if st["seen_url"] is not None and now - st["seen_url"] > 0.3:
                            os.kill(pid, signal.SIGINT)
                            st["interrupted"] = True
                    if now - st["start"] < spec["timeout"]:
                        continue
                    timed_out = True
                    _killpg(pid)
                    _, status = os.waitpid(pid, 0)
                _killpg(pid)  # anything it left running (ffmpeg, ...)
                sig = os.WTERMSIG(status) if os.WIFSIGNALED(status) and not timed_out else None
                code = os.WEXITSTATUS(status) if os.WIFEXITED(status) and not timed_out else None
                results[pid] = {
                    "code": code, "signal": sig, "timed_out": timed_out, "elapsed": now - st["start"],
                    "interrupted": st["interrupted"],
                    "stdout": _read_text(spec["stdout_path"]), "stderr": _read_text(spec["stderr_path"]),
                }  # fmt: skip
                del running[pid]
            if running:
                time.sleep(0.005)
        ordered = [results[pid] for pid in order]
        proto_out.write((json.dumps({"results": ordered}) + "\n").encode())
        proto_out.flush()


def _peek(path: str) -> str:
    try:
        return Path(path).read_text(errors="replace")
    except OSError:
        return ""


def _killpg(pid: int) -> None:
    try:
        os.killpg(pid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass


def _read_text(path: str) -> str:
    try:
        data = Path(path).read_bytes()
        Path(path).unlink()
    except OSError:
        return ""
    return data.decode("utf-8", errors="replace")


if __name__ == "__main__" and sys.argv[1:] == ["--worker"]:
    _serve()
