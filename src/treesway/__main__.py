"""``python -m treesway``: the same as the ``treesway`` command (and ``python -m treesway.cli``)."""

import sys

from treesway.cli.main import main

sys.exit(main())
