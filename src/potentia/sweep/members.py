"""The members of a sweep: ``--vary``, ``--zip`` and ``--seeds`` expanded into runs with stable names.

A member is the base scene with some of its keys replaced (dotted paths such as ``rope.stiffness``,
``simulation.dt`` or ``terms.0.stiffness``) and its ``[simulation] seed`` set. Its name is derived from
those values alone, ``rope.stiffness=2000_seed=0``, so the same sweep names its members the same way every
time it runs, which is how a second run finds the members that are complete and the ones to resume.
"""

from __future__ import annotations

import copy
import hashlib
import inspect
import itertools
import re
import tomllib
from dataclasses import dataclass

from .. import terms as term_classes
from ..scenes.generators import GENERATORS
from ..scenes.scene import BODY, DRIVE, HAIR_FILE, MATERIAL, MOTION, SCHEMA, _suggest
from . import toml_text

#: Member names longer than this keep this many characters and end in a hash of the whole.
MAX_NAME = 100
#: Characters a member name keeps as they are; others become "-" (and the name gets a hash).
_UNSAFE = re.compile(r"[^A-Za-z0-9._=+-]+")
_ENDS = re.compile(r"^[^A-Za-z0-9._=+-]+|[^A-Za-z0-9._=+-]+$")
#: The key ``--seeds`` sets; it is not varied with ``--vary``.
SEED_KEY = "simulation.seed"


class SweepError(ValueError):
    """A sweep that cannot be run as asked: a bad ``--vary``, an unknown key, bad options (one line)."""


@dataclass(frozen=True)
class Member:
    """One run of a sweep.

    Attributes
    ----------
    name : str
        Stable and file-system safe, e.g. ``rope.stiffness=2000_seed=0``; the member's folder.
    overrides : dict
        Each varied key (a dotted path) and its value for this member.
    seed : int
        The member's ``[simulation] seed``.
    text : str
        The member's scene: the base scene with the overrides and the seed, as TOML.
    """

    name: str
    overrides: dict
    seed: int
    text: str

    @property
    def description(self) -> str:
        """The overrides and seed as one line of TOML: ``{"rope.stiffness" = 2000, seed = 0}``."""
        return toml_text.literal({**self.overrides, "seed": self.seed})


# -- the command line's KEY=V1,V2,... ------------------------------------------------------
def split_values(text: str) -> list[str]:
    """Split ``V1,V2,...`` at the commas outside brackets, braces and quotes.

    >>> split_values('1,[2, 3],"a,b",{x = 1}')
    ['1', '[2, 3]', '"a,b"', '{x = 1}']
    """
    items, depth, start, quote, i = [], 0, 0, "", 0
    while i < len(text):
        c = text[i]
        if quote:
            if c == "\\" and quote == '"':
                i += 1
            elif c == quote:
                quote = ""
        elif c in "\"'":
            quote = c
        elif c in "[{":
            depth += 1
        elif c in "]}":
            depth -= 1
            if depth < 0:
                raise SweepError(f"{text!r}: a {c!r} closes nothing")
        elif c == "," and depth == 0:
            items.append(text[start:i].strip())
            start = i + 1
        i += 1
    if quote or depth:
        raise SweepError(f"{text!r}: {'a string' if quote else 'a bracket or brace'} is not closed")
    items.append(text[start:].strip())
    return items


def parse_literal(text: str, key: str) -> object:
    """One TOML literal (``2000``, ``1e-3``, ``"start"``, ``[1, 0, 0]``, ``{density = 1000}``) as Python."""
    hint = ""
    if re.fullmatch(r"[A-Za-z_][A-Za-z0-9_.-]*", text) and text not in ("true", "false", "inf", "nan"):
        hint = f" (strings need quotes: {key}='\"{text}\"')"
    if "\n" in text or "\r" in text:
        raise SweepError(f"--vary {key}: {text!r} is not a TOML literal: it spans lines")
    try:
        parsed = tomllib.loads(f"v = {text}")
    except tomllib.TOMLDecodeError as exc:
        raise SweepError(f"--vary {key}: {text!r} is not a TOML literal ({exc}){hint}") from None
    if list(parsed) != ["v"]:
        raise SweepError(f"--vary {key}: {text!r} is not one TOML literal")
    return parsed["v"]


