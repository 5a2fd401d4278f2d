"""Write docs/_inv/{python,numpy,scipy,h5py}.inv: intersphinx inventories made offline, from the installed packages.

The machines that build the site have no internet, so intersphinx cannot fetch each project's
``objects.inv``. This script writes inventories of its own instead (Sphinx's objects.inv version 2:
four header lines, then zlib-compressed lines ``name domain:role priority uri display``), listing the
public names of the installed NumPy, SciPy (scipy.sparse, scipy.sparse.linalg, scipy.optimize,
scipy.linalg, scipy.spatial, scipy.interpolate) and h5py, and the Python standard-library objects the
docstrings name, each with the address its project documents it at (NumPy: reference/generated/numpy.X.html;
Python: library/MODULE.html#MODULE.X). A name the project documents on another page is linked to the
wrong anchor at worst, never to a page of another name.

    /work/main/.venv/bin/python docs/_ext/make_inventories.py        # rewrites docs/_inv/*.inv

Run it again after upgrading one of those packages, and commit the files it writes.
"""

from __future__ import annotations

import builtins
import importlib
import inspect
import types
import zlib
from pathlib import Path

OUT = Path(__file__).resolve().parents[1] / "_inv"


def role(obj) -> str:
    """The Python-domain role Sphinx files ``obj`` under."""
    if inspect.ismodule(obj):
        return "module"
    if inspect.isclass(obj):
        return "exception" if issubclass(obj, BaseException) else "class"
    if callable(obj):
        return "function"
    return "data"


def public(module, names=None) -> dict[str, object]:
    """The public names of ``module``: its ``__all__`` (or ``names``, or those without an underscore)."""
    names = names or getattr(module, "__all__", None) or [n for n in dir(module) if not n.startswith("_")]
    out = {}
    for name in names:
        try:
            out[name] = getattr(module, name)
        except AttributeError:
            continue
    return out


def inventory(project: str, version: str, entries: list[tuple[str, str, str]]) -> bytes:
    """objects.inv version 2 of ``entries`` (name, domain:role, uri), sorted, the uri's ``$`` standing for name."""
    header = (f"# Sphinx inventory version 2\n# Project: {project}\n# Version: {version}\n"
              "# The remainder of this file is compressed using zlib.\n").encode()  # fmt: skip
    lines = []
    for name, kind, uri in sorted(set(entries)):
        if uri.endswith("#" + name):
            uri = uri[: -len(name)] + "$"
        lines.append(f"{name} {kind} 1 {uri} -\n")
    return header + zlib.compress("".join(lines).encode(), 9)


def numpy_entries() -> tuple[str, list]:
    import numpy as np

    out = [("numpy", "py:module", "reference/index.html#module-numpy")]
    for name, obj in public(np).items():
        if inspect.ismodule(obj):
            continue
        kind = "py:" + role(obj)
        out.append((f"numpy.{name}", kind, f"reference/generated/numpy.{name}.html"))
    for name in ("float64", "float32", "int64", "int32", "bool", "intp", "uint8", "uint16", "uint32"):
        out.append((f"numpy.{name}", "py:class", f"reference/arrays.scalars.html#numpy.{name}"))
    out.append(("numpy.ndarray", "py:class", "reference/generated/numpy.ndarray.html"))
    for name, obj in public(np.ndarray, [n for n in dir(np.ndarray) if not n.startswith("_")]).items():
        kind = "py:method" if callable(obj) else "py:attribute"
        out.append((f"numpy.ndarray.{name}", kind, f"reference/generated/numpy.ndarray.{name}.html"))
    for sub in ("linalg", "fft"):
        module = importlib.import_module(f"numpy.{sub}")
        out.append((f"numpy.{sub}", "py:module", f"reference/routines.{sub}.html#module-numpy.{sub}"))
        for name, obj in public(module).items():
            if not inspect.ismodule(obj):
                out.append((f"numpy.{sub}.{name}", "py:" + role(obj), f"reference/generated/numpy.{sub}.{name}.html"))
    out.append(("numpy.random", "py:module", "reference/random/index.html#module-numpy.random"))
    out.append(("numpy.random.default_rng", "py:function", "reference/random/generator.html#numpy.random.default_rng"))
    out.append(("numpy.random.Generator", "py:class", "reference/random/generator.html#numpy.random.Generator"))
    for name in ("random", "normal", "uniform", "integers", "standard_normal", "choice", "permutation", "shuffle"):
        out.append((f"numpy.random.Generator.{name}", "py:method",
                    f"reference/random/generated/numpy.random.Generator.{name}.html"))  # fmt: skip
    out.append(("numpy.typing.ArrayLike", "py:data", "reference/typing.html#numpy.typing.ArrayLike"))
    out.append(("numpy.typing.NDArray", "py:data", "reference/typing.html#numpy.typing.NDArray"))
    return np.__version__, out


