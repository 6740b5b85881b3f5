"""robodiag-train: offline training and export of robodiag model bundles."""

__version__ = "0.1.0"
