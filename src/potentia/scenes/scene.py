"""Scene files: a simulation described in TOML, validated with errors that say where.

A scene has one source of particles, either a ``[particles]`` table (arrays
inline, or loaded from ``.npy`` / ``.npz`` files beside the scene) or one
generator table (``[hair]``, ``[rope]``, ``[cloth]``, ``[orbit]``; ``[hair]``
with ``file = "model.hair"`` imports a ``.hair`` model), plus any
number of ``[[terms]]`` and a ``[simulation]`` table. Its tables and keys, with
their kinds, defaults and units, are the data of :mod:`potentia.scenes.schema`;
this module validates a scene against them and builds it. ``potentia scene
--reference`` prints every key with its default and unit.
"""

from __future__ import annotations

import difflib
import inspect
import math
import numbers
import tomllib
import zipfile
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np

from .. import _validate as check
from .. import terms as term_classes
from ..io.geometry import sphere_geometry
from ..io.hair import HairFileError, read_hair
from ..motion import RigidMotion
from ..rest_shape import SagFreeReport, sag_free
from ..system import ParticleSystem
from ..terms import Sphere, Spring, ZeroLengthSpring
from .generators import GENERATORS, LATTICE_BASES, Structure, hair_from_model
from .schema import (  # DRIVE, FRAME_RATE and reference are not used here: importable from here as before schema.py
    _MOTION_DOC,
    BODY,
    BYTES_PER_PARTICLE,
    COUNTS,
    DRIVE,  # noqa: F401
    FRAME_RATE,  # noqa: F401
    HAIR_FILE,
    MATERIAL,
    MAX_PARTICLES,
    MAX_STEPS,
    MOTION,
    PER_ELEMENT,
    SCHEMA,
    TERM_TYPES,
    TOP_LEVEL,
    Field,
    record_interval,
    reference,  # noqa: F401
)
from .strands import StrandMaterial


class SceneError(ValueError):
    """A scene that cannot be built; the message names the file, the table and the key."""


@dataclass
class Scene:
    """A validated scene, ready to simulate.

    Attributes
    ----------
    name : str
        The scene's name.
    description : str
        Its one-line description.
    system : ParticleSystem
        The particles and terms, built.
    dt : float
        The time step (s).
    steps : int
        The number of steps of a run.
    integrator : str
        The integrator's name (:data:`potentia.INTEGRATORS`).
    record_every : int
        Steps between recorded frames.
    seed : int
        The seed of the scene's random choices.
    precision : str
        How the trajectory stores positions and velocities: "float64" or "float32".
    units : str
        The units of the scene's numbers: "SI", or "reduced" (its own).
    drawing : dict of str -> int array
        The connectivity a viewer draws (``strands``, ``grid``).
    text : str
        The TOML source.
    base_dir : pathlib.Path
        Where relative array files are found.
    label : str
        The file, or "built-in scene NAME", for messages.
    sag_free : SagFreeReport or None
        What ``[hair] sag_free = true`` balanced, or None.
    newton_tol : float or None
        ``[simulation] newton_tol`` (dimensionless): implicit Euler's steps are converged to this relative
        residual (:class:`potentia.ImplicitEuler`); None: linearised steps.
    """

    name: str
    description: str
    system: ParticleSystem
    dt: float
    steps: int
    integrator: str
    record_every: int
    seed: int
    precision: str = "float64"  # how the trajectory stores positions and velocities: float64 or float32
    units: str = "SI"  # the units of the scene's numbers: "SI", or "reduced" (its own)
    drawing: dict[str, np.ndarray] = field(default_factory=dict)
    text: str = ""  # the TOML source
    base_dir: Path = field(default_factory=Path.cwd)  # where relative array files are found
    label: str = ""  # the file, or "built-in scene NAME", for messages
    sag_free: SagFreeReport | None = None  # what [hair] sag_free = true balanced
    newton_tol: float | None = None  # [simulation] newton_tol: converged implicit Euler steps; None: linearised

    def integrator_options(self) -> dict:
        """The options of the scene's integrator (``Simulator(system, dt, integrator, **options)``).

        Returns
        -------
        dict of str -> float
            ``{"newton_tol": ...}`` when the scene converges its steps, else empty.
        """
        return {} if self.newton_tol is None else {"newton_tol": self.newton_tol}

    def connectivity(self) -> dict[str, np.ndarray]:
        """Index arrays to store with a trajectory: springs, bends, and the drawing.

        Returns
        -------
        dict of str -> int64 array
            ``springs`` (m, 2), ``bends`` (m, 3) and the drawing's arrays.
        """
        out = dict(self.drawing)
        springs = [t.pairs for t in self.system.terms if isinstance(t, Spring | ZeroLengthSpring)]
        bent = term_classes.BendSpring | term_classes.ElasticRod
        bends = [t.triples for t in self.system.terms if isinstance(t, bent)]
        if springs:
            out["springs"] = np.concatenate(springs)
        if bends:
            out["bends"] = np.concatenate(bends)
        return out

    def geometry(self) -> dict[str, np.ndarray]:
        """The colliders' shapes, for drawing: ``spheres`` (k, 4) as centre and radius, and ``sphere_motions``.

        The keyframes of the spheres that move (a head that turns) are recorded with them, so that a
        frame draws each sphere where it is at the frame's time (:mod:`potentia.io.geometry`).

        Returns
        -------
        dict of str -> float64 array
            ``spheres`` (k, 4): centre (m) and radius (m) of each sphere collider, and the
            keyframes ``sphere_motions`` of the moving ones.
        """
        return sphere_geometry((t.center, t.radius, t.motion) for t in self.system.terms if isinstance(t, Sphere))


