"""Input validation shared by the system, the terms and the simulator.

Every check raises ``ValueError`` with a message that names the argument,
the offending entry and what was expected, so that a user's mistake is
reported where it is made (at construction or at ``ParticleSystem.add``).
"""

from __future__ import annotations

import numbers

import numpy as np


def vectors(value, name: str, *, count: int | None = None) -> np.ndarray:
    """Return ``value`` as a finite float64 array of shape (count, 3)."""
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be an array of numbers of shape (n, 3): {exc}") from None
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ValueError(f"{name} must have shape (n, 3), got {arr.shape}")
    if count is not None and arr.shape[0] != count:
        raise ValueError(f"{name} must have shape ({count}, 3), got {arr.shape}")
    _finite(arr, name)
    return np.ascontiguousarray(arr)


def vector3(value, name: str) -> np.ndarray:
    """Return ``value`` as a finite float64 array of shape (3,)."""
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be three numbers: {exc}") from None
    if arr.shape != (3,):
        raise ValueError(f"{name} must have shape (3,), got {arr.shape}")
    _finite(arr, name)
    return arr


def _finite(arr: np.ndarray, name: str) -> None:
    bad = ~np.isfinite(arr)
    if bad.any():
        where = tuple(int(i) for i in np.argwhere(bad)[0])
        where_s = where[0] if len(where) == 1 else list(where)
        raise ValueError(f"{name}[{where_s}] = {arr[where]} is not finite")


def scalar(value, name: str, *, positive: bool = False) -> float:
    """Return ``value`` as a finite float, optionally required > 0."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f"{name} must be a real number, got {value!r}")
    value = float(value)
    if not np.isfinite(value):
        raise ValueError(f"{name} = {value} is not finite")
    if positive and value <= 0:
        raise ValueError(f"{name} = {value:g} must be > 0")
    return value


def coefficient(value, name: str, count: int, *, signed: bool = False, positive: bool = False) -> np.ndarray:
    """Return a per-element coefficient as a float64 array of shape (count,).

    ``value`` is a scalar (applied to every element) or an array of shape
    (count,). Unless ``signed``, negative entries are refused; with
    ``positive``, zero is refused as well.
    """
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a number or an array of numbers: {exc}") from None
    given_scalar = arr.ndim == 0
    if not given_scalar and arr.shape != (count,):
        raise ValueError(f"{name} must be a scalar or have shape ({count},), got {arr.shape}")
    arr = np.ascontiguousarray(np.broadcast_to(arr, (count,)), dtype=np.float64)

    def where(i):
        return name if given_scalar else f"{name}[{i}]"

    bad = ~np.isfinite(arr)
    if bad.any():
        i = int(np.argmax(bad))
        raise ValueError(f"{where(i)} = {arr[i]} is not finite")
    if not signed:
        bad = arr <= 0 if positive else arr < 0
        if bad.any():
            i = int(np.argmax(bad))
            raise ValueError(f"{where(i)} = {arr[i]:g} must be {'> 0' if positive else '>= 0'}")
    return arr


def index_tuples(value, name: str, width: int) -> np.ndarray:
    """Return element indices as an int64 array of shape (m, width).

    Indices are checked against the particle count later, by
    :func:`indices_in_range`, when the term is added to a system.
    A row that names one particle twice is refused: such an element has
    no geometry (a pair (k, k) has d = 0 for ever).
    """
    arr = np.asarray(value)
    if arr.size == 0:
        arr = arr.reshape(0, width)
    if arr.dtype.kind not in "iu":
        if arr.dtype.kind == "f" and np.all(np.isfinite(arr)) and np.all(arr == np.round(arr)):
            arr = arr.astype(np.int64)
        else:
            raise ValueError(f"{name} must be an integer array, got dtype {arr.dtype}")
    if arr.ndim != 2 or arr.shape[1] != width:
        raise ValueError(f"{name} must have shape (m, {width}), got {arr.shape}")
    arr = np.ascontiguousarray(arr, dtype=np.int64)
    for a in range(width):
        for b in range(a + 1, width):
            same = arr[:, a] == arr[:, b]
            if same.any():
                i = int(np.argmax(same))
                raise ValueError(f"{name}[{i}] = {arr[i].tolist()} names particle {arr[i, a]} twice")
    return arr


def indices_in_range(arr: np.ndarray, name: str, n: int) -> None:
    """Refuse indices outside ``0 <= i < n``."""
    bad = (arr < 0) | (arr >= n)
    if bad.any():
        where = tuple(int(i) for i in np.argwhere(bad)[0])
        raise ValueError(f"{name}{list(where)} = {arr[where]} is out of range for a system of {n} particles")


#: The longest name accepted for an output: file systems take 255 bytes, and
#: potentia appends suffixes such as ``_energy.png`` to it.
MAX_NAME_BYTES = 200


def file_name(value: str, name: str) -> str:
    """Return ``value`` if it is a plain file name, one that stays in the folder it is joined to.

    Refused: an empty name, ``.`` and ``..``, path separators (``/``, and ``\\``
    for portability), control characters, and names longer than
    :data:`MAX_NAME_BYTES` bytes in UTF-8.

    >>> file_name("hair", "name")
    'hair'
    >>> file_name("../x", "name")
    Traceback (most recent call last):
    ValueError: name = '../x' is not a plain file name: it contains '/'
    """
    if not isinstance(value, str):
        raise ValueError(f"{name} must be a string, got {value!r}")
    problem = None
    if value.strip() == "":
        problem = "it is empty"
    elif value in (".", ".."):
        problem = f"{value!r} names a folder"
    elif any(sep in value for sep in "/\\"):
        problem = f"it contains {'/' if '/' in value else chr(92)!r}"
    elif any(ord(c) < 32 or 127 <= ord(c) < 160 for c in value):
        c = next(c for c in value if ord(c) < 32 or 127 <= ord(c) < 160)
        problem = f"it contains the control character {c!r}"
    elif len(value.encode("utf-8", "surrogatepass")) > MAX_NAME_BYTES:
        problem = f"it is longer than {MAX_NAME_BYTES} bytes"
    if problem:
        raise ValueError(f"{name} = {value!r} is not a plain file name: {problem}")
    return value