def parse_vary(text: str) -> tuple[str, list]:
    """``KEY=V1,V2,...`` as the key and its values, each a TOML literal.

    >>> parse_vary('rope.fixed="both","start"')
    ('rope.fixed', ['both', 'start'])
    """
    key, sep, values = text.partition("=")
    key = key.strip()
    if not sep or not key:
        raise SweepError(f"--vary {text!r}: expected KEY=V1,V2,... (for example --vary rope.stiffness=500,1000,2000)")
    if not values.strip():
        raise SweepError(f"--vary {text!r}: {key} has no values (expected KEY=V1,V2,...)")
    try:
        items = split_values(values)
    except SweepError as exc:
        raise SweepError(f"--vary {key}: {exc}") from None
    for item in items:
        if not item:
            raise SweepError(f"--vary {text!r}: an empty value (two commas in a row, or one at an end)")
    return key, [parse_literal(item, key) for item in items]


# -- the keys of a scene ----------------------------------------------------------------------
def normalise(data: dict) -> dict:
    """Parsed scene TOML as :func:`~potentia.scenes.load_scene` reads it: ``[[hair]]`` of one table is ``[hair]``."""
    data = copy.deepcopy(data)
    if isinstance(data.get("hair"), list) and len(data["hair"]) == 1:
        data["hair"] = data["hair"][0]
    return data


def _nested(prefix: str, fields: dict) -> list[str]:
    """Keys of a table and of its inline tables (material, motion)."""
    keys = []
    for name, fld in fields.items():
        keys.append(f"{prefix}.{name}")
        sub = {"material": MATERIAL, "motion": MOTION}.get(fld.kind)
        keys += [f"{prefix}.{name}.{k}" for k in sub or ()]
    return keys


def valid_keys(data: dict) -> list[str]:
    """Every dotted key a member may set in the (normalised) scene ``data``, ``simulation.seed`` aside."""
    keys = [k for k in _nested("scene", SCHEMA["scene"]) + _nested("simulation", SCHEMA["simulation"])
            if k != SEED_KEY]  # fmt: skip
    for source in ("particles", *GENERATORS):
        if source not in data:
            continue
        table = data[source]
        fields = HAIR_FILE if source == "hair" and isinstance(table, dict) and "file" in table else SCHEMA[source]
        keys += _nested(source, fields)
        if source == "orbit" and isinstance(table, dict) and isinstance(table.get("bodies"), list):
            keys += [f"orbit.bodies.{i}.{k}" for i in range(len(table["bodies"])) for k in BODY]
    terms = data.get("terms", [])
    for i, spec in enumerate(terms if isinstance(terms, list) else []):
        cls = getattr(term_classes, spec.get("type", ""), None) if isinstance(spec, dict) else None
        if cls is None:
            continue
        for p in inspect.signature(cls).parameters:
            keys.append(f"terms.{i}.{p}")
            if p == "motion":
                keys += [f"terms.{i}.motion.{k}" for k in MOTION]
            elif p == "gust":
                keys += [f"terms.{i}.gust.{k}" for k in inspect.signature(term_classes.Gust).parameters]
    drives = data.get("drives", [])
    for i in range(len(drives) if isinstance(drives, list) else 0):
        keys += [f"drives.{i}.{k}" for k in DRIVE]
    return keys


def check_key(key: str, data: dict, label: str) -> None:
    """Refuse a key that names nothing in the scene, with the closest valid one."""
    if key == SEED_KEY:
        raise SweepError(f"{key!r} is set by --seeds N (seeds 0..N-1), not by --vary")
    keys = valid_keys(data)
    if key not in keys:
        hint = _suggest(key, keys) or " (potentia scene --reference lists the keys of each table)"
        raise SweepError(f"{key!r} names no key of {label}{hint}")


def apply(data: dict, key: str, value) -> None:
    """Set the dotted ``key`` of ``data`` to ``value``, creating the tables on the way."""
    parts = key.split(".")
    node = data
    for part in parts[:-1]:
        if isinstance(node, list):
            node = node[int(part)]
        else:
            if not isinstance(node.get(part), dict | list):
                node[part] = {}
            node = node[part]
    last = parts[-1]
    if isinstance(node, list):
        node[int(last)] = value
    else:
        node[last] = value