# -- built-in scenes -------------------------------------------------------------------
def builtin_names() -> list[str]:
    """Names of the scenes that ship with potentia.

    Returns
    -------
    list of str
        The names, sorted (``hair``, ``rope``, ...).
    """
    files = resources.files("potentia.scenes") / "builtin"
    return sorted(p.name[:-5] for p in files.iterdir() if p.name.endswith(".toml"))


def builtin_text(name: str) -> str:
    """The TOML text of a built-in scene.

    Parameters
    ----------
    name : str
        One of :func:`builtin_names`.

    Returns
    -------
    str
        The scene's TOML text.

    Raises
    ------
    SceneError
        If there is no built-in scene of that name.
    """
    if name not in builtin_names():
        raise SceneError(f"no built-in scene {name!r}; built-in scenes: {', '.join(builtin_names())}")
    return (resources.files("potentia.scenes") / "builtin" / f"{name}.toml").read_text()


def load_scene(source: str | Path, overrides: dict | None = None) -> Scene:
    """Load a scene from a file path or a built-in scene name, and build it.

    ``overrides`` replace keys of ``[simulation]`` (``dt``, ``steps``,
    ``duration``, ``integrator``, ``record_every``, ``seed``, ``precision``), as
    the command line's options do. Without ``record_every`` (in the scene or the
    overrides) a frame is recorded :data:`FRAME_RATE` times per simulated
    second (:func:`record_interval`).

    Parameters
    ----------
    source : str or pathlib.Path
        A scene file (TOML), or the name of a built-in scene (:func:`builtin_names`).
    overrides : dict, optional
        Values replacing keys of ``[simulation]`` (``dt``, ``steps``, ``duration``, ``integrator``,
        ``record_every``, ``seed``, ``precision``), as the command line's options do.

    Returns
    -------
    Scene
        The validated scene, its system built.

    Raises
    ------
    SceneError
        A ValueError naming the table and key that is wrong (or the file that cannot be read).
    """
    path = Path(source)
    if not path.is_file():  # a built-in name is a built-in unless a *file* of that name exists
        if str(source) in builtin_names():
            text = builtin_text(str(source))
            return scene_from_text(text, label=f"built-in scene {source}", base_dir=Path.cwd(), overrides=overrides)
        if path.is_dir():
            raise SceneError(f"{path}: is a directory, not a scene file (name a .toml file or a built-in scene: "
                             f"{', '.join(builtin_names())})")  # fmt: skip
        if path.suffix == ".toml" or path.exists() or len(path.parts) > 1:
            raise SceneError(f"{path}: no such scene file")
        builtin_text(str(source))  # says there is no such built-in scene, and lists them
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise SceneError(f"{path}: cannot be read ({exc})") from None
    return scene_from_text(text, label=str(path), base_dir=path.resolve().parent, overrides=overrides)