def scipy_entries() -> tuple[str, list]:
    import scipy

    out = [("scipy", "py:module", "reference/index.html#module-scipy")]
    for sub in ("sparse", "sparse.linalg", "optimize", "linalg", "spatial", "interpolate", "integrate", "special"):
        module = importlib.import_module(f"scipy.{sub}")
        page = sub.replace(".", "/") if sub == "sparse.linalg" else sub
        out.append((f"scipy.{sub}", "py:module", f"reference/{page}.html#module-scipy.{sub}"))
        for name, obj in public(module).items():
            if inspect.ismodule(obj):
                continue
            full = f"scipy.{sub}.{name}"
            out.append((full, "py:" + role(obj), f"reference/generated/{full}.html"))
            if inspect.isclass(obj) and sub == "sparse":
                for meth in [m for m in vars(obj) if not m.startswith("_")]:
                    out.append((f"{full}.{meth}", "py:method", f"reference/generated/{full}.{meth}.html"))
    return scipy.__version__, out


#: h5py's documented classes and functions, with the page that documents each.
H5PY = {
    "File": "high/file.html", "Group": "high/group.html", "Dataset": "high/dataset.html",
    "AttributeManager": "high/attr.html", "Datatype": "high/dims.html", "VirtualLayout": "vds.html",
    "VirtualSource": "vds.html", "ExternalLink": "high/group.html", "SoftLink": "high/group.html",
    "HardLink": "high/group.html", "string_dtype": "special.html", "vlen_dtype": "special.html",
    "check_string_dtype": "special.html", "check_vlen_dtype": "special.html", "is_hdf5": "high/file.html",
}  # fmt: skip


def h5py_entries() -> tuple[str, list]:
    import h5py

    out = [("h5py", "py:module", "index.html#module-h5py")]
    for name, page in H5PY.items():
        obj = getattr(h5py, name, None)
        if obj is None:
            continue
        out.append((f"h5py.{name}", "py:" + role(obj), f"{page}#h5py.{name}"))
        if name in ("File", "Group", "Dataset"):
            for meth in [m for m in vars(obj) if not m.startswith("_")]:
                kind = "py:method" if callable(getattr(obj, meth, None)) else "py:attribute"
                out.append((f"h5py.{name}.{meth}", kind, f"{page}#h5py.{name}.{meth}"))
    return h5py.__version__, out


#: Standard-library modules whose public names are listed (library/MODULE.html#MODULE.NAME).
STDLIB = ("argparse", "collections.abc", "contextlib", "dataclasses", "enum", "fcntl", "functools", "io", "json",
          "math", "os", "os.path", "pathlib", "pickle", "signal", "shutil", "subprocess", "sys", "tempfile",
          "threading", "time", "tomllib", "types", "typing", "warnings", "zlib")  # fmt: skip


def python_entries() -> tuple[str, list]:
    import sys

    out = []
    for name, obj in public(builtins, [n for n in dir(builtins) if not n.startswith("_")]).items():
        if inspect.isclass(obj) and issubclass(obj, BaseException):
            out.append((name, "py:exception", f"library/exceptions.html#{name}"))
        elif inspect.isclass(obj) or isinstance(obj, types.BuiltinFunctionType) or callable(obj):
            kind = "py:class" if inspect.isclass(obj) else "py:function"
            out.append((name, kind, f"library/functions.html#{name}"))
        else:
            out.append((name, "py:data", f"library/constants.html#{name}"))
    for name in ("None", "True", "False", "Ellipsis", "NotImplemented"):
        out.append((name, "py:data", f"library/constants.html#{name}"))
    for module_name in STDLIB:
        try:
            module = importlib.import_module(module_name)
        except ImportError:
            continue
        page = "os.path" if module_name == "os.path" else module_name
        out.append((module_name, "py:module", f"library/{page}.html#module-{module_name}"))
        for name, obj in public(module).items():
            if inspect.ismodule(obj):
                continue
            out.append((f"{module_name}.{name}", "py:" + role(obj), f"library/{page}.html#{module_name}.{name}"))
    return f"{sys.version_info.major}.{sys.version_info.minor}", out


PROJECTS = {"python": ("Python", python_entries), "numpy": ("NumPy", numpy_entries),
            "scipy": ("SciPy", scipy_entries), "h5py": ("h5py", h5py_entries)}  # fmt: skip


def main(out: Path = OUT) -> list[Path]:
    """Write every inventory into ``out``; returns the paths written."""
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for key, (project, entries) in PROJECTS.items():
        version, items = entries()
        path = out / f"{key}.inv"
        path.write_bytes(inventory(project, version, items))
        written.append(path)
        print(f"{path}: {len(set(items))} names of {project} {version}")
    return written


if __name__ == "__main__":
    main()
