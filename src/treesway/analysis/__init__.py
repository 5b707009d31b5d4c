"""``treesway analyze``: reproduce the paper's claims as numbers and pictures.

- :mod:`treesway.analysis.metrics` runs the cases and computes every number
  (no plotting);
- :mod:`treesway.analysis.report` draws the PNG plots and writes the
  self-contained ``report.html`` (matplotlib is imported only there);
- :mod:`treesway.analysis.command` is the command-line entry point.

Importing this package imports nothing heavy.
"""

from __future__ import annotations

CASE_NAMES = ("aero-leafy", "aero-leafless", "spring-leafy", "spring-leafless", "aero-leafy-nolift")
"""The five simulated cases, in report order."""

__all__ = ["CASE_NAMES"]