def scene_from_text(text: str, label: str, base_dir: Path, overrides: dict | None = None) -> Scene:
    """Parse, validate and build a scene from TOML text (see :func:`load_scene`).

    Parameters
    ----------
    text : str
        The scene's TOML text.
    label : str
        What messages call the scene (its file, say).
    base_dir : pathlib.Path
        Where relative array files of the scene are found.
    overrides : dict, optional
        As for :func:`load_scene`.

    Returns
    -------
    Scene
        The validated scene, its system built.

    Raises
    ------
    SceneError
        A ValueError naming the table and key that is wrong, or the TOML that does not parse.
    """
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SceneError(f"{label}: not valid TOML: {exc}") from None
    ctx = _Context(label, base_dir)
    _unknown_keys(ctx, data, TOP_LEVEL, "the top level")
    bad = _non_finite(data)
    if bad is not None:
        where, value = bad
        raise ctx.error(where, f"must be finite, got {value!r}")
    if isinstance(data.get("hair"), list):  # [[hair]]: one table, written as an array of tables
        if len(data["hair"]) != 1:
            raise ctx.error("[[hair]]", f"a scene takes one hair table, got {len(data['hair'])}")
        data["hair"] = data["hair"][0]
    info = ctx.table(data, "scene")
    sim = ctx.table(data, "simulation")
    for key, value in (overrides or {}).items():
        if value is not None:
            sim[key] = value
    sources = [k for k in ("particles", *GENERATORS) if k in data]
    if len(sources) != 1:
        found = ", ".join(f"[{k}]" for k in sources) or "none"
        raise SceneError(
            f"{label}: a scene needs exactly one source of particles: [particles], [hair], [rope], "
            f"[cloth], [orbit] or [lattice] (found {found})"
        )
    source = sources[0]
    seed = ctx.value(sim, "simulation", "seed")
    structure = _particles(ctx, data) if source == "particles" else _generate(ctx, data, source, seed)
    system = _build(ctx, structure, source)
    specs = data.get("terms", [])
    if not isinstance(specs, list):
        raise ctx.error("terms", "must be an array of tables: write [[terms]]")
    for i, spec in enumerate(specs):
        term = _term(ctx, spec, i)
        try:
            system.add(term)
        except ValueError as exc:
            raise ctx.error(f"[[terms]] #{i + 1} ({spec['type']})", str(exc)) from None
    _drives(ctx, data.get("drives", []), system)
    g = np.asarray(ctx.value(sim, "simulation", "gravity"))
    if np.any(g != 0):
        system.add(term_classes.Gravity(g))
    drag = ctx.value(sim, "simulation", "drag")
    if drag > 0:
        system.add(term_classes.Drag(drag))
    report = _sag_free(ctx, data, source, system)
    dt = ctx.value(sim, "simulation", "dt")
    steps = ctx.value(sim, "simulation", "steps")
    if steps is None:
        duration = ctx.value(sim, "simulation", "duration")
        if dt > duration:
            raise ctx.error("[simulation] dt", f"dt = {dt:g} s is larger than the duration {duration:g} s, "
                            "so the run would take no step; choose a smaller dt or a longer duration")  # fmt: skip
        if duration / dt > MAX_STEPS:
            raise ctx.error("[simulation] duration", f"duration / dt = {duration / dt:.3g} steps is more than "
                            f"{MAX_STEPS:.3g}")  # fmt: skip
        steps = int(round(duration / dt))
    elif steps > MAX_STEPS:
        raise ctx.error("[simulation] steps", f"steps = {steps} is more than {MAX_STEPS:.3g}")
    name = _name(ctx, info, label)
    record_every = ctx.value(sim, "simulation", "record_every")
    integrator = ctx.value(sim, "simulation", "integrator")
    newton_tol = ctx.value(sim, "simulation", "newton_tol")
    if newton_tol is not None and integrator != "implicit_euler":
        raise ctx.error("[simulation] newton_tol", f'applies to integrator = "implicit_euler" only, not {integrator}')
    if newton_tol is not None and newton_tol >= 1:
        raise ctx.error("[simulation] newton_tol", f"must be below 1 (a relative residual), got {newton_tol!r}")
    return Scene(
        name=name,
        description=ctx.value(info, "scene", "description"),
        system=system,
        dt=dt,
        steps=steps,
        integrator=integrator,
        record_every=record_interval(dt) if record_every is None else record_every,
        seed=seed,
        precision=ctx.value(sim, "simulation", "precision"),
        units=ctx.value(sim, "simulation", "units"),
        drawing=structure.drawing,
        text=text,
        base_dir=base_dir,
        label=label,
        sag_free=report,
        newton_tol=newton_tol,
    )


