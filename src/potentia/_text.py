"""How messages, progress lines and plots write things: one-line errors, H:MM:SS clocks, units."""

from __future__ import annotations


def one_line(exc: BaseException | str) -> str:
    """An error's message on one line (HDF5's and NumPy's messages can hold line breaks)."""
    return " ".join(str(exc).split())


def clock(seconds: float) -> str:
    """``seconds`` as M:SS, or H:MM:SS from an hour on (rounded to the second; negative counts as 0).

    >>> clock(75.4), clock(3725)
    ('1:15', '1:02:05')
    """
    seconds = max(0, int(round(seconds)))
    h, rest = divmod(seconds, 3600)
    m, s = divmod(rest, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m}:{s:02d}"


#: How summaries and plots write the units of a scene's ``[simulation] units``: energy, time and mass.
UNIT_LABELS = {
    "SI": {"energy": "J", "time": "s", "mass": "kg"},
    "reduced": {"energy": "ε", "time": "τ", "mass": "(reduced)"},
}


def unit(units: str, quantity: str) -> str:
    """The unit of ``quantity`` ("energy", "time", "mass") in the unit system ``units`` ("SI" or "reduced").

    >>> unit("SI", "energy"), unit("reduced", "time")
    ('J', 'τ')
    """
    return UNIT_LABELS[units][quantity]
