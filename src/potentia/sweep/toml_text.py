"""TOML text from parsed TOML: what a sweep member's scene is stored as.

``tomllib`` reads TOML but nothing in the standard library writes it. A member's scene is the base
scene's parsed tables with its overrides applied, written back as TOML so that the trajectory file
holds a scene that ``potentia resume`` rebuilds exactly. Tables become ``[table]`` headers, arrays of
tables ``[[table]]`` blocks, and everything deeper is written inline. Floats are written by ``repr``,
which reads back to the same bits.
"""

from __future__ import annotations

import datetime
import json
import math
import re

_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")


def key(name: str) -> str:
    """A TOML key: bare when it may be, else a quoted string.

    >>> key("stiffness"), key("a b")
    ('stiffness', '"a b"')
    """
    return name if _BARE_KEY.fullmatch(name) else string(name)


def string(value: str) -> str:
    """A TOML basic string (JSON's escapes are TOML's, and DEL is escaped too).

    >>> string('say "hi"')
    '"say \\\\"hi\\\\""'
    """
    return json.dumps(value, ensure_ascii=False).replace("\x7f", "\\u007f")


def literal(value) -> str:
    """``value`` (as ``tomllib`` returns them: bool, int, float, str, dates, lists, dicts) as one line of TOML.

    >>> literal([1, 2.5, "x", True, {"a": 1e-05}])
    '[1, 2.5, "x", true, {a = 1e-05}]'

    Raises
    ------
    TypeError
        For a value TOML cannot hold (None, a set, an object).
    """
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return string(value)
    if isinstance(value, datetime.date | datetime.time):  # datetime is a date
        return value.isoformat()
    if isinstance(value, list | tuple):
        return "[" + ", ".join(literal(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{key(str(k))} = {literal(v)}" for k, v in value.items()) + "}"
    raise TypeError(f"{value!r} ({type(value).__name__}) cannot be written as TOML")


def _is_table_array(value) -> bool:
    return isinstance(value, list) and bool(value) and all(isinstance(v, dict) for v in value)


def dumps(data: dict, header: str = "") -> str:
    """A TOML document that ``tomllib.loads`` reads back as ``data``.

    ``header`` lines are written first, as comments.

    >>> import tomllib
    >>> data = {"rope": {"points": 3, "end": [1.0, 0.0, 0.0]}, "terms": [{"type": "Drag", "coefficient": 0.1}]}
    >>> tomllib.loads(dumps(data)) == data
    True
    """
    lines = [f"# {line}" for line in header.splitlines()]
    plain = {k: v for k, v in data.items() if not isinstance(v, dict) and not _is_table_array(v)}
    lines += [f"{key(k)} = {literal(v)}" for k, v in plain.items()]  # before any header: they are top-level
    for name, value in data.items():
        if isinstance(value, dict):
            lines += ["", f"[{key(name)}]"]
            lines += [f"{key(str(k))} = {literal(v)}" for k, v in value.items()]
        elif _is_table_array(value):
            for table in value:
                lines += ["", f"[[{key(name)}]]"]
                lines += [f"{key(str(k))} = {literal(v)}" for k, v in table.items()]
    return "\n".join(lines).lstrip("\n") + "\n"
