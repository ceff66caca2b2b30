"""The version of grainpress (the same as pyproject.toml's), on the ground floor: the run
machinery reads it without importing the package face :mod:`grainpress`."""

__version__ = "0.1.0"
