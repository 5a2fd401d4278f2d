"""The site's Sphinx extension (docs/_ext) is imported from its folder, as docs/conf.py imports it."""

import sys
from pathlib import Path

EXT = Path(__file__).resolve().parents[2] / "docs" / "_ext"
if str(EXT) not in sys.path:
    sys.path.insert(0, str(EXT))
