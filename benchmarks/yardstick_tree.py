"""Today's kernels as the yardstick: the package as it was at a fixed commit, run beside the working tree.

    .venv/bin/python benchmarks/yardstick_tree.py            # export the yardstick's src, print its path

Issue 24 asks each speed-up to be measured side by side, in one run, against the kernels it
replaces. Rather than keep a second copy of those kernels in ``src``, a benchmark runs a child
process with ``PYTHONPATH`` set to the ``src`` of :data:`BASELINE` (``git archive`` of that
commit, exported once into ``benchmarks/.yardstick/<commit>/``, which git ignores; its Numba cache
lives there too, so only its first use compiles). ``--yardstick REV`` on the benchmarks names
another commit.
"""

from __future__ import annotations

import io
import os
import subprocess
import sys
import tarfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
#: The commit whose kernels are the yardstick: the tree before issue 24's kernels.
BASELINE = "ccb467c"


def tree(rev: str = BASELINE) -> Path:
    """The ``src`` folder of commit ``rev``, exported on first use; raises RuntimeError without git or the commit."""
    try:
        full = subprocess.run(["git", "rev-parse", "--verify", f"{rev}^{{commit}}"], cwd=HERE, capture_output=True,
                              text=True, check=True).stdout.strip()  # fmt: skip
    except (OSError, subprocess.CalledProcessError) as e:
        raise RuntimeError(f"the yardstick commit {rev} is not in this clone's history ({e})") from None
    dest = HERE / ".yardstick" / full[:12]
    src = dest / "src"
    if not (src / "potentia" / "__init__.py").exists():
        archive = subprocess.run(
            ["git", "archive", full, "src"], cwd=HERE.parent, capture_output=True, check=True
        ).stdout
        dest.mkdir(parents=True, exist_ok=True)
        with tarfile.open(fileobj=io.BytesIO(archive)) as tar:
            tar.extractall(dest, filter="data")
    return src


def environment(src: Path | None) -> dict[str, str]:
    """os.environ with ``PYTHONPATH`` naming ``src`` first (None: the environment as it is)."""
    env = dict(os.environ)
    if src is not None:
        env["PYTHONPATH"] = os.pathsep.join([str(src)] + [p for p in [env.get("PYTHONPATH")] if p])
    return env


if __name__ == "__main__":
    print(tree(sys.argv[1] if len(sys.argv) > 1 else BASELINE))
