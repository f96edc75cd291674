"""``python -m fdem_core``: see :mod:`fdem_core.cli`."""

import sys

from .cli import main

sys.exit(main())
