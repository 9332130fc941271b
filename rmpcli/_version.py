"""The package version, in one place: ``pyproject.toml`` reads it (``[tool.setuptools.dynamic]``) and
``rmpcli.__version__`` re-exports it; the artifact writers import it from here (importing ``rmpcli``
itself from ``rmpcli.io`` would make a loop: ``rmpcli`` -> ``policy`` -> ``io`` -> ``rmpcli``)."""

__version__ = "0.1.0"
