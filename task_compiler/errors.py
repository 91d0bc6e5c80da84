"""One error root with specific subclasses; every message says what failed, where, and the fix."""

from __future__ import annotations

from pathlib import Path


class TaskCompilerError(Exception):
    """Root of every error task-compiler raises on purpose.

    The message is one line: ``<where>: <what failed>; <fix>``.
    """

    def __init__(self, what: str, *, where: str | Path | None = None, fix: str | None = None):
        self.what = what
        self.where = str(where) if where is not None else None
        self.fix = fix
        parts = []
        if self.where:
            parts.append(f"{self.where}: ")
        parts.append(what)
        if fix:
            parts.append(f"; {fix}")
        super().__init__("".join(parts).replace("\n", " "))


class TaskFileError(TaskCompilerError):
    """A human-written task or keyframe file is invalid."""


class MeshError(TaskCompilerError):
    """An object mesh cannot be loaded, repaired or used."""


class RobotError(TaskCompilerError):
    """A robot is unknown or its model is unusable."""


class BundleError(TaskCompilerError):
    """A bundle is missing, malformed or fails verification."""


class SchemaVersionError(BundleError):
    """A bundle was written with a schema this reader does not know."""


class HashMismatchError(BundleError):
    """A bundle file does not match the sha256 in its manifest."""


class ValidationError(TaskCompilerError):
    """A compiled task failed a hard validation check."""


class DataNotFoundError(TaskCompilerError):
    """External data (task files, reference data) could not be located."""


class EnvStateError(TaskCompilerError):
    """The env was stepped out of turn (before reset, after the episode ended) or with a bad action."""


class PolicyFileError(TaskCompilerError):
    """A policy zip that is missing, truncated, damaged, or not one this package can rebuild."""
