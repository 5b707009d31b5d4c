"""``treesway analyze``: reproduce the paper's claims as numbers and pictures.

- the numbers, no plotting, by what they measure: :mod:`~treesway.analysis.common`
  (the cases, parameters, definitions and result), :mod:`~treesway.analysis.cases`
  (tip motion per case and seed), :mod:`~treesway.analysis.probes` (noise
  exponents, pluck and gust tests), :mod:`~treesway.analysis.contacts` (the
  open problems and the collision comparison), :mod:`~treesway.analysis.claims`
  (the claims and goals, PASS/FAIL) and :mod:`~treesway.analysis.run`
  (:func:`~treesway.analysis.run.run_analysis`, all of it);
- :mod:`treesway.analysis.report` draws the PNG plots and writes the
  self-contained ``report.html`` (matplotlib is imported only there);
- the command line, ``treesway analyze``, is :mod:`treesway.cli.analyze`.

Importing this package imports nothing heavy.
"""

from __future__ import annotations

CASE_NAMES = ("aero-leafy", "aero-leafless", "spring-leafy", "spring-leafless", "aero-leafy-nolift")
"""The five simulated cases, in report order."""

__all__ = ["CASE_NAMES"]
