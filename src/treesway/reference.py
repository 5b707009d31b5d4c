"""Kept for old imports: the plain reference versions live in
:mod:`treesway.dynamics.reference`."""

from .dynamics.reference import *  # noqa: F403
from .dynamics.reference import __all__  # noqa: F401
