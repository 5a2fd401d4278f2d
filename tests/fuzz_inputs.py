"""Inputs for the fuzz tests: a TOML writer, pools of extreme values, mutations, settings and bookkeeping.

>>> print(dumps({"scene": {"name": "a\\x00b"}, "simulation": {"dt": float("inf"), "gravity": [0.0, float("nan")]}}))
[scene]
name = "a\\u0000b"
<BLANKLINE>
[simulation]
dt = inf
gravity = [0.0, nan]
<BLANKLINE>
"""

from __future__ import annotations

import copy
import math
import os
import random
import re
import tomllib
from collections import defaultdict

from fuzz_runner import ESCAPE
from hypothesis import HealthCheck, Phase, settings
from hypothesis import strategies as st

# -- settings -----------------------------------------------------------------------------------
#: POTENTIA_FUZZ=long: many more examples, random (not derandomized), for ``make fuzz``.
LONG = os.environ.get("POTENTIA_FUZZ", "").lower() == "long"
#: Examples in long mode = bounded examples × this (POTENTIA_FUZZ_FACTOR, default 40).
FACTOR = int(os.environ.get("POTENTIA_FUZZ_FACTOR", "40"))

_COMMON = dict(
    deadline=None,  # cases take variable time
    database=None,  # nothing written into the repository
    suppress_health_check=list(HealthCheck),
    print_blob=False,
)
settings.register_profile("potentia-fuzz", derandomize=True, phases=[Phase.explicit, Phase.generate], **_COMMON)
settings.register_profile("potentia-fuzz-long", derandomize=False, phases=[Phase.explicit, Phase.generate], **_COMMON)
PROFILE = "potentia-fuzz-long" if LONG else "potentia-fuzz"


def fuzz_settings(examples: int) -> settings:
    """Settings of one fuzz test: ``examples`` in the bounded (default) mode, FACTOR times more when long."""
    n = examples * FACTOR if LONG else examples
    return settings(settings.get_profile(PROFILE), max_examples=n)


# -- bookkeeping: every case is counted, every contract violation kept --------------------------
class Tally:
    """Counts the cases of one test and keeps its contract violations, one reproducer per class."""

    all: dict[str, Tally] = {}

    def __init__(self, name: str) -> None:
        self.name, self.examples, self.cases, self.failures = name, 0, 0, 0
        self.classes: dict[str, list] = defaultdict(list)
        self.seconds = 0.0
        self.codes: dict[str, int] = defaultdict(int)
        Tally.all[name] = self

    def add(self, results) -> None:
        from fuzz_runner import signature, violations

        self.examples += 1
        for r in results:
            self.cases += 1
            self.seconds += r.elapsed
            self.codes["signal" if r.signal else "timeout" if r.timed_out else str(r.code)] += 1
            if violations(r):
                self.failures += 1
                self.classes[signature(r)].append(r)

    def check(self) -> None:
        """Fail, naming each class of violation with its smallest reproducer."""
        from fuzz_runner import report

        if self.classes:
            parts = []
            for sig, results in self.classes.items():
                r = min(results, key=lambda r: len(r.case.describe()))
                parts.append(f"== {sig} ({len(results)} cases)\n{report(r)}")
            raise AssertionError(
                f"{self.failures} of {self.cases} cases broke the command-line contract, "
                f"{len(self.classes)} classes:\n\n" + "\n\n".join(parts)
            )

    def line(self) -> str:
        per = self.seconds / self.cases if self.cases else 0.0
        codes = ", ".join(f"{k}: {v}" for k, v in sorted(self.codes.items()))
        return (f"{self.name}: {self.examples} examples, {self.cases} cases ({per:.2f} s per case; exit {codes}), "
                f"{self.failures} failing in {len(self.classes)} classes")  # fmt: skip


# -- TOML ---------------------------------------------------------------------------------------
_BARE = re.compile(r"[A-Za-z0-9_-]+\Z")
_ESCAPES = {"\b": "\\b", "\t": "\\t", "\n": "\\n", "\f": "\\f", "\r": "\\r", '"': '\\"', "\\": "\\\\"}


