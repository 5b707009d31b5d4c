"""``python -m treesway.cli``: the same as the ``treesway`` command."""

import sys

from treesway.cli.main import main

sys.exit(main())
