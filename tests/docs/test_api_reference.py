"""The API reference (docs/api) lists every public name, and every public callable documents its arguments.

What is checked
---------------
The *public names* are those of ``potentia.__all__`` and of the extension-point modules in
:data:`EXTENSION_MODULES` (their ``__all__``, or else the public classes and functions defined in them), but for
the objects that ``potentia`` exports too, which are listed once, as ``potentia.NAME``.

1. **Listed.** A public name ``N`` of module ``M`` is *listed* when one of the hand-written sources
   ``docs/api/*.rst`` names ``M.N`` in an ``autosummary`` table or as the argument of an ``autoclass``,
   ``autofunction``, ``autoexception``, ``autodata`` or ``automethod`` directive. A name is read relative to the
   last ``.. currentmodule::`` (or ``.. module::``) above it, a leading ``~`` is dropped, and a name that already
   starts with ``potentia.`` is taken as it is. ``automodule`` with ``:members:`` lists nothing: each name is
   listed explicitly, so that a new name fails here until it is put where a reader looks for it.
2. **Documented callables.** The *checked callables* are: the public functions; the constructor of each public
   class (its arguments are documented in the class docstring; for a dataclass or NamedTuple record, whose
   constructor is generated from its fields, an ``Attributes`` section counts as well); and, for every public
   class, each public method, classmethod, staticmethod and property reached through the class, including those
   inherited from a class defined in potentia (private bases included). Each one has a docstring (as
   :func:`inspect.getdoc` finds it, so an override inherits the documentation of the method it overrides, as
   autodoc shows it), and one that takes arguments (other than ``self``/``cls``) has a ``Parameters`` section that
   names every argument of its signature (``*args`` and ``**kwargs`` by those names, with or without their stars,
   ``a, b : type`` naming both).
3. **Descriptions.** Every entry of the Parameters, Other Parameters, Returns, Yields and Attributes sections
   has a description, indented below its ``name : type`` line. An entry written on one line,
   ``name : type, description``, has none (numpydoc reads all of it as a long type), and fails.
4. **Units.** Every Parameters entry whose name is a physical quantity (:data:`PHYSICAL`: a time step, stiffness,
   damping, mass, radius, length, time, position, velocity, acceleration, ...) states its unit: somewhere in its
   type or description there is a group in parentheses or brackets made only of SI unit symbols (:data:`UNITS`),
   separators (``/ · * ^ -``, spaces), digits and superscripts, such as ``(m)``, ``(N s/m)``, ``[kg/m³]``, ``(m s^-2)``,
   or the word "dimensionless". A property whose name is a physical quantity states its unit in its docstring the
   same way.
5. **Returns.** A function or method that returns a value has a Returns (or Yields) section. It returns a value
   when its return annotation is neither absent nor None, or, unannotated, when its own body (nested functions
   aside) has a ``return`` with a value other than ``None`` or a ``yield``. An override that inherits its
   docstring is judged by that docstring.
6. **Raises** (a heuristic). A function, method or constructor whose own source raises an exception by name,
   ``raise SomeError(...)``, has a Raises section; ``NotImplementedError`` (the protocol's "override me") is
   exempt. Exceptions raised by the helpers it calls (the validators of ``potentia._validate``) are not seen,
   so the rule finds a missing section, not every one.

Exempt: private names (a leading underscore) and dunder methods (the constructor is checked through the class
docstring instead); members inherited from outside potentia (``object``, ``Exception``, ``tuple``); class
attributes that are not callables or properties (their value is documented on the class); a property's setter,
whose one value is the property itself and is described by the property's docstring (rule 2 requires that
docstring and rule 4 its unit).
"""

from __future__ import annotations

import ast
import dataclasses
import importlib
import inspect
import re
import textwrap
from pathlib import Path

import pytest
from numpydoc.docscrape import NumpyDocString

import potentia

ROOT = Path(__file__).resolve().parents[2]
API = ROOT / "docs" / "api"