# -- validation machinery -----------------------------------------------------------------
class _Context:
    def __init__(self, label: str, base_dir: Path) -> None:
        self.label, self.base_dir = label, base_dir

    def error(self, where: str, message: str) -> SceneError:
        return SceneError(f"{self.label}: {where}: {message}")

    def table(self, data: dict, name: str, fields: dict | None = None) -> dict:
        value = data.get(name, {})
        if not isinstance(value, dict):
            raise self.error(f"[{name}]", f"must be a table, got {type(value).__name__}")
        _unknown_keys(self, value, tuple(fields or SCHEMA[name]), f"[{name}]")
        return dict(value)

    def value(self, table: dict, name: str, key: str, fields: dict | None = None, where: str | None = None):
        fld = (fields or SCHEMA[name])[key]
        place = where or f"[{name}]"
        where = f"{place} {key}"
        if key not in table or table[key] is None:
            if fld.required:
                raise self.error(place, f"missing required key {key!r} ({fld.doc})")
            return fld.default
        return self.check(fld, table[key], where)

    def check(self, fld: Field, value, where: str):
        kind = fld.kind
        if kind in ("float", "int"):
            ok = isinstance(value, numbers.Real) and not isinstance(value, bool)
            if kind == "int":
                ok = ok and isinstance(value, numbers.Integral)
            if not ok:
                raise self.error(where, f"must be {'an integer' if kind == 'int' else 'a number'}, got {value!r}")
            if kind == "int" and not -(2**63) <= value < 2**63:
                raise self.error(where, f"must be a 64-bit integer, got {value!r}")
            if not math.isfinite(value):
                raise self.error(where, f"must be finite, got {value!r}")
            if fld.positive and value <= 0:
                raise self.error(where, f"must be > 0, got {value!r}")
            if fld.minimum is not None and value < fld.minimum:
                raise self.error(where, f"must be >= {fld.minimum:g}, got {value!r}")
            return float(value) if kind == "float" else int(value)
        if kind == "bool":
            if not isinstance(value, bool):
                raise self.error(where, f"must be true or false, got {value!r}")
            return value
        if kind == "str":
            if not isinstance(value, str):
                raise self.error(where, f"must be a string, got {value!r}")
            return value
        if kind == "choice":
            if value not in fld.choices:
                hint = _suggest(str(value), fld.choices)
                raise self.error(where, f"{value!r} is not one of {', '.join(fld.choices)}{hint}")
            return value
        if kind == "vec3":
            arr = self.array(value, where)
            if arr.shape != (3,) or not np.all(np.isfinite(arr)):
                raise self.error(where, f"must be three finite numbers, got {value!r}")
            return arr
        if kind == "array":
            return self.array(value, where)
        if kind == "material":
            if not isinstance(value, dict):
                raise self.error(where, "must be an inline table, e.g. { radius = 4e-5, young_modulus = 3.9e9 }")
            _unknown_keys(self, value, tuple(MATERIAL), where)
            given = {k: self.check(MATERIAL[k], v, f"{where}.{k}") for k, v in value.items()}
            try:
                return StrandMaterial(**given)
            except ValueError as exc:
                raise self.error(where, str(exc).removeprefix("StrandMaterial: ")) from None
        if kind == "motion":
            if not isinstance(value, dict):
                raise self.error(where, "must be an inline table, e.g. { times = [0.0, 1.0], rotations = [...] }")
            return self.motion(value, where)
        if kind == "tables":
            if not (isinstance(value, list) and all(isinstance(v, dict) for v in value)):
                raise self.error(where, "must be an array of tables ([[...]])")
            return value
        raise AssertionError(kind)

    def motion(self, table: dict, where: str, extra: tuple[str, ...] = ()) -> RigidMotion:
        """A :class:`~potentia.RigidMotion` from a table of MOTION keys (and ``extra`` keys, not read here)."""
        _unknown_keys(self, table, (*MOTION, *extra), where)
        if "times" not in table:
            raise self.error(where, "a motion needs times = [...] (s)")
        given = {k: self.check(MOTION[k], v, f"{where}.{k}") for k, v in table.items() if k in MOTION}
        try:
            return RigidMotion(**given)
        except ValueError as exc:
            raise self.error(where, str(exc).removeprefix("RigidMotion: ")) from None

    def array(self, value, where: str) -> np.ndarray:
        """An inline array, a file name, or {file = ..., key = ...}, relative to the scene."""
        if isinstance(value, dict):
            _unknown_keys(self, value, ("file", "key"), where)
            if "file" not in value:
                raise self.error(where, "an array table needs file = '...' (and key = '...' for .npz)")
            return self.load_file(value["file"], value.get("key"), where)
        if isinstance(value, str):
            return self.load_file(value, None, where)
        try:
            arr = np.array(value, dtype=np.float64)
        except (TypeError, ValueError):
            raise self.error(where, f"must be numbers or a nested list of numbers, got {value!r}") from None
        return arr

    def load_file(self, name: str, key: str | None, where: str) -> np.ndarray:
        path = self.base_dir / name
        try:
            found = path.is_file()
        except (OSError, ValueError):  # a name with a NUL byte, or too long
            found = False
        if not found:
            raise self.error(where, f"array file {name!r} not found in {self.base_dir}")
        label = repr(name)
        try:
            loaded = np.load(path, allow_pickle=False)
            if isinstance(loaded, np.lib.npyio.NpzFile):
                with loaded:
                    keys = list(loaded.keys())
                    if key is None and len(keys) == 1:
                        key = keys[0]
                    if key not in keys:
                        raise self.error(where, f"{name!r} holds {keys}; choose one with key = '...'")
                    loaded = loaded[key]
                    label = f"{name!r}[{key!r}]"
        except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
            if isinstance(exc, SceneError):
                raise
            raise self.error(where, f"cannot read {name!r} as .npy/.npz: {exc}") from None
        if loaded.dtype.kind not in "biuf":
            raise self.error(where, f"{label} must hold numbers, got dtype {loaded.dtype}")
        if loaded.dtype.kind == "f" and not np.all(np.isfinite(loaded)):
            i = tuple(int(j) for j in np.argwhere(~np.isfinite(loaded))[0])
            raise self.error(where, f"{label} holds a non-finite number at {list(i)}: {loaded[i]}")
        return loaded


