"""Damaged trajectory files through info, resume, render, export and view: the command-line contract holds.

Small trajectories are written by ``potentia run`` (complete ones, and runs paused half way so that
``resume`` has steps to take), then damaged: datasets and attributes removed or replaced with a wrong
shape, dtype or value (with h5py, on a copy), the file truncated at a random offset, bytes flipped.
"""

from __future__ import annotations

import tempfile
from functools import cache
from pathlib import Path

import h5py
import numpy as np
from fuzz_inputs import FULL_DISK, NUMBERS, STRINGS, Fuzz, Tally, builtin_doc, dumps, fuzz_settings, small
from fuzz_runner import Case, run_cases
from hypothesis import given
from hypothesis import strategies as st
from trajectories import SCENES

tally = Tally("test_damaged_trajectories")
view_tally = Tally("test_view_of_damaged_trajectories")

PAUSED = {  # runs stopped at step 6 of 12: resume continues them
    "rope_paused": "[simulation]\ndt = 0.005\nsteps = 12\nrecord_every = 3\n\n[rope]\npoints = 8\nbend_stiffness = 1e-4\n",
    "hair_paused": SCENES["hair"],
    # float32 frames and the float64 checkpoint that resume continues from
    "hair_float32_paused": SCENES["hair"].replace("record_every = 3\n", 'record_every = 3\nprecision = "float32"\n'),
}
OBJECTS = [
    "h5md", "h5md/creator", "particles", "particles/all", "particles/all/box", "particles/all/mass",
    "particles/all/fixed", "particles/all/position", "particles/all/position/step", "particles/all/position/time",
    "particles/all/position/value", "particles/all/velocity", "particles/all/velocity/step",
    "particles/all/velocity/value", "observables", "observables/kinetic_energy/value",
    "observables/potential_energy/value", "observables/kinetic_energy/step", "connectivity",
    "parameters", "parameters/potentia", "parameters/potentia/scene", "parameters/potentia/geometry",
    "parameters/potentia/checkpoint", "parameters/potentia/checkpoint/step", "parameters/potentia/checkpoint/position",
]  # fmt: skip
ATTRS = ["dt", "steps", "integrator", "record_every", "seed", "scene_dir", "scene_name", "scene_label",
         "potentia_version"]  # fmt: skip
#: Commands on a damaged file: argv after the file, what they may write (relative to the working folder).
COMMANDS = {
    "info": ([], ()),
    "resume": (["--quiet", "--no-preview"], ("t",)),
    "render": (["-o", "x.gif", "--frames", "3"], ("x.gif",)),
    "export usd": (["--format", "usd", "-o", "e.usdc"], ("e.usdc",)),
    "export vtk": (["--format", "vtk", "-o", "e.pvd"], ("e.pvd", "e")),
    "export hair": (["--format", "hair", "-o", "frames"], ("frames",)),
}
EXPORT_OPTIONS = [["--frames", "::2"], ["--frames", "-1"], ["--frames", "5:1"], ["--frames", "::0"],
                  ["--frames", "x"], ["--frames", str(10**20)], ["--width", "nan"], ["--width", "-1"],
                  ["--width", "1e308"], ["--fps", "nan"], ["--fps", "0"], ["--fps", "1e308"]]  # fmt: skip


@cache
def originals() -> dict[str, bytes]:
    """The undamaged trajectories, written once per session."""
    cases, names = [], []
    for name, text in {**SCENES, **PAUSED}.items():
        pause = ["--pause-at", "6"] if name in PAUSED else []
        cases.append(Case(["run", "s.toml", "--out", "out", "--no-preview", "--quiet", *pause], {"s.toml": text}))
        names.append(name)
    out = {}
    for name, r in zip(names, run_cases(cases, keep=True), strict=True):
        assert r.code == 0, r.stderr
        out[name] = (r.root / "n1/n2/n3/n4/out/s.h5").read_bytes()
    return out


