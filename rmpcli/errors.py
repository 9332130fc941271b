"""The project's exception types: :class:`RmpError` and its kinds, for every error a user can cause."""

from __future__ import annotations


class RmpError(Exception):
    """A user-facing error: the message names the file/field/value and what is valid.

    Every error a *user* can cause (bad file, bad config value, missing artifact) is one. The CLI prints its
    message on one line and exits non-zero, with no traceback. Anything else escaping is a bug and keeps its
    traceback."""

    exit_code = 2

    def __init__(self, message: str) -> None:
        # keep it one line: a user reads this in a terminal or a CI log
        super().__init__(" ".join(str(message).split()))


class ConfigError(RmpError):
    """A configuration key, value or type is invalid."""


class DemoError(RmpError):
    """A demonstration file or its contents cannot be used."""


class ArtifactError(RmpError):
    """An HDF5 artifact is missing, truncated, of the wrong kind or version."""


class OutputExistsError(RmpError):
    """An output exists and ``--force`` was not given."""


class FitError(RmpError):
    """A fit (QP, training) failed or its result violates a required property."""
