"""``python -m potentia.cli`` runs the ``potentia`` command."""

import sys

from . import main

sys.exit(main())