def wrong_data(fz: Fuzz, old: np.ndarray | None):
    """A replacement for a dataset: another shape, another dtype, or values out of range."""
    shape = old.shape if old is not None else (3,)
    kinds = ["empty", "scalar", "flat", "extra axis", "int8", "float16", "complex", "bool", "strings", "vlen",
             "compound", "nan", "nan", "inf", "huge", "negative", "negative"]  # fmt: skip
    kind = fz.pick(kinds)
    base = np.zeros(shape) if old is None or old.dtype.kind not in "iuf" else old.astype(np.float64)
    if kind == "empty":
        return kind, np.zeros((0, *shape[1:]))
    if kind == "scalar":
        return kind, np.float64(fz.pick(NUMBERS[:14]))
    if kind == "flat":
        return kind, base.reshape(-1)
    if kind == "extra axis":
        return kind, base[..., None]
    if kind in ("int8", "float16", "complex", "bool"):
        dtype = {"int8": np.int8, "float16": np.float16, "complex": np.complex128, "bool": bool}[kind]
        return kind, base.astype(dtype) if kind != "int8" else np.clip(base, -100, 100).astype(np.int8)
    if kind == "strings":
        return kind, np.full(shape if shape else (), b"x", dtype="S1")
    if kind == "vlen":
        return kind, np.array(["x\xff", "y"], dtype=h5py.string_dtype())
    if kind == "compound":
        return kind, np.zeros(shape[:1] or (1,), dtype=[("a", "<f8"), ("b", "<i4")])
    value = {"nan": np.nan, "inf": np.inf, "huge": 2.0**62, "negative": -1.0}[kind]
    out = base.copy()
    if out.size:
        flat = out.reshape(-1)
        flat[fz.int(0, flat.size - 1) if fz.chance(0.7) else slice(None)] = value
    if old is not None and old.dtype.kind in "iu" and kind in ("huge", "negative"):
        out = out.astype(np.int64)
    return kind, out


ATTR_VALUES = [None, b"\xff\xfe", np.array([1.0, 2.0]), np.array([], dtype=np.float64), True, "implicit_euler",
               "leapfrog", "/nowhere", "."]  # fmt: skip


def damage_with_h5py(fz: Fuzz, path: Path) -> list[str]:
    """Edit the file at ``path`` in place; returns what was done."""
    done = []
    with h5py.File(path, "r+") as f:
        for _ in range(fz.pick([1, 1, 1, 2])):
            op = fz.pick(["delete", "replace", "replace", "replace", "attr", "attr", "scene", "resize"])
            if op == "delete":
                name = fz.pick(OBJECTS)
                if name in f:
                    del f[name]
                    done.append(f"deleted /{name}")
            elif op in ("replace", "resize"):
                names = []
                f.visititems(lambda n, obj: names.append(n) if isinstance(obj, h5py.Dataset) else None)
                names += [f"connectivity/{k}" for k in ("springs", "strands", "bends", "grid")]
                name = fz.pick(sorted(set(names)))
                old = f[name][()] if name in f and f[name].dtype.kind in "iufb" else None
                if op == "resize" and name in f and f[name].maxshape[:1] == (None,):
                    n = fz.pick([0, 1, f[name].shape[0] + 1, f[name].shape[0] + 5])
                    f[name].resize(n, axis=0)
                    done.append(f"resized /{name} to {n} along axis 0")
                    continue
                kind, new = wrong_data(fz, old)
                if name in f:
                    del f[name]
                f[name] = new
                done.append(f"/{name} replaced ({kind}): {new.dtype} {new.shape}")
            elif op == "attr" and "parameters/potentia" in f:
                p = f["parameters/potentia"]
                key = fz.pick(ATTRS)
                r = fz.rnd.random()
                value = fz.pick(NUMBERS) if r < 0.5 else fz.pick(STRINGS) if r < 0.7 else fz.pick(ATTR_VALUES)
                if value is None:
                    if key in p.attrs:
                        del p.attrs[key]
                    done.append(f"deleted attribute {key}")
                else:
                    if isinstance(value, str) and "\x00" in value:
                        value = value.replace("\x00", "")  # HDF5 strings end at a NUL
                    if isinstance(value, int) and not -(2**63) <= value < 2**63:
                        value = float(value)
                    p.attrs[key] = value
                    done.append(f"attribute {key} = {value!r}")
            elif op == "scene" and "parameters/potentia" in f:
                p = f["parameters/potentia"]
                choice = fz.pick(["other", "invalid", "name", "array file", "bytes", "number"])
                text = {
                    "other": dumps(small(builtin_doc("cloth"))),
                    "invalid": "[rope\npoints = ",
                    "name": "[scene]\nname = \"a/b\"\n[rope]\npoints = 8\n",
                    "array file": "[particles]\npositions = \"nowhere.npy\"\n",
                }.get(choice)  # fmt: skip
                if "scene" in p:
                    del p["scene"]
                if choice == "bytes":
                    p["scene"] = np.void(b"\xff\xfe[rope]")
                elif choice == "number":
                    p["scene"] = 3.0
                else:
                    p.create_dataset("scene", data=text, dtype=h5py.string_dtype())
                done.append(f"scene replaced ({choice})")
    return done