#: Modules whose public names users extend potentia with, read its files or build its scenes through, documented
#: beside ``potentia.__all__``.
EXTENSION_MODULES = (
    "potentia.terms.elements",
    "potentia.integrators",
    "potentia.io",
    "potentia.scenes",
    "potentia.sweep",
)

#: Parameter (and property) names that are physical quantities and so need a unit.
PHYSICAL = frozenset(
    {
        "dt",
        "h",
        "time",
        "times",
        "t",
        "t0",
        "t_end",
        "duration",
        "mass",
        "masses",
        "radius",
        "radii",
        "length",
        "lengths",
        "rest_length",
        "rest_lengths",
        "length_scale",
        "time_scale",
        "cell_size",
        "thickness",
        "cutoff",
        "skin",
        "stiffness",
        "damping",
        "bend_damping",
        "gravity",
        "acceleration",
        "accelerations",
        "velocity",
        "velocities",
        "position",
        "positions",
        "x",
        "v",
        "center",
        "point",
        "translations",
        "density",
        "rest_density",
        "linear_density",
        "young_modulus",
        "shear_modulus",
        "epsilon",
        "sigma",
        "amplitude",
        "box",
        "rest_angles",
        "straight_radius",
        "bend_stiffness",
        "bending_rigidity",
        "torsional_rigidity",
        "area",
        "second_moment",
    }
)

#: Unit symbols a unit group may be made of (SI, with the prefixes the docstrings use).
UNITS = frozenset(
    "m mm cm µm um nm km s ms µs kg g N J W Pa kPa MPa GPa rad deg Hz K".split() + ["1"]  # as in (1/s)
)

_GROUP = re.compile(r"\(([^()]*)\)|\[([^\[\]]*)\]")
_SEPARATORS = re.compile(r"[\s/·*^⁻⁰¹²³⁴⁵⁶⁷⁸⁹0-9.+\-−]+")


def mentions_unit(text: str) -> bool:
    """Whether ``text`` states a unit: a parenthesised or bracketed group of unit symbols, or "dimensionless"."""
    if "dimensionless" in text.lower():
        return True
    for match in _GROUP.finditer(text):
        content = match.group(1) if match.group(1) is not None else match.group(2)
        tokens = [tok for tok in _SEPARATORS.split(content) if tok]
        if tokens and all(tok in UNITS for tok in tokens) and any(tok != "1" for tok in tokens):
            return True
    return False


# --- the public names and what the reference lists ---------------------------------------------------------------


def public_names() -> dict[str, object]:
    """Every public name, fully qualified (``potentia.Spring``), with its object."""
    names = {f"potentia.{name}": getattr(potentia, name) for name in potentia.__all__}
    for modname in EXTENSION_MODULES:
        module = importlib.import_module(modname)
        exported = getattr(module, "__all__", None)
        if exported is None:
            exported = [
                name
                for name, obj in vars(module).items()
                if not name.startswith("_")
                and (inspect.isclass(obj) or inspect.isfunction(obj))
                and obj.__module__ == modname
            ]
        top = {id(obj) for obj in names.values()}
        for name in exported:
            if id(getattr(module, name)) not in top:  # a name potentia exports too is listed as potentia.NAME
                names[f"{modname}.{name}"] = getattr(module, name)
    return names


_DIRECTIVE = re.compile(r"^(\s*)\.\.\s+([\w:-]+)::\s*(.*?)\s*$")
_LISTING = {"autoclass", "autofunction", "autoexception", "autodata", "automethod", "autoattribute"}


