"""The package's version, in a leaf of its own: the modules that record it (the command line, the
output folders' manifests, the study workers) read it here, not from the package."""

__version__ = "0.1.0"