def damaged(fz: Fuzz) -> tuple[str, bytes, list[str]]:
    """One of the trajectories, damaged one way (or two, now and then) so that the damage reaches the reader."""
    name = fz.pick(sorted(originals()))
    raw = originals()[name]
    how = fz.pick(["h5py"] * 6 + ["flip", "flip", "cut", "h5py, cut", "none"])
    done = []
    if "h5py" in how:
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / "t.h5"
            path.write_bytes(raw)
            done += damage_with_h5py(fz, path)
            raw = path.read_bytes()
    b = bytearray(raw)
    if how == "flip":
        for _ in range(fz.int(1, 8)):
            i, x = fz.int(0, len(b) - 1), fz.int(1, 255)
            b[i] ^= x
            done.append(f"byte {i} ^= {x:#04x}")
    if "cut" in how:
        n = fz.int(0, len(b))
        b = b[:n]
        done.append(f"cut to {n} of {len(raw)} bytes")
    return name, bytes(b), done


def command_case(fz: Fuzz, command: str, raw: bytes, note: str) -> Case:
    args, outputs = COMMANDS[command]
    argv = command.split()[:1] + ["t/traj.h5"] + args
    if command.startswith("export") and fz.chance(0.3):
        argv += fz.pick(EXPORT_OPTIONS)
    if command == "resume" and fz.chance(0.5):
        argv += ["--pause-at", "9"]
    full_disk = None
    if command in ("resume", "export usd", "export vtk", "export hair", "render") and fz.chance(0.1):
        full_disk = fz.pick(FULL_DISK)
    return Case(argv, {"t/traj.h5": raw}, outputs=outputs, timeout=60.0, file_size_limit=full_disk, note=note)


@fuzz_settings(examples=12)
@given(st.data())
def _trajectories(data):
    fz = Fuzz(data)
    name, raw, done = damaged(fz)
    note = f"{name}.h5: " + ("; ".join(done) or "undamaged")
    commands = fz.rnd.sample(["info", "resume", "resume", "render", "export"], 2)
    commands = [fz.pick(["export usd", "export vtk", "export hair"]) if c == "export" else c for c in commands]
    if commands[0] == commands[1]:
        commands = commands[:1]
    tally.add(run_cases([command_case(fz, c, raw, note) for c in commands]))


def test_damaged_trajectories():
    _trajectories()
    tally.check()


@fuzz_settings(examples=2)
@given(st.data())
def _view(data):
    fz = Fuzz(data)
    cases = []
    for _ in range(2):
        name, raw, done = damaged(fz)
        note = f"{name}.h5: " + ("; ".join(done) or "undamaged")
        cases.append(Case(["view", "t/traj.h5"], {"t/traj.h5": raw}, outputs=(), timeout=60.0, view=True, note=note))
    view_tally.add(run_cases(cases))


def test_view_of_damaged_trajectories():
    """``potentia view``: started, and once it prints its address (or exits), stopped with SIGINT: exit 0."""
    _view()
    view_tally.check()