def _name(ctx: _Context, info: dict, label: str) -> str:
    """The scene's name, which names its output files: ``[scene] name``, else the file's or built-in's name."""
    given = ctx.value(info, "scene", "name")
    name = given or (Path(label).stem if label.endswith(".toml") else label.split()[-1])
    try:
        return check.file_name(name, "name")
    except ValueError as exc:
        hint = "" if given else " (taken from the scene file's name; set [scene] name)"
        raise ctx.error("[scene] name", f"{exc}{hint}; the trajectory is written as NAME.h5 in the output "
                        "folder") from None  # fmt: skip


def _non_finite(data, where: str = "", table: str = "") -> tuple[str, float] | None:
    """The place and value of the first infinite or NaN number in parsed TOML, or None.

    Places read as in the other errors: ``[rope] stiffness``, ``[[terms]] #2 (Spring) stiffness``,
    ``[[orbit.bodies]] #2 mass``, ``[particles] positions[3][1]``. ``table`` is the dotted name of
    the table ``data`` belongs to, which names its arrays of tables.
    """
    if isinstance(data, float):
        return None if math.isfinite(data) else (where, data)
    found = None
    if isinstance(data, list) and data and all(isinstance(v, dict) for v in data):  # [[terms]], [[orbit.bodies]]
        for i, entry in enumerate(data):
            kind = f" ({entry['type']})" if isinstance(entry.get("type"), str) else ""
            found = found or _non_finite(entry, f"[[{table}]] #{i + 1}{kind}", table)
    elif isinstance(data, list):
        for i, value in enumerate(data):
            found = found or _non_finite(value, f"{where}[{i}]", table)
    elif isinstance(data, dict):
        for key, value in data.items():
            place = f"[{key}]" if not where and isinstance(value, dict) else f"{where} {key}".strip()
            found = found or _non_finite(value, place, f"{table}.{key}" if table else key)
    return found


