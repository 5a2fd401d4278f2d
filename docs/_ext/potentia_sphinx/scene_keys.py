"""``.. potentia-scene-keys::``: the reference of the scene format, generated from :mod:`potentia.scenes.schema`.

Without an argument the directive writes every table, each under a title of its own; with table names
(``simulation hair-file material``, the names of :func:`tables`, or ``terms``) it writes those tables
only, untitled; ``builtins`` is the list of built-in scenes.
The text is made from the same :class:`~potentia.scenes.schema.Field` records that the scene loader
validates against and ``potentia scene --reference`` prints.
"""

from __future__ import annotations

import tomllib

from potentia.scenes import builtin_names, builtin_text, schema

from . import GeneratedDirective
from ._rst import escape, list_table, literal, title


def tables() -> dict[str, tuple[str, str, dict]]:
    """Every table of the format: name -> (title, what it is, its fields), in the order of the reference."""
    out = {name: (f"[{name}]", "", fields) for name, fields in schema.SCHEMA.items()}
    out["scene"] = ("[scene]", "The scene's name and description.", schema.SCHEMA["scene"])
    out["simulation"] = ("[simulation]", "Time stepping, recording and the fields every particle feels.",
                         schema.SCHEMA["simulation"])  # fmt: skip
    out["particles"] = ("[particles]", "Particles given one by one: arrays inline, or .npy/.npz files beside "
                        "the scene.", schema.SCHEMA["particles"])  # fmt: skip
    out["hair"] = ("[hair]", "Generated strands of hair on a spherical head.", schema.SCHEMA["hair"])
    out["rope"] = ("[rope]", "A rope (a chain of springs) between two points.", schema.SCHEMA["rope"])
    out["cloth"] = ("[cloth]", "A rectangular cloth of structural, shear and skip-one springs.", schema.SCHEMA["cloth"])
    out["lattice"] = ("[lattice]", "A periodic box filled with a cubic lattice of atoms (potentia.scenes.generators."
                      "lattice).", schema.SCHEMA["lattice"])  # fmt: skip
    out["orbit"] = ("[orbit]", "Bodies under their mutual gravity (potentia.AllPairsPowerLaw).", schema.SCHEMA["orbit"])
    out["hair-file"] = ("[hair] with file = '...'", "A .hair model (Cem Yuksel's format) as the initial and "
                        "rest shape, instead of generated strands.", schema.HAIR_FILE)  # fmt: skip
    out["orbit-bodies"] = ("[[orbit.bodies]]", "One table per body of an [orbit].", schema.BODY)
    out["material"] = ("material = { ... }", "The strands' material, in [hair] and [rope] "
                       "(potentia.StrandMaterial); any subset, the rest human hair's.", schema.MATERIAL)  # fmt: skip
    out["motion"] = ("head_motion = { ... }, motion = { ... }", "A rigid motion of keyframes (potentia.RigidMotion): "
                     "the head's in [hair], a collider's in [[terms]].", schema.MOTION)  # fmt: skip
    out["drives"] = ("[[drives]]", "Particles that follow a rigid motion exactly (any number of tables).",
                     schema.DRIVE)  # fmt: skip
    return out


def shown_default(fld: schema.Field) -> str:
    """The default of a key as the reference shows it: a TOML value, 'required', or what it is derived from."""
    if fld.required:
        return "required"
    if fld.shown_default:
        return escape(fld.shown_default)
    if fld.default is None:
        return "none"
    if isinstance(fld.default, bool):
        return literal(str(fld.default).lower())
    if isinstance(fld.default, tuple):
        return literal("[" + ", ".join(_number(v) for v in fld.default) + "]")
    if isinstance(fld.default, str):
        return literal(f'"{fld.default}"')
    return literal(_number(fld.default))


def _number(value) -> str:
    """A number as TOML would take it, to 6 significant digits (1/240 s: 0.00416667)."""
    return f"{value:.6g}" if isinstance(value, float) and value != int(value) else repr(value)


def field_doc(fld: schema.Field) -> str:
    """The description of a key, with its choices and bounds."""
    text = escape(fld.doc)
    if fld.choices:
        text += "; one of " + ", ".join(literal(f'"{c}"') for c in fld.choices)
    if fld.positive:
        text += "; > 0"
    elif fld.minimum is not None:
        text += f"; ≥ {fld.minimum:g}"
    return text


def table_lines(fields: dict) -> list[str]:
    """The list-table of one scene table's keys: key, default, unit, meaning."""
    rows = [[literal(key), shown_default(fld), escape(fld.unit) or "—", field_doc(fld)] for key, fld in fields.items()]
    return list_table(["key", "default", "unit", "meaning"], rows, widths=[16, 18, 10, 56])


def terms_lines() -> list[str]:
    """The ``[[terms]]`` tables: their types, whose other keys are the class's arguments."""
    types = ", ".join(f":class:`~potentia.{t}`" for t in schema.TERM_TYPES)
    return [f"``type`` is one of {types}. The other keys of the table are the arguments of that class (its "
            "API reference lists them, with their units); arrays may be inline or ``.npy``/``.npz`` files beside "
            "the scene, and a collider takes ``motion = { ... }``.", ""]  # fmt: skip


def builtins_lines() -> list[str]:
    """The built-in scenes, each with the description its file gives (what ``potentia scenes`` lists)."""
    rows = []
    for name in builtin_names():
        description = tomllib.loads(builtin_text(name)).get("scene", {}).get("description", "")
        rows.append([literal(name), escape(description)])
    return list_table(["scene", "what it is"], rows, widths=[16, 84])


def scene_keys_rst(names: list[str] | None = None, underline: str = "~") -> list[str]:
    """The reference of the given tables (all, each titled, when None), as reStructuredText lines."""
    known = tables()
    if names is not None:
        extra = {"terms": terms_lines, "builtins": builtins_lines}
        unknown = [n for n in names if n not in known and n not in extra]
        if unknown:
            raise ValueError(f"potentia-scene-keys: unknown table {unknown[0]!r}; known: "
                             f"{', '.join([*known, *extra])}")  # fmt: skip
        out = []
        for name in names:
            out += extra[name]() if name in extra else table_lines(known[name][2])
        return out
    out = []
    for head, what, fields in known.values():
        out += title(head, underline)
        if what:
            out += [escape(what), ""]
        out += table_lines(fields)
    return out + title("[[terms]]", underline) + terms_lines()


class SceneKeysDirective(GeneratedDirective):
    """``.. potentia-scene-keys:: [TABLE ... | builtins]``: tables of the scene format (all, titled, by default)."""

    generate = staticmethod(scene_keys_rst)

    def depends_on(self) -> list[str]:
        return [schema.__file__]
