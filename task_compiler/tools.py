"""Versions of the installed tools, as stage keys record them."""

from __future__ import annotations

import os
from functools import lru_cache


def _norm(name: str) -> str:
    return name.lower().replace("-", "_").replace(".", "_")


@lru_cache(maxsize=1)
def _installed() -> dict[str, str]:
    """name -> version from the ``*.dist-info`` folder names on sys.path (fast: no METADATA parsing)."""
    import sys

    found: dict[str, str] = {}
    for entry in sys.path:
        try:
            names = os.listdir(entry or ".")
        except OSError:
            continue
        for n in names:
            if n.endswith(".dist-info") and "-" in n:
                dist, _, ver = n[: -len(".dist-info")].partition("-")
                found.setdefault(_norm(dist), ver)
    return found


def _version(name: str) -> str:
    v = _installed().get(_norm(name))
    if v is not None:
        return v
    from importlib import metadata

    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return "absent"


def tool_versions(*names: str) -> dict[str, str]:
    """name -> installed version ("absent" where not installed)."""
    return {n: _version(n) for n in names}
