"""The package version (its own module, so that no module below the package's front imports the front)."""

__version__ = "0.1.0"
