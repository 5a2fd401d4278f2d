"""Parse generated reStructuredText with docutils, failing on any warning."""

from __future__ import annotations

import re

from docutils.core import publish_doctree
from docutils.utils import SystemMessage


def parse(lines: list[str]):
    """The doctree of ``lines``; fails on a warning or an error of the markup.

    Sphinx's roles (``:class:`...```) become plain interpreted text, and its ``code-block`` docutils'
    ``code``, which docutils alone knows.
    """
    text = re.sub(r":[a-z]+:`", "`", "\n".join(lines)).replace(".. code-block::", ".. code::")
    try:
        return publish_doctree(text, settings_overrides={"report_level": 2, "halt_level": 2, "warning_stream": False})
    except SystemMessage as exc:  # re-raised with the text, to see where
        raise AssertionError(f"{exc}\n---\n{text}") from None
