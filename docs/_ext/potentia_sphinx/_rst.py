"""Small writers of reStructuredText shared by the directives."""

from __future__ import annotations

import re

_SPECIAL = re.compile(r"([\\`*|_])")


def escape(text: str) -> str:
    """``text`` as literal reStructuredText inline text: the markup characters backslash-escaped."""
    return _SPECIAL.sub(r"\\\1", str(text))


def literal(text: str) -> str:
    """``text`` as an inline literal (an empty one as nothing)."""
    text = str(text)
    return f"``{text}``" if text.strip() else ""


def title(text: str, underline: str) -> list[str]:
    """A section title with its underline, and the blank line after it."""
    return [text, underline * max(len(text), 3), ""]


def list_table(header: list[str], rows: list[list[str]], widths: list[int] | None = None) -> list[str]:
    """A ``list-table`` directive of the given cells (already reStructuredText), header row first."""
    out = [".. list-table::", "   :header-rows: 1"]
    if widths:
        out.append("   :widths: " + " ".join(str(w) for w in widths))
    out.append("")
    for row in [header, *rows]:
        for i, cell in enumerate(row):
            lines = str(cell).splitlines() or [""]
            out.append(("   * - " if i == 0 else "     - ") + lines[0])
            out.extend("       " + line for line in lines[1:])
    out.append("")
    return out
