"""Fitting the keys of a scene: what ``potentia fit SCENE --data FILE --vary KEY`` runs.

A key is a dotted path of the scene format (:mod:`potentia.scenes.schema`), as ``potentia sweep --vary``
names them: ``rope.material.young_modulus``, ``hair.material.damping_ratio``, ``terms.0.stiffness``.
``material.FIELD`` is short for the material of the scene's strands (its ``[hair]`` or ``[rope]``). The
keys a fit varies are those :func:`potentia.gradients` differentiates through: the fields of a strand
material (:data:`FIELDS`) and the parameters of a ``[[terms]]`` entry that its class lists in
:attr:`~potentia.Term.parameters`, when the scene gives them as numbers. Each trial rebuilds the scene
with the trial values written into its TOML, as a sweep's member is built.
"""

from __future__ import annotations

import copy
import math
import tomllib
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path

from .. import terms as term_classes
from ..scenes import load_scene, scene_from_text
from ..scenes.schema import MATERIAL, PER_ELEMENT, SCHEMA
from ..scenes.strands import BALANCED_FIELDS, MAX_DAMPING_RATIO, StrandMaterial
from ..sweep import toml_text
from ..sweep.members import SweepError, apply, check_key, normalise
from .driver import fit
from .recording import read_recording
from .result import FitResult
from .simulation import NEWTON_TOL

#: The fields of a strand material a fit may vary: those whose derivatives reach the terms it builds.
FIELDS = ("young_modulus", "shear_modulus", "damping_ratio", "bend_damping", "density", "radius")
#: The tables whose strands are made of a material.
STRAND_TABLES = ("hair", "rope")


class SceneFitError(ValueError):
    """A ``potentia fit`` that cannot run as asked.

    Parameters
    ----------
    argument : str
        What is wrong: ``"vary"``, ``"data"``, ``"frames"`` or ``"scene"``.
    message : str
        The one-line message.
    """

    def __init__(self, argument: str, message: str) -> None:
        super().__init__(message)
        self.argument = argument


@dataclass(frozen=True)
class Varied:
    """One key a fit varies.

    Attributes
    ----------
    key : str
        Its full dotted path (``rope.material.young_modulus``, ``terms.0.stiffness``).
    field : str
        The material field or the term's parameter it sets.
    start : float
        The value the fit starts from, in the key's unit.
    bounds : (float or None, float or None)
        Its bounds (None: unbounded).
    unit : str
        Its unit ("Pa"; "" where the scene format gives none).
    term : int or None
        The index of the [[terms]] entry, for ``terms.N.NAME``; None for a material's field.
    """

    key: str
    field: str
    start: float
    bounds: tuple[float | None, float | None]
    unit: str
    term: int | None = None  # the index of the [[terms]] entry, for terms.N.NAME


def _material_table(data: dict) -> str | None:
    """The table of the scene's strands of a material (``hair`` or ``rope``), or None."""
    for name in STRAND_TABLES:
        table = data.get(name)
        if not isinstance(table, dict):
            continue
        if name == "rope" and "material" in table:
            return name
        if name == "hair" and not any(key in table for key in PER_ELEMENT["hair"]):
            return name  # hair without per-element keys is of a material: human hair's, unless given
    return None