def toml_string(s: str) -> str:
    """A TOML basic string.

    >>> toml_string('tab\\there "q"')
    '"tab\\\\there \\\\"q\\\\""'
    """
    out = []
    for ch in s:
        if ch in _ESCAPES:
            out.append(_ESCAPES[ch])
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04x}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def toml_key(k: str) -> str:
    return k if _BARE.match(k) else toml_string(k)


def toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return toml_string(v)
    if isinstance(v, list | tuple):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{toml_key(str(k))} = {toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(f"no TOML for {type(v).__name__}")


def _is_tables(v) -> bool:
    return isinstance(v, list) and len(v) > 0 and all(isinstance(x, dict) for x in v)


def dumps(doc: dict) -> str:
    """TOML text of ``doc``: top-level values, then each table as [name] and arrays of tables as [[name]]."""
    lines = [
        f"{toml_key(k)} = {toml_value(v)}" for k, v in doc.items() if not isinstance(v, dict) and not _is_tables(v)
    ]
    for k, v in doc.items():
        if isinstance(v, dict):
            lines += ["" if lines else None, f"[{toml_key(k)}]"]
            lines += [f"{toml_key(kk)} = {toml_value(x)}" for kk, x in v.items()]
        elif _is_tables(v):
            for table in v:
                lines += ["" if lines else None, f"[[{toml_key(k)}]]"]
                lines += [f"{toml_key(kk)} = {toml_value(x)}" for kk, x in table.items()]
    return "\n".join(line for line in lines if line is not None) + "\n"


def same(a, b) -> bool:
    """Equality with nan == nan (for the round trip of :func:`dumps`)."""
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b, strict=True))
    return type(a) is type(b) and a == b


# -- values -------------------------------------------------------------------------------------
INF, NAN = float("inf"), float("nan")
#: Counts: small ones (fast to build) or absurd ones, never the slow middle.
COUNTS = [*range(-1, 41), 2**31, 2**32 + 1, 2**63 - 1, 2**64, -(2**63)]
COUNT_KEYS = {"points", "strands", "nx", "ny", "subsample", "max_strands", "fixed_points", "record_every", "steps"}
NUMBERS = [0, -1, 1, 0.0, -0.0, 1.0, -1.0, 0.5, 1e308, -1e308, 1.7976931348623157e308, INF, -INF, NAN, 5e-324, 1e-300,
           -1e-300, 2**63 - 1, -(2**63), 2**31, 2**64, 3.4e38, 1e-30, 1e30]  # fmt: skip
STRINGS = ["", "x", "nan", "inf", "1.0", "both", "none", "z", "y", "scene.toml", "model.hair", ".", "..", "/",
           "nowhere.npy", "/dev/null", "a\x00b", "tab\there", "\u00e9\U0001f600", "x" * 300]  # fmt: skip
NAMES = [ESCAPE, "@ROOT@/abs", "a/b", "../../x", "../../../x", "", ".", "..", "a\x00b", "tab\there", "x" * 300,
         "-rf", "con", "a\\b", " ", "nul\n", "\u00e9t\u00e9", "x.h5", "out", "scene.toml"]  # fmt: skip
OTHER = [True, False, [], [[]], [[], []], [1.0, 2.0], [0.0, 0.0, 0.0], [INF, NAN, 0.0], [1e308, 1e308, 1e308],
         [[0.0, 0.0, 0.0]], [[0, 1]], [[0, 0]], [[-1, 0]], [[0, 2**63 - 1]], [0, "x", 1.0], {}, {"a": 1},
         {"file": "nowhere.npy"}, {"file": "scene.toml"}, [{"a": 1}], [[1.0, 2.0], [3.0]]]  # fmt: skip
#: RLIMIT_FSIZE values that make writes fail (EFBIG) as on a full disk: each file may grow to this many
#: bytes (no fewer than 4096, so that the one-line error still reaches the stderr file).
FULL_DISK = [4096, 20_000, 60_000]
#: Keys of every table of the format (a wrong key in a valid place is a likely mistake).
ALL_KEYS = sorted({
    "name", "description", "dt", "duration", "steps", "integrator", "record_every", "gravity", "drag", "seed",
    "positions", "velocities", "masses", "fixed", "strands", "points", "length", "head_radius", "curl", "curl_turns",
    "mass", "stretch_stiffness", "stretch_damping", "bend_stiffness", "head_stiffness", "head_damping", "start", "end",
    "stiffness", "damping", "width", "height", "nx", "ny", "origin", "shear_stiffness", "G", "bodies", "file",
    "subsample", "max_strands", "scale", "translate", "up", "fixed_points", "head_center", "position", "velocity",
    "type", "pairs", "triples", "rest_length", "rest_angles", "k", "normal", "point", "center", "radius",
    "acceleration", "coefficient", "exponent",
})  # fmt: skip
TABLES = ["scene", "simulation", "particles", "hair", "rope", "cloth", "orbit", "terms"]
INTEGRATORS = ["explicit_euler", "symplectic_euler", "verlet", "rk4", "implicit_euler"]

