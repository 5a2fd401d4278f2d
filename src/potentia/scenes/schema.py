"""The scene format: every table and key a scene file may hold, with its kind, default, unit and meaning.

The data here is what :mod:`potentia.scenes.scene` validates a scene against and builds it from, and
what ``potentia scene --reference`` prints (:func:`reference`): :data:`SCHEMA` (the tables of a scene),
:data:`HAIR_FILE`, :data:`BODY`, :data:`MATERIAL`, :data:`MOTION` and :data:`DRIVE` (the tables within
them), and the limits a scene is held to.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from ..integrators import INTEGRATORS
from ..io.h5md import PRECISIONS
from .generators import CLOTH_FIXED, GROWTH, HAIR_UP, LATTICE_BASES
from .strands import MAX_DAMPING_RATIO, MODELS
from .units import UNIT_SYSTEMS


@dataclass(frozen=True)
class Field:
    """One key of a scene table: its kind, default, unit and documentation."""

    kind: str  # "float", "int", "bool", "str", "vec3", "array", "choice", "tables", "material"
    default: Any = None
    unit: str = ""
    doc: str = ""
    minimum: float | None = None  # inclusive
    positive: bool = False
    choices: tuple = ()
    required: bool = False
    shown_default: str = ""  # how the reference describes a default that is not a value (None: derived)


#: Frames per simulated second recorded by a scene that does not set ``record_every``.
FRAME_RATE = 60.0


def record_interval(dt: float, rate: float = FRAME_RATE) -> int:
    """Steps of ``dt`` seconds between frames recorded at ``rate`` frames per second: max(1, round(1 / (rate dt))).

    >>> record_interval(1 / 240), record_interval(1e-3), record_interval(0.1)
    (4, 17, 1)
    """
    return max(1, round(1.0 / (rate * dt)))


def _f(default, unit, doc, **kw):
    return Field("float", default, unit, doc, **kw)


def _i(default, doc, **kw):
    return Field("int", default, "", doc, **kw)


#: The keys of a ``material = {...}`` inline table (:class:`~potentia.StrandMaterial`).
MATERIAL = {
    "density": _f(1320.0, "kg/m³", "density ρ of the strand", positive=True),
    "radius": _f(4e-5, "m", "radius r of its circular cross-section", positive=True),
    "young_modulus": _f(3.9e9, "Pa", "Young's modulus E", positive=True),
    "shear_modulus": _f(0.89e9, "Pa", "shear modulus G of twisting (human hair: Robbins 2012)", positive=True),
    "damping_ratio": _f(0.1, "", f"stretch damping, a ratio of critical in [0, {MAX_DAMPING_RATIO:g}]", minimum=0.0),
    "bend_damping": _f(0.0, "s", "retardation time τ of viscous bending: moment E I (κ + τ κ̇)", minimum=0.0),
}
_MATERIAL_DOC = (
    "the strands' material: an inline table of density, radius, young_modulus, shear_modulus, damping_ratio, "
    "bend_damping (any subset; the rest are human hair's); sets masses, stiffness and damping"
)
_PER_ELEMENT_MASS = "mass of each particle (this key or the next three: per-element hair, no material)"
_HAIR_MATERIAL_DEFAULT = "human hair, the defaults below, unless a per-element key is given"
_MODEL_DOC = ("how a material's strands bend: elastic-rod (potentia.ElasticRod: both axes and twist, so curls hold) "
              "or bend-spring (the note's §6 angles only)")  # fmt: skip
_SAG_FREE_DOC = ("set the rest lengths, angles and twists so that the initial strands hang in equilibrium under "
                 "gravity, the fields and the head (potentia.sag_free; needs a material)")  # fmt: skip
#: The keys of a ``motion = {...}`` inline table and of ``[[drives]]`` (:class:`~potentia.RigidMotion`).
MOTION = {
    "times": Field("array", None, "s", "keyframe times, increasing", required=True),
    "translations": Field("array", None, "m", "(K, 3) translation at each keyframe (default none)"),
    "rotations": Field("array", None, "rad", "(K, 3) rotation vectors (axis × angle) about center (default none)"),
    "center": Field("vec3", (0.0, 0.0, 0.0), "m", "the point the rotations turn about"),
}
_MOTION_DOC = ("a rigid motion: an inline table of times, translations, rotations, center (potentia.RigidMotion; "
               "cubic between keyframes, still outside them)")  # fmt: skip
DRIVE = {"particles": Field("array", None, "", 'indices of the particles to drive, or "fixed" for every fixed one',
                            required=True), **MOTION}  # fmt: skip
_HEAD_MESH_DOC = ("a closed mesh (OBJ, PLY, STL, relative to the scene) that collides with the hair in place of "
                  "the sphere, with head_stiffness and head_damping (potentia.MeshCollider)")  # fmt: skip
#: Per-element keys of each generator that a material replaces (giving both is refused).
PER_ELEMENT = {
    "hair": ("mass", "stretch_stiffness", "stretch_damping", "bend_stiffness"),
    "rope": ("mass", "stiffness", "damping", "bend_stiffness", "length"),
}

SCHEMA: dict[str, dict[str, Field]] = {
    "scene": {
        "name": Field(
            "str",
            "",
            "",
            "name shown in summaries and file names (NAME.h5 in --out): a plain file "
            "name, without / or \\ or control characters; empty: the scene file's name",
        ),
        "description": Field("str", "", "", "one line about the scene"),
    },
    "simulation": {
        "dt": _f(1 / 240, "s", "time step", positive=True),
        "duration": _f(1.0, "s", "simulated time (ignored when steps is given)", positive=True),
        "steps": _i(None, "number of steps (overrides duration)", minimum=0),
        "integrator": Field("choice", "implicit_euler", "", "time integrator", choices=tuple(INTEGRATORS)),
        "newton_tol": _f(
            None,
            "",
            "implicit_euler only: iterate each step's Newton method on the full backward-Euler equations to this "
            "relative residual (potentia.ImplicitEuler(newton_tol=...), the steps potentia fit differentiates)",
            positive=True,
            shown_default="none: the linearised step",
        ),
        "record_every": _i(
            None,
            "record a frame every this many steps",
            minimum=1,
            shown_default=f"{FRAME_RATE:g} frames per simulated second: max(1, round(1 / ({FRAME_RATE:g} dt))) steps",
        ),
        "precision": Field(
            "choice",
            "float64",
            "",
            "how positions and velocities are stored in the trajectory "
            "file (float32: half the size; the last frame is also kept in float64, so resume "
            "stays exact)",
            choices=PRECISIONS,
        ),
        "units": Field(
            "choice",
            UNIT_SYSTEMS[0],
            "",
            "the units of the scene's numbers: SI (the units listed here), or reduced (units of the scene's own, "
            "e.g. Lennard-Jones σ, m, ε and τ; summaries then print energies in ε and times in τ, not J and s)",
            choices=UNIT_SYSTEMS,
        ),
        "gravity": Field("vec3", (0.0, 0.0, -9.81), "m/s²", "uniform gravitational acceleration ([0, 0, 0]: none)"),
        "drag": _f(0.0, "kg/s", "linear air drag on every particle", minimum=0.0),
        "seed": _i(0, "seed of the random parts of generators", minimum=0),
    },
    "particles": {
        "positions": Field("array", None, "m", "(n, 3) positions", required=True),
        "velocities": Field("array", None, "m/s", "(n, 3) velocities (default zeros)"),
        "masses": Field("array", 1.0, "kg", "mass of each particle, or one for all"),
        "fixed": Field("array", None, "", "indices (or a bool mask) of particles that never move"),
    },
    "hair": {
        "strands": _i(300, "number of strands", minimum=1),
        "points": _i(16, "points per strand", minimum=3),
        "length": _f(0.25, "m", "strand length", positive=True),
        "head_radius": _f(0.1, "m", "radius of the spherical head at the origin", positive=True),
        "curl": _f(0.0, "m", "radius of the helical curl of the initial strands", minimum=0.0),
        "curl_turns": _f(3.0, "", "turns of the curl along a strand", minimum=0.0),
        "grow": Field(
            "choice",
            "out",
            "",
            "strands leave the head along its normal (out) or hang from their roots "
            "(down: hanging curls, for roots below the equator)",
            choices=GROWTH,
        ),
        "root_latitudes": Field("array", (20.0, 90.0), "°", "the band of latitudes [lowest, highest] of the roots"),
        "curl_start": _f(0.2, "", "fraction of each strand, from the root, over which the curl grows in", minimum=0.0),
        "fixed_points": _i(
            2, "points fixed at the root of each strand (3 also holds a curl's turn about its root)", minimum=2
        ),
        "strand_model": Field("choice", "elastic-rod", "", _MODEL_DOC, choices=MODELS),
        "sag_free": Field("bool", False, "", _SAG_FREE_DOC),
        "mass": _f(1e-4, "kg", _PER_ELEMENT_MASS, positive=True),
        "stretch_stiffness": _f(50.0, "N/m", "stiffness of the stretch springs", minimum=0.0),
        "stretch_damping": _f(0.01, "N s/m", "damping of the stretch springs", minimum=0.0),
        "bend_stiffness": _f(2e-4, "J", "BendSpring stiffness k (k/2 per rad² near straight)", minimum=0.0),
        "head_stiffness": _f(200.0, "N/m", "penalty stiffness of the head collider", minimum=0.0),
        "head_damping": _f(0.02, "N s/m", "damping of the head collider", minimum=0.0),
        "material": Field("material", None, "", _MATERIAL_DOC, shown_default=_HAIR_MATERIAL_DEFAULT),
        "head_mesh": Field("str", None, "", _HEAD_MESH_DOC, shown_default="none: the sphere of head_radius"),
        "head_motion": Field(
            "motion",
            None,
            "",
            _MOTION_DOC + "; moves the head and drives the roots",
            shown_default="none: the head stands still",
        ),
    },
    "rope": {
        "start": Field("vec3", (0.0, 0.0, 0.0), "m", "first end"),
        "end": Field("vec3", (1.0, 0.0, 0.0), "m", "second end"),
        "points": _i(40, "number of particles", minimum=2),
        "length": _f(None, "m", "rest length (default: the distance between the ends)", positive=True),
        "mass": _f(0.005, "kg", "mass of each particle", positive=True),
        "stiffness": _f(2000.0, "N/m", "stiffness of each segment", minimum=0.0),
        "damping": _f(0.05, "N s/m", "damping of each segment", minimum=0.0),
        "bend_stiffness": _f(0.0, "J", "BendSpring stiffness (0: none)", minimum=0.0),
        "fixed": Field("choice", "both", "", "which ends are fixed", choices=("both", "start", "end", "none")),
        "material": Field("material", None, "", _MATERIAL_DOC, shown_default="none (the per-element keys)"),
    },
    "cloth": {
        "width": _f(1.0, "m", "extent along x", positive=True),
        "height": _f(1.0, "m", "extent along −z", positive=True),
        "nx": _i(30, "particles along x", minimum=2),
        "ny": _i(30, "particles along z", minimum=2),
        "origin": Field("vec3", (0.0, 0.0, 0.0), "m", "position of the top-left corner"),
        "mass": _f(0.001, "kg", "mass of each particle", positive=True),
        "stiffness": _f(60.0, "N/m", "structural springs", minimum=0.0),
        "shear_stiffness": _f(10.0, "N/m", "diagonal springs", minimum=0.0),
        "bend_stiffness": _f(0.5, "N/m", "skip-one springs (0: none)", minimum=0.0),
        "damping": _f(0.02, "N s/m", "damping of every spring", minimum=0.0),
        "fixed": Field("choice", "top-corners", "", "which particles are fixed", choices=CLOTH_FIXED),
    },
    "lattice": {
        "kind": Field("choice", "fcc", "", "lattice of the cubic unit cell", choices=tuple(LATTICE_BASES)),
        "cells": Field("array", (10, 10, 10), "", "unit cells along x, y, z (the box is cells × a)"),
        "density": _f(
            0.8442, "atoms per volume", "number density (a = (atoms per cell / density)^(1/3))", positive=True
        ),
        "temperature": _f(1.44, "energy / k_B", "Maxwell–Boltzmann temperature, zero net momentum", minimum=0.0),
        "mass": _f(1.0, "mass", "mass of each atom", positive=True),
        "boltzmann": _f(
            1.0, "energy per temperature", "k_B: 1 in reduced units, 1.380649e-23 J/K in SI", positive=True
        ),
    },
    "orbit": {
        "G": _f(6.674e-11, "m³/(kg s²)", "gravitational constant", positive=True),
        "bodies": Field(
            "tables", None, "", "[[orbit.bodies]] with mass (kg), position (m), velocity (m/s)", required=True
        ),  # fmt: skip
    },
}
HAIR_FILE = {
    "file": Field("str", None, "", "a .hair file (relative to the scene) whose strands are the initial and rest shape",
                  required=True),
    "subsample": _i(1, "keep every this many points of each strand (and its tip)", minimum=1),
    "max_strands": _i(None, "keep at most this many strands, evenly spread through the file", minimum=1),
    "scale": _f(1.0, "m per file unit", "scale of the model's coordinates", positive=True),
    "translate": Field("vec3", (0.0, 0.0, 0.0), "m", "added to every point after scaling"),
    "up": Field("choice", "z", "", "the model's up axis (y: turned onto z)", choices=HAIR_UP),
    "mass": _f(1e-4, "kg", _PER_ELEMENT_MASS, positive=True),
    "stretch_stiffness": _f(50.0, "N/m", "stiffness of the stretch springs", minimum=0.0),
    "stretch_damping": _f(0.01, "N s/m", "damping of the stretch springs", minimum=0.0),
    "bend_stiffness": _f(2e-4, "J", "BendSpring stiffness k, rest angles from the file", minimum=0.0),
    "fixed_points": _i(2, "points fixed at the root of each strand", minimum=0),
    "strand_model": Field("choice", "elastic-rod", "", _MODEL_DOC, choices=MODELS),
    "sag_free": Field("bool", False, "", _SAG_FREE_DOC),
    "head_radius": _f(None, "m", "radius of a spherical head collider (default: none)", positive=True),
    "head_center": Field("vec3", (0.0, 0.0, 0.0), "m", "centre of the head collider"),
    "head_stiffness": _f(200.0, "N/m", "penalty stiffness of the head collider", minimum=0.0),
    "head_damping": _f(0.02, "N s/m", "damping of the head collider", minimum=0.0),
    "material": Field("material", None, "", _MATERIAL_DOC, shown_default=_HAIR_MATERIAL_DEFAULT),
    "head_mesh": Field("str", None, "", _HEAD_MESH_DOC, shown_default="none: the sphere of head_radius, if given"),
    "head_motion": Field("motion", None, "", _MOTION_DOC + "; moves the head and drives the roots",
                         shown_default="none: the head stands still"),
}  # fmt: skip
BODY = {
    "mass": _f(None, "kg", "mass", positive=True, required=True),
    "position": Field("vec3", None, "m", "position", required=True),
    "velocity": Field("vec3", (0.0, 0.0, 0.0), "m/s", "velocity"),
}
TERM_TYPES = ("Spring", "ZeroLengthSpring", "DistanceSquared", "Distance", "PowerLaw", "BendSpring", "BendDamper",
              "Plane", "Sphere", "MeshCollider", "Gravity", "Drag", "Wind",
              "HairInteraction", "LennardJones")  # fmt: skip
TOP_LEVEL = (*SCHEMA, "terms", "drives")
#: More particles than this are refused: 10⁹ particles need 24 GB for their positions alone.
MAX_PARTICLES = 10**9
#: A lower bound on the memory a generated particle takes (its state, mass, elements and
#: Jacobian blocks; an implicit step needs about 3 KiB): scenes that cannot fit are refused
#: when loaded, rather than killed by the kernel part-way.
BYTES_PER_PARTICLE = 1024
#: The keys whose product is a generator's particle count.
COUNTS = {"rope": ("points",), "cloth": ("nx", "ny"), "hair": ("strands", "points")}
#: More steps than this are refused (duration / dt that large is a typo, and overflows step counts).
MAX_STEPS = 2**53


def reference() -> str:
    """Every table and key of the scene format, with default and unit.

    Returns
    -------
    str
        The reference as text, one line per key (what ``potentia scene --reference`` prints).
    """
    lines = ["Units are SI, as listed, unless [simulation] units = \"reduced\": then the numbers are in units of the "
             "scene's own.", ""]  # fmt: skip
    tables = [(f"[{name}]", fields) for name, fields in SCHEMA.items()]
    tables += [("[hair] with file = '...': a .hair model instead of generated strands", HAIR_FILE),
               ("[[orbit.bodies]]", BODY),
               ("material = { ... } of [hair] and [rope] (potentia.StrandMaterial; any subset)", MATERIAL),
               ("head_motion = { ... } of [hair], motion = { ... } of a collider in [[terms]]", MOTION),
               ("[[drives]]: particles that follow a rigid motion (any number of tables)", DRIVE)]  # fmt: skip
    for header, fields in tables:
        lines.append(header)
        for key, fld in fields.items():
            shown = str(fld.default).lower() if isinstance(fld.default, bool) else repr(fld.default)  # TOML's false
            default = "required" if fld.required else fld.shown_default or (
                "none" if fld.default is None else shown)  # fmt: skip
            choices = f" one of {', '.join(fld.choices)};" if fld.choices else ""
            unit = f" [{fld.unit}]" if fld.unit else ""
            lines.append(f"  {key:<18} {fld.doc}{unit};{choices} default {default}")
        lines.append("")
    lines.append("[[terms]]  type = one of " + ", ".join(TERM_TYPES) + "; the other keys are the class's")
    lines.append("           arguments (see help(potentia.NAME)); arrays may be inline or files")
    return "\n".join(lines)