def resolve(key: str, data: dict, label: str, start: float | None = None) -> Varied:
    """The key ``key`` of the (normalised) scene ``data`` as a :class:`Varied`, with its start and bounds.

    Parameters
    ----------
    key : str
        ``TABLE.material.FIELD`` or ``material.FIELD`` (the material of the scene's strands), or
        ``terms.N.NAME`` (a parameter of the scene's [[terms]] #N+1 that :attr:`Term.parameters` lists).
    data : dict
        The scene's parsed TOML (:func:`potentia.sweep.members.normalise`).
    label : str
        The scene, for messages.
    start : float, optional
        The starting value, in the key's unit; default: the scene's value (or the material's default).

    Returns
    -------
    Varied
        The full key, its field, start, bounds and unit.

    Raises
    ------
    SceneFitError
        For a key that names nothing in the scene, one that a fit cannot vary (not a material field or a
        term's parameter, not a number, or a field a sag_free rest shape depends on), a table whose strands
        are not of a material, or a starting value the key cannot take.
    """
    parts = key.split(".")
    strands = _material_table(data)
    if parts[0] == "material":
        if strands is None:
            raise SceneFitError("vary", f"{key}: {label} has no strands of a material ([hair], or [rope] with "
                                "material = {...}) for it to name")  # fmt: skip
        parts = [strands, *parts]
    full = ".".join(parts)
    try:
        check_key(full, data, label)
    except SweepError as exc:
        raise SceneFitError("vary", f"{key}: {exc}") from None
    if parts[0] == "terms" and len(parts) == 3:
        return _term_key(key, full, parts, data, start)
    if len(parts) != 3 or parts[1] != "material" or parts[0] not in STRAND_TABLES or parts[2] not in FIELDS:
        raise SceneFitError("vary", f"{key} cannot be varied by a fit: it varies the fields of a strand material "
                            f"({', '.join(f'material.{f}' for f in FIELDS)}) and the parameters of [[terms]] "
                            "(terms.N.NAME), whose gradients it has")  # fmt: skip
    if parts[0] != strands:
        why = ("is built from per-element keys, not a material" if parts[0] in data
               else "is not in the scene")  # fmt: skip
        raise SceneFitError("vary", f"{key}: the scene's [{parts[0]}] {why}, so it has no {parts[2]} to vary")
    if data[parts[0]].get("sag_free") is True and parts[2] in BALANCED_FIELDS:
        raise SceneFitError("vary", f"{key} cannot be varied by a fit: the scene's [{parts[0]}] sag_free rest shape "
                            "depends on it through a static balance whose derivative is not provided")  # fmt: skip
    fld = MATERIAL[parts[2]]
    if start is None:
        start = data[parts[0]].get("material", {}).get(parts[2], fld.default)
    start = _number(key, start)
    high = MAX_DAMPING_RATIO if parts[2] == "damping_ratio" else None
    low = 0.0 if fld.positive else fld.minimum
    if start <= 0 or (high is not None and start > high):
        limits = f"in (0, {high:g}]" if high is not None else "> 0"
        raise SceneFitError("vary", f"{key} = {start:g}: a fit starts from a value {limits} (it varies the "
                            "logarithm)")  # fmt: skip
    return Varied(full, parts[2], start, (low, high), fld.unit)