# -- members -----------------------------------------------------------------------------------
def _shown(value) -> str:
    return value if isinstance(value, str) else toml_text.literal(value)


def _safe(text: str) -> str:
    """``text`` without spaces, and without other unsafe characters at its ends; "-" for them within."""
    return _UNSAFE.sub("-", _ENDS.sub("", text.replace(" ", "")))


def member_name(overrides: dict, seed: int) -> str:
    """The member's stable, file-system-safe name: ``KEY=VALUE_..._seed=N``.

    Characters other than letters, digits and ``._=+-`` become ``-``; a name that needed that, or is
    longer than :data:`MAX_NAME`, ends in ``_`` and 10 hex digits of a hash of the overrides, so two
    members never share a name.

    >>> member_name({"rope.stiffness": 2000}, 0)
    'rope.stiffness=2000_seed=0'
    >>> member_name({"rope.end": [2.0, 0.0, 0.0]}, 1)
    'rope.end=2.0-0.0-0.0_seed=1_2496b3e6d4'
    """
    raw = "_".join([*(f"{k}={_shown(v)}" for k, v in overrides.items()), f"seed={seed}"])
    safe = "_".join([*(f"{_safe(k)}={_safe(_shown(v))}" for k, v in overrides.items()), f"seed={seed}"])
    if safe == raw and len(raw) <= MAX_NAME:
        return raw
    exact = toml_text.literal({**overrides, "seed": seed})
    digest = hashlib.sha256(exact.encode()).hexdigest()[:10]
    return f"{safe[: MAX_NAME - 11].strip('-')}_{digest}"


def grid(vary: dict[str, list], paired: bool = False) -> list[dict]:
    """The points of a sweep: every combination of the values, or (``paired``, ``--zip``) the values in order.

    >>> grid({"a": [1, 2], "b": [3, 4]}, paired=True)
    [{'a': 1, 'b': 3}, {'a': 2, 'b': 4}]
    """
    if paired:
        lengths = {k: len(v) for k, v in vary.items()}
        if len(set(lengths.values())) > 1:
            given = ", ".join(f"{k} has {n}" for k, n in lengths.items())
            raise SweepError(f"--zip pairs the values of every --vary in order, so each needs as many: {given}")
        combos = list(zip(*vary.values(), strict=True))
    else:
        combos = list(itertools.product(*vary.values()))
    return [dict(zip(vary, combo, strict=True)) for combo in combos]


def expand(text: str, label: str, vary: dict[str, list], seeds: int = 1, paired: bool = False) -> list[Member]:
    """The members of a sweep of the scene ``text``: each point of :func:`grid` with each seed 0..seeds-1.

    Every key is checked against the scene first (:func:`check_key`), so nothing runs when one is wrong.

    Raises
    ------
    SweepError
        For an unknown key, a key without values, ``seeds`` < 1, --zip with unequal lengths, or two
        members that would share a name (a value given twice).
    """
    if isinstance(seeds, bool) or not isinstance(seeds, int) or seeds < 1:
        raise SweepError(f"--seeds must be an integer >= 1, got {seeds!r}")
    data = normalise(tomllib.loads(text))
    for key, values in vary.items():
        check_key(key, data, label)
        if isinstance(values, str | bytes | dict) or not hasattr(values, "__iter__"):
            raise SweepError(f"{key}: the values to vary must be a list, got {values!r}")
        if not list(values):
            raise SweepError(f"{key}: no values to vary")
    vary = {k: list(v) for k, v in vary.items()}
    members, names = [], {}
    for point in grid(vary, paired):
        for seed in range(seeds):
            name = member_name(point, seed)
            if name in names:
                raise SweepError(f"two members would both be {name}: a value is given twice")
            names[name] = True
            member_data = copy.deepcopy(data)
            for key, value in point.items():
                try:
                    toml_text.literal(value)
                except TypeError as exc:
                    raise SweepError(f"{key}: {exc}") from None
                apply(member_data, key, value)
            apply(member_data, SEED_KEY, seed)
            header = f"potentia sweep member {name}: {label} with {toml_text.literal({**point, 'seed': seed})}"
            members.append(Member(name, point, seed, toml_text.dumps(member_data, header)))
    return members