def listed_names(folder: Path = API) -> set[str]:
    """The fully qualified names that the reference's sources list (rule 1 of the module docstring)."""
    listed: set[str] = set()
    for path in sorted(folder.glob("*.rst")):
        module = ""
        in_table = None  # indentation of the autosummary directive whose content is being read
        for line in path.read_text(encoding="utf-8").splitlines():
            match = _DIRECTIVE.match(line)
            if in_table is not None:
                indent = len(line) - len(line.lstrip())
                if line.strip() and indent <= in_table:
                    in_table = None
                elif line.strip() and not line.strip().startswith(":"):
                    listed.add(_qualify(line.strip().split()[0], module))
                    continue
                else:
                    continue
            if match is None:
                continue
            indent, directive, argument = len(match.group(1)), match.group(2), match.group(3)
            directive = directive.removeprefix("py:")
            if directive in ("currentmodule", "module"):
                module = "" if argument == "None" else argument
            elif directive == "autosummary":
                in_table = indent
            elif directive in _LISTING and argument:
                listed.add(_qualify(argument.split()[0], module))
    return listed


def _qualify(name: str, module: str) -> str:
    name = name.lstrip("~")
    if name.startswith("potentia.") or name == "potentia" or not module:
        return name
    return f"{module}.{name}"


def test_the_reference_lists_every_public_name():
    listed = listed_names()
    missing = sorted(name for name in public_names() if name not in listed)
    assert not missing, (
        f"{len(missing)} public name(s) are not listed in docs/api/*.rst (add each to an autosummary table "
        "or an auto* directive of the page it belongs to):\n  " + "\n  ".join(missing)
    )


def test_the_listing_rule_reads_tables_directives_and_modules(tmp_path):
    """The parser of rule 1 on a page of each form: a name counts only where it is listed."""
    (tmp_path / "page.rst").write_text(
        "Title\n=====\n\n.. currentmodule:: potentia\n\n.. autosummary::\n   :toctree: generated/\n\n"
        "   Spring\n   ~ParticleSystem\n\nText naming Gravity is not a listing.\n\n"
        ".. autofunction:: potentia.check_term\n\n.. currentmodule:: potentia.terms.elements\n\n"
        ".. autoclass:: RadialPairs\n",
        encoding="utf-8",
    )
    assert listed_names(tmp_path) == {
        "potentia.Spring",
        "potentia.ParticleSystem",
        "potentia.check_term",
        "potentia.terms.elements.RadialPairs",
    }


# --- the callables and their Parameters sections ------------------------------------------------------------------


def _defined_in_potentia(owner: type) -> bool:
    return getattr(owner, "__module__", "").split(".")[0] == "potentia"


def checked_callables() -> dict[str, tuple[object, str]]:
    """Each checked callable (rule 2) by its reference name, with its kind.

    The kinds: ``function``, ``class`` (the constructor, documented in the class docstring), ``record`` (a
    generated constructor of a dataclass or NamedTuple), ``method`` and ``property``. A member inherited by several
    public classes is checked once, under the first class that reaches it.
    """
    found: dict[str, tuple[object, str]] = {}
    seen: set[int] = set()
    for qualname, obj in public_names().items():
        if inspect.isclass(obj):
            record = dataclasses.is_dataclass(obj) or (issubclass(obj, tuple) and hasattr(obj, "_fields"))
            found[qualname] = (obj, "record" if record else "class")
            for attr in sorted(dir(obj)):
                if attr.startswith("_"):
                    continue
                owner = next((k for k in obj.__mro__ if attr in vars(k)), None)
                if owner is None or not _defined_in_potentia(owner):
                    continue
                raw = vars(owner)[attr]
                if isinstance(raw, property):
                    member, kind = raw, "property"
                elif isinstance(raw, (staticmethod, classmethod)) or inspect.isfunction(raw):
                    member, kind = getattr(obj, attr), "method"
                else:
                    continue
                key = id(raw)
                if key in seen:
                    continue
                seen.add(key)
                found[f"{qualname}.{attr}"] = (member, kind)
        elif inspect.isfunction(obj):
            found[qualname] = (obj, "function")
    return found