def _number(key: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise SceneFitError("vary", f"{key}: a fit varies a number, and the starting value is {value!r}")
    return float(value)


def _term_key(key: str, full: str, parts: list[str], data: dict, start) -> Varied:
    """``terms.N.NAME``: a parameter that the class of [[terms]] #N+1 differentiates, with a number to start from."""
    index, name = int(parts[1]), parts[2]
    spec = data["terms"][index]
    cls = getattr(term_classes, spec["type"])
    if name not in cls.parameters:
        has = ", ".join(cls.parameters) or "none"
        raise SceneFitError("vary", f"{key} cannot be varied by a fit: {spec['type']} has no parameter {name!r} to "
                            f"differentiate (it has {has})")  # fmt: skip
    if start is None:
        if name not in spec:
            raise SceneFitError("vary", f"{key}: the scene does not set it; give a starting value ({key}=START)")
        start = spec[name]
    return Varied(full, name, _number(key, start), (None, None), "", term=index)


def _scene_terms(system, data: dict) -> list:
    """The terms of ``system`` that the scene's [[terms]] made, in their order."""
    specs = data.get("terms", [])
    sim = data.get("simulation", {})
    gravity = sim.get("gravity", SCHEMA["simulation"]["gravity"].default)
    auto = int(any(g != 0 for g in gravity)) + int(sim.get("drag", SCHEMA["simulation"]["drag"].default) > 0)
    first = len(system.terms) - len(specs) - auto
    made = list(system.terms[first : first + len(specs)])
    if [type(t).__name__ for t in made] != [spec["type"] for spec in specs]:
        raise AssertionError("the scene's [[terms]] are not where the scene puts them in its system")
    return made


def scene_builder(text: str, label: str, base_dir: Path, varied: list[Varied]) -> Callable[[dict], tuple]:
    """``build(values)`` for :func:`potentia.fit`: the scene with each key set to its value, and its targets.

    Parameters
    ----------
    text : str
        The scene's TOML.
    label : str
        The scene, for messages.
    base_dir : Path
        Where its relative files are found.
    varied : list of Varied
        The keys (:func:`resolve`); their full keys name the values.

    Returns
    -------
    callable
        ``build(values) -> (system, targets)``: ``targets[key]`` is ``(material, FIELD)`` for a material key,
        the material that built the scene's strands, and ``(term, NAME)`` for a key of [[terms]].
    """
    data = normalise(tomllib.loads(text))

    def build(values: dict) -> tuple:
        trial = copy.deepcopy(data)
        for key, value in values.items():
            apply(trial, key, float(value))
        scene = scene_from_text(toml_text.dumps(trial), label=label, base_dir=base_dir)
        system = scene.system
        targets = {}
        for v in varied:
            if v.term is None:
                targets[v.key] = (strand_material(trial, v.key.split(".")[0]), v.field)
            else:
                targets[v.key] = (_scene_terms(system, trial)[v.term], v.field)
        return system, targets

    return build


def strand_material(data: dict, table: str) -> StrandMaterial:
    """The :class:`~potentia.StrandMaterial` of the scene's ``[table]`` (``hair`` or ``rope``), as the scene makes it.

    The scene builds its own from the same keys; this one is equal to it, which is how
    :meth:`~potentia.ParticleSystem.derived_parameters` finds the terms it built.

    Parameters
    ----------
    data : dict
        The scene's parsed TOML, normalised.
    table : str
        The table whose strands are of the material.

    Returns
    -------
    StrandMaterial
        Of the table's ``material`` keys, the defaults (human hair) for the others.
    """
    given = data[table].get("material", {})
    return StrandMaterial(**{k: float(v) if isinstance(v, int | float) else v for k, v in given.items()})


def fit_scene(scene: str | Path, data: str | Path, vary: Mapping[str, float | None], *,
              frames: int | None = None, newton_tol: float | None = None, max_simulations: int = 100,
              callback=None) -> tuple[FitResult, dict[str, str]]:  # fmt: skip
    """Fit the material keys ``vary`` of ``scene`` to the motion recorded in ``data``.

    Parameters
    ----------
    scene : str or Path
        A scene file or a built-in scene's name (:func:`potentia.scenes.load_scene`); its ``[simulation] dt``
        is the fit's time step, and its ``steps`` and ``duration`` are not used (the recording's frames are).
    data : str or Path
        An H5MD trajectory recorded from a motion of the scene's particles, frame 0 its initial state.
    vary : mapping of str -> float or None
        The keys to fit (:func:`resolve`) and their starting values (None: the scene's).
    frames : int, optional
        Fit the first ``frames`` recorded frames only (default: all).
    newton_tol : float, optional
        The relative residual of each converged backward-Euler step; default: the scene's ``[simulation]
        newton_tol``, else 1e-6 (:data:`~potentia.fitting.simulation.NEWTON_TOL`).
    max_simulations : int
        The most simulations the fit may take (default 100).
    callback : callable, optional
        As :func:`potentia.fit`'s.

    Returns
    -------
    result : FitResult
        Named by the full keys.
    units : dict of str -> str
        The unit of each key ("Pa", "" for a ratio).

    Raises
    ------
    SceneFitError
        For keys that cannot be varied, a data file that cannot be read or does not match the scene,
        or a scene whose integrator is not implicit Euler.
    SceneError
        For a scene that cannot be built.
    """
    built = load_scene(scene)
    if built.integrator != "implicit_euler":
        raise SceneFitError("scene", f"{built.label}: [simulation] integrator = {built.integrator}; a fit "
                            "differentiates converged implicit Euler steps (integrator = "
                            '"implicit_euler")')  # fmt: skip
    parsed = normalise(tomllib.loads(built.text))
    varied: dict[str, Varied] = {}
    for key, start in vary.items():
        v = resolve(key, parsed, built.label, start)
        if v.key in varied:
            raise SceneFitError("vary", f"{key}: {v.key} is varied twice")
        varied[v.key] = v
    if not varied:
        raise SceneFitError("vary", "name at least one key to vary (--vary material.young_modulus, say)")
    try:
        recording = read_recording(data)
        if recording.particles != built.system.n:
            raise SceneFitError("data", f"{data} holds {recording.particles} particles; {built.label} builds "
                                f"{built.system.n}")  # fmt: skip
        recording.on_grid(built.dt)
    except ValueError as exc:  # TrajectoryFileError included
        raise SceneFitError("data", str(exc).removeprefix("trajectory: ")) from None
    build = scene_builder(built.text, built.label, built.base_dir, list(varied.values()))
    try:
        result = fit(build, recording, {k: v.start for k, v in varied.items()},
                     {k: v.bounds for k, v in varied.items()}, dt=built.dt, frames=frames,
                     newton_tol=newton_tol or built.newton_tol or NEWTON_TOL,
                     max_simulations=max_simulations, callback=callback)  # fmt: skip
    except ValueError as exc:
        text = str(exc)
        if text.startswith("trajectory: "):
            raise SceneFitError("data", text.removeprefix("trajectory: ")) from None
        if text.startswith("frames"):
            raise SceneFitError("frames", text) from None
        raise SceneFitError("vary", text) from None  # a key whose target cannot be differentiated, say
    return result, {k: v.unit for k, v in varied.items()}
