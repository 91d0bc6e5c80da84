"""Where TCDM's data is read from: ``--tcdm-root``, then ``TCDM_ROOT``, then the copy the
project ships in ``raw_data/tcdm/`` (TCDM's task files, object and robot models, with their
licences; ``tools/vendor_tcdm_data.py`` writes it, its README records the sha256 of every file).

The two copies are interchangeable (the same layout); ``provenance`` tells a bundle's manifest
which one a compile read and which of the files it read differ from the shipped hashes.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

from task_compiler.constants import ENV_TCDM_ROOT  # noqa: F401 - named once there, read (and re-exported) here
from task_compiler.errors import DataNotFoundError, TaskFileError

README = "README.md"
#: The folder below raw_data/ that holds the shipped copy.
SUBDIR = "tcdm"


def is_tree(root: str | Path) -> bool:
    """A TCDM clone's layout (or the shipped copy's): ``tcdm/envs/assets``."""
    return (Path(root) / "tcdm" / "envs" / "assets").is_dir()


def shipped_root() -> Path | None:
    """The shipped copy (``raw_data/tcdm`` of the package's own raw_data), None if absent."""
    from task_compiler.paths import shipped_raw_data

    base = shipped_raw_data()
    if base is None or not is_tree(base / SUBDIR):
        return None
    return (base / SUBDIR).resolve()


@dataclass(frozen=True)
class Root:
    """A TCDM tree and how it was chosen: "--tcdm-root", "TCDM_ROOT", "task file" (the clone a
    task file sits in) or "shipped"."""

    path: Path
    origin: str


def find(explicit: str | Path | None = None, task_file: str | Path | None = None) -> Root:
    """The TCDM tree to read: the flag, then ``TCDM_ROOT``, then the clone a task file sits in
    (``<clone>/trajectories/x.npz``), then the shipped copy. A flag or variable that names no
    TCDM tree is an error, never passed over."""
    for value, origin in ((explicit, "--tcdm-root"), (os.environ.get(ENV_TCDM_ROOT), ENV_TCDM_ROOT)):
        if value:
            if not is_tree(value):
                raise DataNotFoundError(
                    "not a TCDM tree (no tcdm/envs/assets)",
                    where=value,
                    fix=f"point {origin} at a TCDM clone with its submodules, or unset it to use the shipped copy (raw_data/tcdm)",
                )
            return Root(Path(value).resolve(), origin)
    shipped = shipped_root()
    if task_file is not None:
        clone = Path(task_file).resolve().parent.parent
        if is_tree(clone):
            return Root(clone, "shipped" if clone == shipped else "task file")
    if shipped is None:
        raise DataNotFoundError(
            "no TCDM data: the shipped copy (raw_data/tcdm) is missing",
            where=f"${ENV_TCDM_ROOT}",
            fix=f"reinstall task-compiler, pass --tcdm-root or set {ENV_TCDM_ROOT} to a TCDM clone (with its submodules)",
        )
    return Root(shipped, "shipped")


def task_file(name: str, explicit: str | Path | None = None) -> Path | None:
    """``trajectories/<name>`` of the tree ``find`` picks (flag, ``TCDM_ROOT``, shipped copy);
    None if that tree lacks it."""
    p = find(explicit).path / "trajectories" / name
    return p if p.is_file() else None


@lru_cache(maxsize=4)
def _hashes(readme: Path, mtime: float) -> dict[str, str]:
    out: dict[str, str] = {}
    inside = False
    for line in readme.read_text().splitlines():
        if line.startswith("## sha256"):
            inside = True
        elif inside and len(line) > 66 and line[64:66] == "  ":
            out[line[66:]] = line[:64]
    return out


def shipped_hashes() -> dict[str, str]:
    """relative path -> sha256 of every shipped file, from its README; {} without a shipped copy."""
    root = shipped_root()
    if root is None or not (root / README).is_file():
        return {}
    p = root / README
    return _hashes(p, p.stat().st_mtime)


def damaged() -> list[str]:
    """The shipped files whose content no longer matches the README's sha256 (or are missing)."""
    from task_compiler.hashing import sha256_file

    root = shipped_root()
    if root is None:
        return []
    return [rel for rel, h in shipped_hashes().items() if not (root / rel).is_file() or sha256_file(root / rel) != h]


def check_shipped(files: dict[str, str], root: Root) -> None:
    """Refuse a compile from the shipped copy when a file it read is damaged (its hash differs
    from the README's): the one-line error names the file."""
    if root.origin != "shipped":
        return
    expected = shipped_hashes()
    for rel, h in sorted(files.items()):
        if rel in expected and expected[rel] != h:
            raise TaskFileError(
                "shipped TCDM file damaged (its sha256 differs from raw_data/tcdm/README.md)",
                where=root.path / rel,
                fix="restore it (git checkout raw_data/tcdm, or reinstall task-compiler), or point --tcdm-root at a TCDM clone",
            )


def provenance(files: dict[str, str], root: Root) -> dict:
    """What a manifest records: which tree was read, and which of the files read (relative
    path -> sha256) differ from the shipped copy's hashes or are not in it."""
    expected = shipped_hashes()
    differs = sorted(rel for rel, h in files.items() if rel in expected and expected[rel] != h)
    unknown = sorted(rel for rel in files if rel not in expected)
    return {
        "origin": root.origin,
        "root": str(root.path),
        "matches_shipped": not differs and not unknown,
        "differs_from_shipped": differs,
        "not_in_shipped": unknown,
    }