def _suggest(key: str, allowed) -> str:
    close = difflib.get_close_matches(key, list(allowed), n=1, cutoff=0.6)
    return f"; did you mean {close[0]!r}?" if close else ""


def _unknown_keys(ctx: _Context, table: dict, allowed: tuple, where: str) -> None:
    for key in table:
        if key not in allowed:
            what = "table" if where == "the top level" else "key"
            raise ctx.error(where, f"unknown {what} {key!r}{_suggest(key, allowed)} (valid: {', '.join(allowed)})")


def _particles(ctx: _Context, data: dict) -> Structure:
    t = ctx.table(data, "particles")
    x = ctx.value(t, "particles", "positions")
    if x.ndim != 2 or x.shape[1:] != (3,):
        raise ctx.error("[particles] positions", f"must have shape (n, 3), got {x.shape}")
    v = ctx.value(t, "particles", "velocities")
    v = np.zeros_like(x) if v is None else v
    m = ctx.value(t, "particles", "masses")
    fixed = ctx.value(t, "particles", "fixed")
    if fixed is not None:
        fixed = np.asarray(fixed)
        fixed = fixed.astype(bool) if fixed.dtype == bool else fixed.astype(np.int64)
    return Structure(x, v, m, fixed, [], {})


def _hair_file(ctx: _Context, data: dict) -> Structure:
    t = ctx.table(data, "hair", HAIR_FILE)
    _one_parameterisation(ctx, t, "hair")
    kwargs = {key: ctx.value(t, "hair", key, HAIR_FILE) for key in HAIR_FILE if key in t and key != "sag_free"}
    _hair_default_material(t, kwargs)
    mesh = kwargs.pop("head_mesh", None)
    try:
        model = read_hair(ctx.base_dir / kwargs.pop("file"))
    except HairFileError as exc:
        raise ctx.error("[hair] file", str(exc)) from None
    try:
        structure = hair_from_model(model, **kwargs)
    except ValueError as exc:
        raise ctx.error("[hair]", str(exc)) from None
    return _head_mesh(ctx, structure, mesh, kwargs)


def _head_mesh(ctx: _Context, structure: Structure, mesh: str | None, kwargs: dict) -> Structure:
    """The structure with a MeshCollider of the file ``mesh`` as its head, in place of any Sphere, when one is given."""
    if mesh is None:
        return structure
    ks, kd = kwargs.get("head_stiffness", 200.0), kwargs.get("head_damping", 0.02)
    try:
        collider = term_classes.MeshCollider(ctx.base_dir / mesh, ks, kd, motion=kwargs.get("head_motion"))
    except ValueError as exc:
        raise ctx.error("[hair] head_mesh", str(exc)) from None
    structure.terms = [t for t in structure.terms if not isinstance(t, Sphere)] + [collider]
    return structure


def _one_parameterisation(ctx: _Context, t: dict, name: str) -> None:
    """Refuse a table that gives both a material and per-element keys it would replace."""
    both = [key for key in PER_ELEMENT.get(name, ()) if key in t]
    if "material" in t and both:
        raise ctx.error(f"[{name}]", f"give either material or {', '.join(PER_ELEMENT[name])}, not both "
                        f"(got material and {', '.join(both)})")  # fmt: skip