def _arguments(obj: object, kind: str) -> list[str]:
    """The names of the arguments a caller passes (``*args`` and ``**kwargs`` by their bare names)."""
    if kind == "property":
        return []
    if kind in ("class", "record"):
        if obj.__init__ is object.__init__ and obj.__new__ is object.__new__:
            return []
        try:
            signature = inspect.signature(obj)
        except (TypeError, ValueError):
            return []
    else:
        signature = inspect.signature(obj)
    return [name for name in signature.parameters if name not in ("self", "cls")]


def _documentation(name: str, obj: object, kind: str) -> tuple[str, NumpyDocString | None]:
    doc = inspect.getdoc(obj) or ""
    if not doc.strip():
        return doc, None
    try:
        return doc, NumpyDocString(doc)
    except Exception as exc:  # numpydoc refuses the docstring: report it with the rest
        raise AssertionError(f"{name}: numpydoc cannot parse the docstring: {exc}") from None


def _own_source(obj: object) -> ast.AST | None:
    """The syntax tree of a function's own source (None where there is none to read)."""
    try:
        tree = ast.parse(textwrap.dedent(inspect.getsource(obj)))
    except (OSError, TypeError, SyntaxError):
        return None
    return tree.body[0] if tree.body else None


def _own_nodes(node: ast.AST):
    """The nodes of a function's body, not descending into nested functions, lambdas or classes."""
    for child in ast.iter_child_nodes(node):
        if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda, ast.ClassDef)):
            continue
        yield child
        yield from _own_nodes(child)


def returns_value(obj: object) -> bool:
    """Rule 5: whether a function returns a value (its annotation, or else its own ``return``/``yield``)."""
    annotation = inspect.signature(obj).return_annotation
    if annotation is not inspect.Signature.empty:
        return annotation not in (None, "None")
    tree = _own_source(obj)
    if tree is None:
        return False
    for node in _own_nodes(tree):
        if isinstance(node, (ast.Yield, ast.YieldFrom)):
            return True
        if isinstance(node, ast.Return) and node.value is not None:
            if not (isinstance(node.value, ast.Constant) and node.value.value is None):
                return True
    return False


def raised_by_name(obj: object) -> list[str]:
    """Rule 6: the exceptions a function's own source raises by name (``raise Name(...)``), sorted."""
    tree = _own_source(obj)
    if tree is None:
        return []
    names = set()
    for node in _own_nodes(tree):
        if isinstance(node, ast.Raise) and isinstance(node.exc, ast.Call):
            func = node.exc.func
            name = func.id if isinstance(func, ast.Name) else func.attr if isinstance(func, ast.Attribute) else ""
            if name and name != "NotImplementedError":
                names.add(name)
    return sorted(names)


def _entry_names(entry_name: str) -> list[str]:
    return [part.strip().lstrip("*") for part in entry_name.split(",") if part.strip()]


