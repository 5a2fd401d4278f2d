"""``potentia view``: show a trajectory in the browser until Ctrl-C."""

from __future__ import annotations

import signal
import sys
import threading
from pathlib import Path

from ..viz.viewer import LOOPBACK, MAX_SEGMENTS
from .common import Command, UsageError


def add_parser(command: Command) -> None:
    """Add the ``view`` command."""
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
