"""Fuzzed ``.hair`` models, through a scene's ``[hair] file = "model.hair"`` to ``potentia run`` and ``check``.

Headers with extreme counts and flags, truncated and extended files, flipped bytes, non-finite
points, and the [hair] keys of a model (scale, subsample, max_strands, ...) with extreme values.
"""

from __future__ import annotations

import copy
import struct
import tempfile
from pathlib import Path

import numpy as np
from fuzz_inputs import FULL_DISK, Fuzz, Tally, dumps, fuzz_settings
from fuzz_runner import Case, run_cases
from hypothesis import given
from hypothesis import strategies as st

from potentia.io import write_hair

tally = Tally("test_fuzzed_hair_models")

U32 = [0, 1, 2, 3, 15, 16, 0xFFFF, 0x10000, 2**31 - 1, 2**31, 2**32 - 1]
F32 = [float("nan"), float("inf"), float("-inf"), 3.4028235e38, -3.4028235e38, 1e-45, 0.0, -0.0]
#: The [hair] keys of a model, each with plausible values (the extreme ones come from fuzz_inputs.extreme).
HAIR_KEYS = {
    "subsample": [1, 2, 3],
    "max_strands": [1, 2, 5, 1000],
    "scale": [1.0, 0.01, 100.0],
    "translate": [[0.0, 0.0, 0.0], [0.0, 0.0, 1.0]],
    "up": ["z", "y"],
    "mass": [1e-4, 1.0],
    "stretch_stiffness": [50.0, 0.0],
    "stretch_damping": [0.01, 0.0],
    "bend_stiffness": [2e-4, 0.0],
    "fixed_points": [0, 1, 2, 5],
    "head_radius": [0.09, 1.0],
    "head_center": [[0.0, 0.0, 0.0]],
    "head_stiffness": [200.0],
    "head_damping": [0.02],
}


def strands(fz: Fuzz) -> list[np.ndarray]:
    """A few small strands: straight, curly, with coincident points, of one or two points, or huge."""
    out = []
    rng = np.random.default_rng(fz.int(0, 2**32))
    huge = fz.chance(0.1)  # the whole model near float32's largest
    for _ in range(fz.pick([0, 1, 2, 3, 5, 8])):
        n = fz.pick([3, 4, 6, 6, 10, 10, 20, 1, 2])
        kind = "huge" if huge else fz.pick(["line", "line", "line", "random", "random", "same point"])
        if kind == "line":
            s = np.stack([np.zeros(n), -np.linspace(0.0, 20.0, n), np.zeros(n)], axis=1) + rng.normal(size=3)
        elif kind == "random":
            s = np.cumsum(rng.normal(size=(n, 3)), axis=0)
        elif kind == "same point":
            s = np.ones((n, 3))
        else:
            s = rng.uniform(-3e38, 3e38, size=(n, 3))
        out.append(s)
    return out


def valid_hair(fz: Fuzz) -> bytes:
    lines = strands(fz) or [np.zeros((3, 3))]
    p = sum(len(s) for s in lines)
    extra = {}
    for name, shape in (("thickness", (p,)), ("transparency", (p,)), ("colors", (p, 3))):
        if fz.chance(0.3):
            extra[name] = np.full(shape, 0.5, dtype=np.float32)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "model.hair"
        write_hair(path, lines, info=fz.pick(["", "fuzz", "x" * 88]), **extra)
        return path.read_bytes()


def corrupt(fz: Fuzz, raw: bytes) -> tuple[bytes, list[str]]:
    b = bytearray(raw)
    done = []
    for _ in range(fz.pick([0, 0, 1, 1, 1, 2])):
        op = fz.pick(["count", "count", "flags", "float", "point", "point", "magic", "flip", "cut", "append"])
        if op in ("count", "flags"):
            offset = 12 if op == "flags" else fz.pick([4, 8, 16])
            values = U32 + [1, 2, 3, 5, 7, 0x1F, 0x20, 0xFFFFFFFF] if op == "flags" else U32
            value = fz.pick(values) if fz.chance(0.7) else fz.int(0, 2**32 - 1)
            struct.pack_into("<I", b, offset, value)
            done.append(f"uint32 at byte {offset} = {value}")
        elif op == "float":
            offset = fz.pick([20, 24, 28, 32, 36])
            value = fz.pick(F32)
            struct.pack_into("<f", b, offset, value)
            done.append(f"float32 at byte {offset} = {value}")
        elif op == "point" and len(b) >= 140:
            # the points follow the segments array (if any); any float32 slot after the header will do
            offset = 128 + 4 * fz.int(0, (len(b) - 128) // 4 - 1)
            value = fz.pick(F32)
            struct.pack_into("<f", b, offset, value)
            done.append(f"float32 at byte {offset} = {value}")
        elif op == "magic":
            b[0:4] = fz.pick([b"HAIr", b"\0\0\0\0", b"RIAH"])
            done.append(f"magic {bytes(b[0:4])!r}")
        elif op == "flip" and b:
            i = fz.int(0, len(b) - 1)
            b[i] ^= 1 << fz.int(0, 7)
            done.append(f"flipped a bit of byte {i}")
        elif op == "cut":
            n = fz.int(0, len(b))
            b = b[:n]
            done.append(f"cut to {n} bytes")
        elif op == "append":
            n = fz.pick([1, 2, 4, 12, 100])
            b += b"\x7f" * n
            done.append(f"{n} bytes appended")
    return bytes(b), done


@fuzz_settings(examples=12)
@given(st.data())
def _hair(data):
    fz = Fuzz(data)
    raw, done = corrupt(fz, valid_hair(fz))
    table = {"file": "model.hair"}
    for key, plausible in HAIR_KEYS.items():
        if fz.chance(0.3):
            table[key] = copy.deepcopy(fz.pick(plausible))
    for key in fz.rnd.sample(sorted(HAIR_KEYS), fz.pick([0, 0, 1, 1, 2])):
        table[key] = fz.extreme(key)
        done.append(f"{key} = {table[key]!r}")
    if fz.chance(0.08):
        table["file"] = fz.pick(["", ".", "nowhere.hair", "/dev/null", "scene.toml", "model.hair/x"])
        done.append(f"file = {table['file']!r}")
    scene = dumps({"simulation": {"dt": 0.002, "steps": 3}, "hair": table})
    files = {"scene.toml": scene, "model.hair": raw}
    note = "; ".join(done) or "a valid model"
    full_disk = fz.pick(FULL_DISK) if fz.chance(0.1) else None
    run = ["run", "scene.toml", "--out", "out", "--quiet", "--no-preview", "--steps", "3"]
    cases = [
        Case(run, files, outputs=("out",), timeout=30.0, file_size_limit=full_disk, note=note),
        Case(["check", "scene.toml"], files, outputs=(), timeout=30.0, note=note),
    ]
    tally.add(run_cases(cases))


def test_fuzzed_hair_models():
    _hair()
    tally.check()