def documentation_problems(callables: dict[str, tuple[object, str]] | None = None) -> list[str]:
    """Every breach of rules 2-4 among ``callables`` (by default :func:`checked_callables`), one line each."""
    problems: list[str] = []
    for name, (obj, kind) in (checked_callables() if callables is None else callables).items():
        try:
            doc, parsed = _documentation(name, obj, kind)
        except AssertionError as exc:
            problems.append(str(exc))
            continue
        if parsed is None:
            problems.append(f"{name}: no docstring")
            continue
        attr = name.rsplit(".", 1)[-1]
        if kind == "property":
            if attr in PHYSICAL and not mentions_unit(doc):
                problems.append(f"{name}: a physical quantity whose docstring states no unit")
            continue
        arguments = _arguments(obj, kind)
        entries = list(parsed["Parameters"]) + list(parsed["Other Parameters"])
        if kind == "record":
            entries += list(parsed["Attributes"])
        documented = {part for entry in entries for part in _entry_names(entry.name)}
        if arguments and not parsed["Parameters"] and not (kind == "record" and parsed["Attributes"]):
            problems.append(f"{name}: no Parameters section (arguments: {', '.join(arguments)})")
        else:
            undocumented = [arg for arg in arguments if arg not in documented]
            if undocumented:
                problems.append(f"{name}: Parameters does not name {', '.join(undocumented)}")
        for entry in entries:
            description = " ".join(entry.desc).strip()
            for part in _entry_names(entry.name):
                if part in PHYSICAL and not mentions_unit(f"{entry.type} {description}"):
                    problems.append(f"{name}: Parameters entry {part!r} is a physical quantity with no unit")
        for section in ("Parameters", "Other Parameters", "Returns", "Yields", "Attributes"):
            for entry in parsed[section]:
                if not " ".join(entry.desc).strip():
                    problems.append(
                        f"{name}: {section} entry {entry.name or entry.type!r} has no description indented below "
                        f"it (one-line form? type read as {entry.type!r})"
                    )
        if kind in ("function", "method") and returns_value(obj) and not (parsed["Returns"] or parsed["Yields"]):
            problems.append(f"{name}: returns a value but has no Returns section")
        code = obj.__init__ if kind == "class" else obj
        if kind in ("function", "method", "class") and inspect.isfunction(
            inspect.unwrap(getattr(code, "__func__", code))
        ):
            raised = raised_by_name(code)
            if raised and not parsed["Raises"]:
                problems.append(f"{name}: raises {', '.join(raised)} but has no Raises section")
    return problems


def test_every_public_callable_documents_its_arguments():
    problems = documentation_problems()
    assert not problems, f"{len(problems)} documentation problem(s) (rules in {__name__}'s docstring):\n  " + (
        "\n  ".join(problems)
    )


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("(n, 3) array of float (m)", True),
        ("float, kd (N s/m)", True),
        ("ρ > 0 [kg/m³]", True),
        ("g (m s^-2), default downwards", True),
        ("float (1/s)", True),
        ("float, the ratio of two lengths, dimensionless", True),
        ("(n, 3) array of float", False),
        ("float (the spacing of the grid)", False),
        ("float, in metres", False),
    ],
)
def test_the_unit_rule(text, expected):
    assert mentions_unit(text) is expected


def test_the_rules_catch_what_they_describe():
    """A docstring with each fault is reported, line by line, and the same docstring written properly is not."""

    def bad(dt, stiffness, *, cell_size=1.0):
        """Step.

        Parameters
        ----------
        dt : float, the step (s)
        stiffness : float
            The stiffness.
        """

    def good(dt, stiffness, *, cell_size=1.0):
        """Step.

        Parameters
        ----------
        dt : float
            The step (s).
        stiffness : float
            ks (N/m).
        cell_size : float, optional
            h (m).
        """

    def silent(x):
        pass

    class Thing:
        """A thing without a Parameters section."""

        def __init__(self, radius):
            self.radius = radius

    assert documentation_problems({"bad": (bad, "function"), "good": (good, "function")}) == [
        "bad: Parameters does not name cell_size",
        "bad: Parameters entry 'stiffness' is a physical quantity with no unit",
        "bad: Parameters entry 'dt' has no description indented below it (one-line form? type read as "
        "'float, the step (s)')",
    ]
    assert documentation_problems({"silent": (silent, "function"), "Thing": (Thing, "class")}) == [
        "silent: no docstring",
        "Thing: no Parameters section (arguments: radius)",
    ]

    def length(x):
        """The length.

        Parameters
        ----------
        x : float
            Positions (m).
        """
        if x < 0:
            raise ValueError("x < 0")
        return abs(x)

    def documented(x):
        """The length.

        Parameters
        ----------
        x : float
            Positions (m).

        Returns
        -------
        float
            ‖x‖ (m).

        Raises
        ------
        ValueError
            If x < 0.
        """
        if x < 0:
            raise ValueError("x < 0")
        return abs(x)

    assert documentation_problems({"length": (length, "function"), "documented": (documented, "function")}) == [
        "length: returns a value but has no Returns section",
        "length: raises ValueError but has no Raises section",
    ]
