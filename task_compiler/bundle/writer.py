"""Atomic bundle writer: everything goes to a temporary sibling folder renamed into place."""

from __future__ import annotations

import io
import json
import os
import shutil
import uuid
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from task_compiler.bundle.schema import MANIFEST, MANIFEST_HASH, REFERENCE, REQUIRED_ARRAYS, SCHEMA_VERSION, check_relpath
from task_compiler.errors import BundleError
from task_compiler.hashing import sha256_bytes

TMP_PREFIX = ".tmp-"

FileContent = bytes | str | Path


def _npz_bytes(arrays: dict[str, np.ndarray]) -> bytes:
    for k, v in arrays.items():
        if v.dtype == object:
            raise BundleError(f"array '{k}' has dtype object; bundles hold numeric arrays only")
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


def clean_stale_tmp(parent: Path) -> None:
    """Remove temporary folders left by writers that died (their pid no longer runs)."""
    if not parent.is_dir():
        return
    for d in parent.glob(f"{TMP_PREFIX}*"):
        try:
            pid = int(d.name.split("-")[-2])
        except (ValueError, IndexError):
            continue
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            shutil.rmtree(d, ignore_errors=True)
        except PermissionError:
            pass


def write_bundle(
    dest: Path,
    manifest: dict[str, Any],
    arrays: dict[str, np.ndarray],
    files: dict[str, FileContent],
    on_file: Callable[[str], None] | None = None,
    check: Callable[[Path], dict[str, str]] | None = None,
) -> Path:
    """Write a bundle folder at ``dest`` (which must not exist) and return it.

    files: bundle-relative POSIX path -> bytes, text, or a source file to copy.
    The manifest gets ``schema_version`` and a sha256 for every file; it is written last,
    then the folder is renamed into place, so readers never see a partial bundle.
    on_file: called after each file is written (tests use it to interrupt the writer).
    check: called on the temporary folder before the manifest is written; it may raise
      (nothing is renamed into place) or return extra text files to add (a validation report).
    """
    dest = Path(dest)
    if dest.exists():
        raise BundleError("bundle folder already exists", where=dest, fix="write a new version or remove the old one")
    missing = set(REQUIRED_ARRAYS) - set(arrays)
    if missing:
        raise BundleError(f"bundle lacks required arrays {sorted(missing)}", where=dest)
    made = [d for d in (dest.parent.parent, dest.parent) if not d.exists()]  # removed again if this write fails
    dest.parent.mkdir(parents=True, exist_ok=True)
    clean_stale_tmp(dest.parent)
    tmp = dest.parent / f"{TMP_PREFIX}{dest.name}-{os.getpid()}-{uuid.uuid4().hex[:8]}"
    tmp.mkdir()
    hashes: dict[str, str] = {}
    try:
        contents: dict[str, FileContent] = dict(files)
        contents[REFERENCE] = _npz_bytes({k: np.asarray(v) for k, v in arrays.items()})
        for rel, content in sorted(contents.items()):
            check_relpath(rel, str(dest))
            target = tmp / rel
            target.parent.mkdir(parents=True, exist_ok=True)
            data = content.read_bytes() if isinstance(content, Path) else content.encode() if isinstance(content, str) else content
            target.write_bytes(data)
            hashes[rel] = sha256_bytes(data)
            if on_file is not None:
                on_file(rel)
        if check is not None:
            for rel, text in check(tmp).items():
                check_relpath(rel, str(dest))
                data = text.encode()
                (tmp / rel).write_bytes(data)
                hashes[rel] = sha256_bytes(data)
        full = dict(manifest)
        full["schema_version"] = SCHEMA_VERSION
        full["arrays"] = {k: list(np.shape(v)) for k, v in sorted(arrays.items())}
        full["files"] = dict(sorted(hashes.items()))
        text = json.dumps(full, indent=2, sort_keys=True, allow_nan=False) + "\n"
        with open(tmp / MANIFEST, "w", encoding="utf-8") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        (tmp / MANIFEST_HASH).write_text(f"{sha256_bytes(text.encode())}  {MANIFEST}\n")
        os.rename(tmp, dest)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        for d in reversed(made):  # no empty task/robot folders from a failed first compile
            try:
                d.rmdir()
            except OSError:
                pass
        raise
    return dest


def derive_bundle(src, dest: Path, arrays: dict[str, np.ndarray], manifest_update: dict[str, Any] | None = None, role: str = "") -> Path:
    """A new bundle from ``src`` (a read Bundle) with arrays added or replaced (later stages use this:
    the approach planner adds approach_*, retargeting adds hand_qpos). Every other file is carried over."""
    from task_compiler.bundle.schema import MANIFEST

    manifest = {k: v for k, v in src.manifest.items() if k not in ("files", "arrays", "schema_version")}
    manifest["version"] = Path(dest).name
    if manifest_update:
        manifest.update(manifest_update)
    if role:
        manifest.setdefault("derived", []).append({"from": src.version, "role": role})
    files = {rel: src.path / rel for rel in src.manifest["files"] if rel not in (REFERENCE, MANIFEST)}
    return write_bundle(Path(dest), manifest, {**dict(src.arrays), **arrays}, files)
