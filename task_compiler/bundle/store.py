"""The bundle store: a task/robot folder's versions, its LATEST, and the lock writers take.

    compiled_tasks/<task>/<robot>/  v1/ v2/ ... LATEST
    compiled_tasks/.locks/<task>__<robot>.lock

Versions are ordered by number (v10 after v9). Every writer (the compiler, the planner) holds
``lock(home)`` from "is an up-to-date version there?" to "LATEST points at the version written",
so two compiles of one task at once serialise: the second finds the first's bundle up to date
(the same build key is never written twice) or writes the next version; no work is lost and
LATEST always names a complete version. The lock is an ``fcntl`` advisory lock on a file
beside the task folders (released by the kernel when a writer dies), so a compile that fails
leaves no empty task/robot folder behind.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from pathlib import Path

from task_compiler.bundle.reader import read_manifest, verify_files
from task_compiler.bundle.schema import LATEST, MANIFEST
from task_compiler.errors import BundleError

LOCK = ".lock"


def bundle_home(out_root: Path, task_id: str, robot: str) -> Path:
    return Path(out_root) / task_id / robot


def list_versions(home: Path) -> list[Path]:
    """Complete versions (with a manifest), oldest first, by number."""
    if not home.is_dir():
        return []
    vs = [d for d in home.iterdir() if d.is_dir() and d.name.startswith("v") and d.name[1:].isdigit() and (d / MANIFEST).is_file()]
    return sorted(vs, key=lambda d: int(d.name[1:]))


def next_version(home: Path) -> str:
    """The name of a new version: one past the highest folder named v<N> (complete or not)."""
    nums = [int(d.name[1:]) for d in home.iterdir() if d.name[:1] == "v" and d.name[1:].isdigit()] if home.is_dir() else []
    return f"v{max(nums) + 1 if nums else 1}"


def set_latest(home: Path, version: str) -> None:
    """Point LATEST at ``version`` atomically; nothing is written when it already does."""
    latest = home / LATEST
    try:
        if latest.read_text().strip() == version:
            return
    except (OSError, UnicodeDecodeError):
        pass
    tmp = home / f".{LATEST}.{os.getpid()}.tmp"
    tmp.write_text(version + "\n")
    os.replace(tmp, latest)


def find_up_to_date(home: Path, build_key: str) -> Path | None:
    """The newest version built from ``build_key`` in this compiler's bundle schema whose files
    verify, or None (a bundle of an older schema is read, never taken as up to date: what a key
    leaves out, such as how a limit applies, may have changed with the schema)."""
    from task_compiler.bundle.schema import SCHEMA_VERSION

    for v in reversed(list_versions(home)):
        try:
            m = read_manifest(v)
        except BundleError:
            continue
        if m.get("build_key") == build_key and m.get("schema_version") == SCHEMA_VERSION:
            try:
                verify_files(v, m)
            except BundleError:
                continue
            return v
    return None


@contextlib.contextmanager
def lock(home: Path, purpose: str = "") -> Iterator[None]:
    """Hold the task/robot folder's writer lock (blocks while another writer holds it); a
    ``purpose`` ("plan") names a lock of its own, held for longer work than a write."""
    import fcntl

    locks = home.parent.parent / ".locks"
    locks.mkdir(parents=True, exist_ok=True)
    with open(locks / f"{home.parent.name}__{home.name}{'.' + purpose if purpose else ''}{LOCK}", "a") as f:
        fcntl.flock(f, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)
