"""One resolver for package resources, user data and caches.

Order everywhere: an explicit argument (CLI flag), then an environment
variable, then a default. Nothing here runs at import time.
"""

from __future__ import annotations

import importlib.util
import os
from pathlib import Path

from task_compiler.constants import ENV_CACHE, ENV_OUTPUT, ENV_RAW_DATA, ENV_REFERENCE  # noqa: F401 - named once there, read (and re-exported) here
from task_compiler.errors import DataNotFoundError


def shipped_raw_data() -> Path | None:
    """The data the package ships: a checkout's ``raw_data/`` beside the package, or the wheel's
    ``task_compiler/_raw_data`` (pyproject's force-include); None when neither is there."""
    pkg = Path(__file__).resolve().parent
    for cand in (pkg.parent / "raw_data", pkg / "_raw_data"):
        if (cand / "tasks").is_dir():
            return cand
    return None


def raw_data_dir(explicit: str | Path | None = None) -> Path:
    """Folder holding the embedded tasks and the bundled TCDM data (``raw_data/``).

    Flag, then ``TASK_COMPILER_RAW_DATA``, then ``./raw_data``, then the package's own copy
    (``shipped_raw_data``), so an installed wheel works from any folder.
    """
    given = explicit or os.environ.get(ENV_RAW_DATA)
    if given:  # a folder the user named is used or refused, never passed over
        if not Path(given).is_dir():
            raise DataNotFoundError("raw_data folder not found", where=given, fix=f"pass --raw-data DIR or set {ENV_RAW_DATA} to an existing folder")
        return Path(given).resolve()
    for cand in (Path.cwd() / "raw_data", shipped_raw_data()):
        if cand and (cand / "tasks").is_dir():
            return cand.resolve()
    raise DataNotFoundError(
        "no raw_data folder found",
        where=Path.cwd() / "raw_data",
        fix=f"reinstall task-compiler (its wheel ships raw_data), pass --raw-data DIR or set {ENV_RAW_DATA}",
    )


def cache_dir(explicit: str | Path | None = None) -> Path:
    """Pipeline cache: flag, ``TASK_COMPILER_CACHE``, ``$XDG_CACHE_HOME/task-compiler``."""
    if explicit:
        return Path(explicit).resolve()
    if os.environ.get(ENV_CACHE):
        return Path(os.environ[ENV_CACHE]).resolve()
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return (Path(base) / "task-compiler").resolve()


def output_dir(explicit: str | Path | None = None) -> Path:
    """Where bundles go: flag, ``TASK_COMPILER_OUTPUT``, ``./compiled_tasks``."""
    if explicit:
        return Path(explicit).resolve()
    if os.environ.get(ENV_OUTPUT):
        return Path(os.environ[ENV_OUTPUT]).resolve()
    return (Path.cwd() / "compiled_tasks").resolve()


def reference_data_dir() -> Path | None:
    """Optional reference data (TCDM task files, DAPG demos): ``TASK_COMPILER_REFERENCE``.

    Returns None when unset or missing; callers that need it skip or raise.
    """
    env = os.environ.get(ENV_REFERENCE)
    if env and Path(env).is_dir():
        return Path(env).resolve()
    return None


def package_dir(name: str) -> Path:
    """Folder of an installed package, found without importing it."""
    spec = importlib.util.find_spec(name)
    if spec is None or not spec.submodule_search_locations:
        raise DataNotFoundError(
            f"python package '{name}' is not installed",
            fix=f"pip install {name.replace('_', '-')}",
        )
    return Path(next(iter(spec.submodule_search_locations)))
