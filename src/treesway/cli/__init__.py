"""The command line, on the roof of the house: ``treesway COMMAND``.

:func:`main` is the ``treesway`` entry point (also ``python -m treesway.cli``).
Nothing outside this package imports it, and argparse is used nowhere else
(``tests/test_layers.py``).
"""

from treesway.cli.main import build_parser, main

__all__ = ["build_parser", "main"]