text = st.text(st.characters(exclude_categories=["Cs"]), max_size=12)
keys = st.one_of(st.sampled_from(ALL_KEYS), text)
scalars = st.one_of(
    st.sampled_from(NUMBERS),
    st.integers(-3, 50),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from(STRINGS),
    text,
    st.booleans(),
)
#: Any TOML value (no dates), nested a little.
values = st.recursive(
    scalars,
    lambda inner: st.one_of(st.lists(inner, max_size=4), st.dictionaries(keys, inner, max_size=3)),
    max_leaves=8,
)


#: Keys whose value is three numbers.
VECTOR_KEYS = {"gravity", "start", "end", "origin", "translate", "head_center", "position", "velocity", "point",
               "normal", "center", "acceleration"}  # fmt: skip
#: Right type, extreme value: these get past the type checks, into the build and the run.
BIG_SMALL = [0.0, -0.0, 5e-324, 1e-300, 1e-30, 1e-9, 1e9, 1e30, 1e300, 1e308, 1.7976931348623157e308, -1e308]
VECTORS = [[0.0, 0.0, 0.0], [1e308, 0.0, 0.0], [-1e308, 1e308, 1e308], [1e-300, 0.0, 0.0], [5e-324, 5e-324, 5e-324],
           [1e30, -1e30, 0.0], [0.0, 0.0, 1e-9]]  # fmt: skip


class Fuzz:
    """The choices of one example: a ``random.Random`` seeded by Hypothesis, and Hypothesis' own strategies.

    Hypothesis varies an example by small changes to the one before, so that the chances written as
    ``st.integers(0, 9)`` come out far from one in ten across a few dozen examples. Here the chances,
    counts and picks from the pools come from a Random seeded by one Hypothesis draw (independent
    examples, the same ones in every derandomized run), and the random TOML values from Hypothesis.
    """

    def __init__(self, data) -> None:
        self.data = data
        self.rnd = random.Random(data.draw(st.integers(0, 2**64 - 1), label="seed"))

    def chance(self, p: float) -> bool:
        return self.rnd.random() < p

    def pick(self, seq):
        return self.rnd.choice(list(seq))

    def int(self, lo: int, hi: int) -> int:
        return self.rnd.randint(lo, hi)

    def draw(self, strategy, label: str | None = None):
        return self.data.draw(strategy, label=label)

    def extreme(self, key: str | None = None):
        """A wrong or extreme value for ``key``: for a known key, half of them of the right type."""
        r = self.rnd.random()
        if key in COUNT_KEYS:
            return self.pick(COUNTS) if r < 0.6 else self.pick(NUMBERS) if r < 0.8 else self.pick(OTHER + STRINGS[:6])
        if key == "name":
            return self.pick(NAMES)
        if key is not None and r < 0.5:
            return self.pick(VECTORS) if key in VECTOR_KEYS else self.pick(BIG_SMALL)
        r = self.rnd.random()
        if r < 0.35:
            return self.pick(NUMBERS)
        if r < 0.6:
            return copy.deepcopy(self.pick(OTHER))
        if r < 0.8:
            return self.pick(STRINGS)
        return self.draw(values, label="value")

    def key(self) -> str:
        return self.pick(ALL_KEYS) if self.chance(0.6) else self.draw(text, label="key")