def _sag_free(ctx: _Context, data: dict, source: str, system: ParticleSystem) -> SagFreeReport | None:
    """[hair] sag_free = true: the rest shape that holds the initial strands still, once every term is added."""
    if source != "hair":
        return None
    t = data["hair"]
    if not ctx.value(t, "hair", "sag_free", HAIR_FILE if "file" in t else SCHEMA["hair"]):
        return None
    if any(key in t for key in PER_ELEMENT["hair"]):  # per-element hair has no material (_hair_default_material)
        raise ctx.error("[hair] sag_free", "needs strands of a material (remove the per-element keys: mass, "
                        "stretch_stiffness, stretch_damping, bend_stiffness)")  # fmt: skip
    try:
        return sag_free(system)
    except ValueError as exc:
        raise ctx.error("[hair] sag_free", str(exc).removeprefix("sag_free: ")) from None


def _hair_default_material(t: dict, kwargs: dict) -> None:
    """[hair] without per-element keys is real hair: ``StrandMaterial()`` unless a material is given."""
    if not any(key in t for key in PER_ELEMENT["hair"]):
        kwargs.setdefault("material", StrandMaterial())


def _memory_available() -> int | None:
    """Bytes of memory available to a new allocation (Linux's MemAvailable), None where unknown."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


def _generate(ctx: _Context, data: dict, name: str, seed: int) -> Structure:
    if name == "hair" and isinstance(data["hair"], dict) and "file" in data["hair"]:
        return _hair_file(ctx, data)
    t = ctx.table(data, name)
    _one_parameterisation(ctx, t, name)
    kwargs = {key: ctx.value(t, name, key) for key in SCHEMA[name] if key in t and key != "sag_free"}
    mesh = None
    if name == "hair":
        _hair_default_material(t, kwargs)
        mesh = kwargs.pop("head_mesh", None)
    given = n = None
    if name in COUNTS:
        keys = COUNTS[name]
        sizes = [kwargs.get(key, SCHEMA[name][key].default) for key in keys]
        n = math.prod(sizes)
        given = " × ".join(f"{key} {size}" for key, size in zip(keys, sizes, strict=True))
    if name == "lattice":
        cells = np.asarray(kwargs.get("cells", SCHEMA["lattice"]["cells"].default), dtype=float)
        if cells.shape != (3,) or np.any(cells < 1) or np.any(cells != np.round(cells)) or np.any(cells > 2**40):
            raise ctx.error("[lattice] cells", f"must be three integers >= 1, got {cells.tolist()}")
        kwargs["cells"] = cells.astype(np.int64)
        atoms = len(LATTICE_BASES[kwargs.get("kind", SCHEMA["lattice"]["kind"].default)])
        n = int(np.prod(kwargs["cells"])) * atoms
        given = f"cells {' × '.join(str(c) for c in kwargs['cells'])} × {atoms} atoms"
    if n is not None:  # refuse absurd sizes before anything is allocated
        if n > MAX_PARTICLES:
            raise ctx.error(f"[{name}]", f"{given} is {n:.3g} particles, more than the {MAX_PARTICLES:.0e} a scene "
                            "may have")  # fmt: skip
        available = _memory_available()
        if available is not None and n * BYTES_PER_PARTICLE > available:
            raise ctx.error(f"[{name}]", f"{given} is {n:.3g} particles, which need at least "
                            f"{n * BYTES_PER_PARTICLE / 2**30:.3g} GiB of memory; this machine has "
                            f"{available / 2**30:.3g} GiB available")  # fmt: skip
    if name == "orbit":
        bodies = ctx.value(t, name, "bodies")  # required: a missing table is reported here
        kwargs["bodies"] = []
        for i, body in enumerate(bodies):
            where = f"[[orbit.bodies]] #{i + 1}"
            _unknown_keys(ctx, body, tuple(BODY), where)
            kwargs["bodies"].append({k: ctx.value(body, "orbit.bodies", k, BODY, where) for k in BODY})
        if not kwargs["bodies"]:
            raise ctx.error("[orbit]", "needs at least one [[orbit.bodies]]")
    if "seed" in inspect.signature(GENERATORS[name]).parameters:
        kwargs["seed"] = seed
    try:
        structure = GENERATORS[name](**kwargs)
    except ValueError as exc:
        raise ctx.error(f"[{name}]", str(exc)) from None
    return _head_mesh(ctx, structure, mesh, kwargs)


def _build(ctx: _Context, structure: Structure, source: str) -> ParticleSystem:
    try:
        s = ParticleSystem(structure.positions, structure.velocities, structure.masses, structure.fixed,
                           box=structure.box)  # fmt: skip
        for term in structure.terms:
            s.add(term)
        for indices, motion in structure.drives:
            s.drive(indices, motion)
    except ValueError as exc:
        raise ctx.error(f"[{source}]", str(exc)) from None
    return s


def _drives(ctx: _Context, specs, system: ParticleSystem) -> None:
    """[[drives]]: particles (indices or "fixed") following a rigid motion."""
    if not isinstance(specs, list) or not all(isinstance(d, dict) for d in specs):
        raise ctx.error("drives", "must be an array of tables: write [[drives]]")
    for i, spec in enumerate(specs):
        where = f"[[drives]] #{i + 1}"
        motion = ctx.motion(spec, where, extra=("particles",))
        if "particles" not in spec:
            raise ctx.error(where, "missing required key 'particles' (indices, or \"fixed\")")
        chosen = spec["particles"]
        if chosen == "fixed":
            indices = np.flatnonzero(system.fixed & ~system.driven)
        else:
            arr = ctx.array(chosen, f"{where} particles")
            if arr.ndim != 1 or arr.size == 0 or np.any(arr != np.round(arr)):
                raise ctx.error(f"{where} particles", 'must be a list of particle indices, or "fixed"')
            indices = arr.astype(np.int64)
        try:
            system.drive(indices, motion)
        except ValueError as exc:
            raise ctx.error(where, str(exc).removeprefix("drive: ")) from None


def _term(ctx: _Context, spec, i: int):
    where = f"[[terms]] #{i + 1}"
    if not isinstance(spec, dict):
        raise ctx.error(where, "must be a table")
    kind = spec.get("type")
    if kind not in TERM_TYPES:
        hint = _suggest(str(kind), TERM_TYPES) if kind is not None else ""
        raise ctx.error(where, f"type = {kind!r} is not one of {', '.join(TERM_TYPES)}{hint}")
    where = f"[[terms]] #{i + 1} ({kind})"
    cls = getattr(term_classes, kind)
    params = inspect.signature(cls).parameters
    _unknown_keys(ctx, spec, ("type", *params), where)
    missing = [p for p, par in params.items() if par.default is inspect.Parameter.empty and p not in spec]
    if missing:
        raise ctx.error(where, f"missing required key {missing[0]!r}")
    kwargs = {}
    for key, value in spec.items():
        if key == "type":
            continue
        if key == "motion":
            kwargs[key] = ctx.check(Field("motion", None, "", _MOTION_DOC), value, f"{where} motion")
            continue
        if key == "mesh" and isinstance(value, str):  # MeshCollider's mesh file, relative to the scene
            kwargs[key] = ctx.base_dir / value
            continue
        if key == "gust" and isinstance(value, dict):  # Wind's gust = { amplitude = ..., length_scale = ..., ... }
            _unknown_keys(ctx, value, tuple(inspect.signature(term_classes.Gust).parameters), f"{where} gust")
            try:
                kwargs[key] = term_classes.Gust(**value)
            except (TypeError, ValueError) as exc:
                raise ctx.error(f"{where} gust", str(exc)) from None
            continue
        kwargs[key] = ctx.array(value, f"{where} {key}") if isinstance(value, (str, dict, list)) else value
    try:
        return cls(**kwargs)
    except ValueError as exc:
        raise ctx.error(where, str(exc)) from None
