"""``python -m potentia`` runs the ``potentia`` command."""

import sys

from .cli import main

sys.exit(main())