#: Each term's keys with a plausible value (for a system of three or more particles).
TERM_PARAMS = {
    "Spring": {"pairs": [[0, 1]], "stiffness": 10.0, "damping": 0.01, "rest_length": 0.5},
    "ZeroLengthSpring": {"pairs": [[0, 1]], "stiffness": 10.0, "damping": 0.01},
    "DistanceSquared": {"pairs": [[0, 1]], "k": 1.0},
    "Distance": {"pairs": [[0, 1]], "k": 1.0},
    "PowerLaw": {"pairs": [[0, 1]], "exponent": -1.0, "k": -1.0},
    "BendSpring": {"triples": [[0, 1, 2]], "stiffness": 1e-3, "rest_angles": [0.1]},
    "Plane": {"point": [0.0, 0.0, -1.0], "normal": [0.0, 0.0, 1.0], "stiffness": 100.0, "damping": 0.1},
    "Sphere": {"center": [0.0, 0.0, 0.0], "radius": 0.1, "stiffness": 100.0, "damping": 0.1},
    "Gravity": {"acceleration": [0.0, 0.0, -9.81]},
    "Drag": {"coefficient": 0.01},
}


def term(fz: Fuzz) -> dict:
    """One [[terms]] table: a known type with its keys, each plausible, extreme or left out; now and then a stray key."""
    kind = fz.pick([*TERM_PARAMS, *TERM_PARAMS, "Sprung", ""])
    table = {"type": kind}
    for key, plausible in TERM_PARAMS.get(kind, {}).items():
        r = fz.rnd.random()
        if r < 0.65:
            table[key] = copy.deepcopy(plausible)
        elif r < 0.9:
            table[key] = fz.extreme(key)
    if fz.chance(0.15):
        table[fz.key()] = fz.extreme()
    return table


def _paths(node, prefix=()):
    """Every (container, key, path) below node: table keys and list elements."""
    items = node.items() if isinstance(node, dict) else enumerate(node)
    for k, v in list(items):
        yield node, k, (*prefix, k)
        if isinstance(v, dict | list):
            yield from _paths(v, (*prefix, k))


def mutate(fz: Fuzz, doc: dict, rounds: int) -> list[str]:
    """Apply ``rounds`` random mutations to ``doc`` in place; returns what was done."""
    done = []
    for _ in range(rounds):
        places = list(_paths(doc))
        op = fz.pick(["replace"] * 5 + ["delete", "add", "name", "table", "term"])
        if op == "name":
            if not isinstance(doc.get("scene"), dict):
                doc["scene"] = {}
            doc["scene"]["name"] = fz.pick(NAMES)
            done.append(f"[scene] name = {doc['scene']['name']!r}")
        elif op == "table":
            table = fz.pick(TABLES + ["simulaton", "extra"])
            if table in doc and fz.chance(0.5):
                del doc[table]
                done.append(f"removed [{table}]")
            else:
                doc[table] = fz.extreme() if fz.chance(0.5) else {fz.key(): fz.extreme() for _ in range(fz.int(0, 3))}
                done.append(f"{table} = {doc[table]!r}")
        elif op == "term":
            new = term(fz)
            old = doc.get("terms")
            doc["terms"] = ([*old] if isinstance(old, list) else []) + [new]
            done.append(f"added [[terms]] {new!r}")
        elif places:
            node, key, path = fz.pick(places)
            where = ".".join(map(str, path))
            if op == "replace":
                node[key] = fz.extreme(key if isinstance(key, str) else None)
                done.append(f"{where} = {node[key]!r}")
            elif op == "delete":
                del node[key]
                done.append(f"deleted {where}")
            elif op == "add":
                target = node if isinstance(node, dict) else doc.setdefault("simulation", {})
                if isinstance(target, dict):
                    new = fz.key()
                    target[new] = fz.extreme(new)
                    done.append(f"added {new!r} = {target[new]!r} beside {where}")
    return done


def builtin_doc(name: str) -> dict:
    """A built-in scene, parsed."""
    from potentia.scenes import builtin_text

    return tomllib.loads(builtin_text(name))


def small(doc: dict) -> dict:
    """Shrink a built-in scene's sizes so that a run takes milliseconds (the orbit keeps its bodies)."""
    for table, key, n in (("hair", "strands", 8), ("hair", "points", 6), ("rope", "points", 12), ("cloth", "nx", 6),
                          ("cloth", "ny", 5)):  # fmt: skip
        if isinstance(doc.get(table), dict) and key in doc[table]:
            doc[table][key] = n
    return doc
