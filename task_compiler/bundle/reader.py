"""Bundle reader: verifies schema version, paths and hashes; loads arrays without pickle."""

from __future__ import annotations

import json
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from task_compiler.bundle.schema import LATEST, MANIFEST, MANIFEST_HASH, OBJECT_KINDS, REFERENCE, REQUIRED_ARRAYS, SCENE, SUPPORTED_SCHEMAS, check_relpath, check_values, object_kind
from task_compiler.errors import BundleError, HashMismatchError, SchemaVersionError
from task_compiler.hashing import sha256_bytes, sha256_file

if TYPE_CHECKING:
    import numpy as np


@dataclass(frozen=True)
class Bundle:
    """A compiled task read from disk. ``arrays`` maps names to read-only numpy arrays."""

    path: Path
    manifest: dict[str, Any]
    arrays: dict[str, np.ndarray]

    @property
    def scene_path(self) -> Path:
        return self.path / self.manifest.get("scene", SCENE)

    @property
    def task_id(self) -> str:
        return self.manifest["task_id"]

    @property
    def robot(self) -> str:
        return self.manifest["robot"]["name"]

    @property
    def version(self) -> str:
        return self.manifest.get("version", self.path.name)


def resolve_bundle(path: str | Path) -> Path:
    """A version folder (holds manifest.json), or a task/robot folder (its LATEST version)."""
    p = Path(path)
    if (p / MANIFEST).is_file():
        return p
    latest = p / LATEST
    if latest.is_file():
        try:
            v = latest.read_text(encoding="utf-8").strip()
        except (UnicodeDecodeError, OSError):  # a damaged LATEST: fall back to the highest version
            v = ""
        if v:
            check_relpath(v, str(latest))
            if (p / v / MANIFEST).is_file():
                return p / v
    if p.is_dir():  # no usable LATEST: the highest version, by number (v10 after v9)
        versions = sorted((d for d in p.iterdir() if d.name[:1] == "v" and d.name[1:].isdigit() and (d / MANIFEST).is_file()), key=lambda d: int(d.name[1:]))
        if versions:
            return versions[-1]
    raise BundleError("no bundle here (no manifest.json)", where=p, fix="pass a folder under compiled_tasks/ (see task-compiler list)")


def read_manifest(path: Path) -> dict[str, Any]:
    mpath = path / MANIFEST
    if not mpath.is_file():
        raise BundleError("bundle has no manifest.json", where=path, fix="recompile the task: the bundle is incomplete")
    raw = mpath.read_bytes()
    try:
        manifest = json.loads(raw.decode("utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise BundleError(f"manifest.json is not valid JSON ({e})", where=mpath, fix="recompile the task") from None
    if not isinstance(manifest, dict):
        raise BundleError("manifest.json is not a JSON object", where=mpath, fix="recompile the task")
    version = manifest.get("schema_version")
    if version not in SUPPORTED_SCHEMAS:
        raise SchemaVersionError(
            f"bundle schema version {version!r} is not supported (this task-compiler reads {', '.join(map(str, SUPPORTED_SCHEMAS))})",
            where=mpath,
            fix="upgrade task-compiler (pip install -U task-compiler) or recompile the task with this version",
        )
    hpath = path / MANIFEST_HASH
    if hpath.is_file() or version >= 5:  # v5 on: the manifest's own sha256 beside it
        try:
            recorded = hpath.read_text(encoding="utf-8").split()[0]
        except (OSError, UnicodeDecodeError, IndexError):
            raise BundleError(f"{MANIFEST_HASH} is missing or unreadable", where=path, fix="recompile the task (the bundle is incomplete or was edited)") from None
        if recorded != sha256_bytes(raw):
            raise HashMismatchError("manifest.json does not match its sha256 (manifest.sha256)", where=mpath, fix="the manifest was edited after compiling: recompile the task")
    check_values(manifest, str(mpath))
    return manifest


def verify_files(path: Path, manifest: dict[str, Any]) -> None:
    """Every listed file exists inside the bundle and matches its sha256."""
    files = manifest.get("files")
    if not isinstance(files, dict) or not files:
        raise BundleError("manifest lists no files", where=path / MANIFEST, fix="recompile the task")
    root = path.resolve()
    for rel, digest in files.items():
        check_relpath(rel, str(path / MANIFEST))
        f = (path / rel).resolve()
        if root not in f.parents:
            raise BundleError(f"path '{rel}' escapes the bundle", where=path / MANIFEST, fix="recompile the task")
        if not f.is_file():
            raise BundleError(f"file '{rel}' listed in the manifest is missing", where=path, fix="recompile the task (task-compiler compile TASK)")
        actual = sha256_file(f)
        if actual != digest:
            raise HashMismatchError(
                f"file '{rel}' does not match its sha256 (manifest {digest[:12]}, file {actual[:12]})",
                where=path,
                fix="the bundle was modified after compiling: recompile the task",
            )
    for key in ("scene", "reference"):
        rel = manifest.get(key)
        if rel is not None and rel not in files:
            check_relpath(str(rel), str(path / MANIFEST))
            raise BundleError(f"manifest {key} '{rel}' is not among its hashed files", where=path / MANIFEST, fix="recompile the task")


def load_arrays(path: Path, manifest: dict[str, Any]) -> dict[str, np.ndarray]:
    import numpy as np

    rel = manifest.get("reference", REFERENCE)
    check_relpath(rel, str(path / MANIFEST))
    try:
        with np.load(path / rel, allow_pickle=False) as npz:
            arrays = {k: npz[k] for k in npz.files}
    except (ValueError, OSError, EOFError, zipfile.BadZipFile) as e:
        raise BundleError(f"cannot read {rel} ({type(e).__name__}: {str(e)[:80] or 'empty file'})", where=path, fix="recompile the task") from None
    kind = object_kind(manifest)
    if kind not in OBJECT_KINDS:
        raise BundleError(f"object kind '{kind}' unknown", where=path / MANIFEST, fix="upgrade task-compiler or recompile the task")
    missing = set(REQUIRED_ARRAYS) - set(arrays)
    if kind == "articulated" and "object_joint_qpos" not in arrays:
        missing.add("object_joint_qpos")
    if missing:
        raise BundleError(f"{rel} lacks arrays {sorted(missing)}", where=path, fix="recompile the task")
    for a in arrays.values():
        a.setflags(write=False)
    return arrays


def load_model(path: Path, manifest: dict[str, Any]):
    """The bundle's compiled MjModel: ``scene_binary`` (exact) where the manifest lists one and this
    MuJoCo reads it, else ``scene.xml``. Returns (model, which)."""
    import mujoco

    binary = manifest.get("scene_binary")
    if binary:
        check_relpath(binary, str(path / MANIFEST))
        try:
            return mujoco.MjModel.from_binary_path(str(path / binary)), binary
        except (ValueError, RuntimeError):  # another MuJoCo version's binary: the XML (6-digit numbers) is near, not exact
            pass
    return mujoco.MjModel.from_xml_path(str(path / manifest.get("scene", SCENE))), manifest.get("scene", SCENE)


def read_bundle(path: str | Path, verify: bool = True) -> Bundle:
    """Read a bundle; with ``verify`` every file's sha256 is checked first."""
    p = resolve_bundle(path)
    manifest = read_manifest(p)
    if verify:
        verify_files(p, manifest)
    return Bundle(path=p, manifest=manifest, arrays=load_arrays(p, manifest))
