"""Bundle format v1: round trip, tampering, schema, atomic writes, path safety."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from task_compiler.bundle import schema
from task_compiler.bundle.reader import read_bundle
from task_compiler.bundle.writer import TMP_PREFIX, write_bundle
from task_compiler.errors import BundleError, HashMismatchError, SchemaVersionError
from tests.helpers import rewrite_manifest


def _arrays(n=5, nq=3):
    t = np.arange(n) * 0.04
    q = np.tile([1.0, 0, 0, 0], (n, 1))
    return {"time": t, "object_pos": np.random.default_rng(0).normal(size=(n, 3)), "object_quat": q, "pregrasp_qpos": np.linspace(0, 1, nq)}


def _write(dest: Path, **kw):
    from task_compiler.types import RewardParams

    manifest = {
        "task_id": "t-x",
        "robot": {"name": "adroit"},
        "object": {"name": "box"},
        "control": {"timestep": 0.004, "substeps": 10},
        "reward": RewardParams().to_dict(),
        "scene": "scene.xml",
        "reference": "reference.npz",
        "note": "ünïcode",
    }
    files = {"scene.xml": "<mujoco/>", "meshes/object/a.stl": b"\x00\x01solid"}
    return write_bundle(dest, manifest, _arrays(), files, **kw)


def test_round_trip_identical(tmp_path):
    dest = _write(tmp_path / "v1")
    b = read_bundle(dest)
    for k, v in _arrays().items():
        assert np.array_equal(b.arrays[k], v) and b.arrays[k].dtype == v.dtype
    m = json.loads((dest / schema.MANIFEST).read_text())
    assert b.manifest == m
    assert m["schema_version"] == schema.SCHEMA_VERSION
    assert set(m["files"]) == {"scene.xml", "meshes/object/a.stl", "reference.npz"}
    assert m["arrays"]["object_pos"] == [5, 3]
    with pytest.raises(ValueError):
        b.arrays["time"][0] = 1.0  # read-only


def test_tampered_file_detected(tmp_path):
    dest = _write(tmp_path / "v1")
    (dest / "meshes/object/a.stl").write_bytes(b"evil")
    with pytest.raises(HashMismatchError, match="meshes/object/a.stl' does not match its sha256"):
        read_bundle(dest)


def test_tampered_arrays_detected(tmp_path):
    dest = _write(tmp_path / "v1")
    np.savez(dest / "reference.npz", **{**_arrays(), "time": np.zeros(5)})
    with pytest.raises(HashMismatchError, match="reference.npz"):
        read_bundle(dest)


def test_missing_file_detected(tmp_path):
    dest = _write(tmp_path / "v1")
    os.remove(dest / "scene.xml")
    with pytest.raises(BundleError, match="'scene.xml' listed in the manifest is missing; recompile"):
        read_bundle(dest)


def test_unknown_schema_refused(tmp_path):
    dest = _write(tmp_path / "v1")
    m = json.loads((dest / schema.MANIFEST).read_text())
    m["schema_version"] = 99
    (dest / schema.MANIFEST).write_text(json.dumps(m))
    with pytest.raises(SchemaVersionError, match="schema version 99 is not supported .*reads 1.*upgrade task-compiler"):
        read_bundle(dest)


@pytest.mark.parametrize("evil", ["../outside.txt", "/etc/passwd", "meshes/../../x", "C:\\x", "~/x"])
def test_path_traversal_refused(tmp_path, evil):
    dest = _write(tmp_path / "v1")
    (tmp_path / "outside.txt").write_text("x")
    m = json.loads((dest / schema.MANIFEST).read_text())
    m["files"][evil] = "0" * 64
    (dest / schema.MANIFEST).write_text(json.dumps(m))
    with pytest.raises(HashMismatchError, match="manifest.json does not match its sha256"):
        read_bundle(dest)
    from task_compiler.hashing import sha256_file

    (dest / schema.MANIFEST_HASH).write_text(sha256_file(dest / schema.MANIFEST))  # an edit with its hash redone
    with pytest.raises(BundleError, match="escapes the bundle"):
        read_bundle(dest)


def test_writer_refuses_escaping_paths_and_object_arrays(tmp_path):
    with pytest.raises(BundleError, match="escapes"):
        write_bundle(tmp_path / "v1", {}, _arrays(), {"../x": "y"})
    assert not (tmp_path / "v1").exists() and not list(tmp_path.glob(f"{TMP_PREFIX}*"))
    with pytest.raises(BundleError, match="dtype object"):
        write_bundle(tmp_path / "v2", {}, {**_arrays(), "bad": np.array([{}], dtype=object)}, {})


def test_reader_loads_without_pickle(tmp_path):
    dest = _write(tmp_path / "v1")
    np.savez(dest / "reference.npz", **_arrays(), evil=np.array([{"a": 1}], dtype=object))
    m = json.loads((dest / schema.MANIFEST).read_text())
    from task_compiler.hashing import sha256_file

    m["files"]["reference.npz"] = sha256_file(dest / "reference.npz")
    rewrite_manifest(dest, m)
    with pytest.raises(BundleError, match="cannot read reference.npz"):
        read_bundle(dest)


def test_failed_check_leaves_no_bundle(tmp_path):
    def check(tmp):
        raise RuntimeError("gate said no")

    with pytest.raises(RuntimeError):
        _write(tmp_path / "v1", check=check)
    assert list(tmp_path.iterdir()) == []


WRITER = """
import time
from tests.test_bundle import _write
from pathlib import Path
def slow(rel):
    print("wrote", rel, flush=True)
    time.sleep(60)
_write(Path({dest!r}), on_file=slow)
"""


def test_killed_writer_leaves_no_bundle_and_keeps_previous(tmp_path):
    repo = str(Path(__file__).resolve().parent.parent)
    v1 = _write(tmp_path / "v1")
    before = {p.name: p.read_bytes() for p in v1.rglob("*") if p.is_file()}
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [repo, os.environ.get("PYTHONPATH")]))}  # tests/ importable in the child
    proc = subprocess.Popen([sys.executable, "-c", WRITER.format(dest=str(tmp_path / "v2"))], stdout=subprocess.PIPE, text=True, env=env)
    line = proc.stdout.readline()  # the writer is mid-way: one file written, sleeping
    assert line.startswith("wrote")
    assert list(tmp_path.glob(f"{TMP_PREFIX}v2-*"))
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=10)
    assert not (tmp_path / "v2").exists()
    assert read_bundle(v1).manifest["task_id"] == "t-x"
    assert {p.name: p.read_bytes() for p in v1.rglob("*") if p.is_file()} == before
    # the next write cleans the dead writer's temporary folder
    _write(tmp_path / "v3")
    assert not list(tmp_path.glob(f"{TMP_PREFIX}*"))


def test_without_latest_the_highest_version_by_number_wins(tmp_path):
    """v10 is newer than v9 (string order would pick v9)."""
    from task_compiler.bundle.reader import resolve_bundle
    from task_compiler.bundle.schema import MANIFEST

    for v in ("v2", "v9", "v10"):
        (tmp_path / v).mkdir()
        (tmp_path / v / MANIFEST).write_text("{}")
    assert resolve_bundle(tmp_path).name == "v10"
    (tmp_path / "LATEST").write_text("v11\n")  # pointing at a missing version: the fallback
    assert resolve_bundle(tmp_path).name == "v10"


def test_the_manifest_is_hashed_and_its_values_checked(sphere_bundle, tmp_path):
    """An edited manifest.json is refused by its sha256 (manifest.sha256); a manifest whose values
    are out of bounds, of the wrong type or missing is refused before any use, in one line, even
    with its hash recomputed (v1-v4 bundles have no hash file)."""
    import json
    import shutil

    from task_compiler.bundle.reader import read_bundle
    from task_compiler.errors import BundleError, HashMismatchError
    from task_compiler.hashing import sha256_bytes

    b = tmp_path / "v1"
    shutil.copytree(sphere_bundle, b)
    m = json.loads((b / "manifest.json").read_text())
    assert (b / "manifest.sha256").read_text().split()[0] == sha256_bytes((b / "manifest.json").read_bytes())

    def write(man, rehash):
        text = json.dumps(man, indent=2, sort_keys=True) + "\n"
        (b / "manifest.json").write_text(text)
        if rehash:
            (b / "manifest.sha256").write_text(f"{sha256_bytes(text.encode())}  manifest.json\n")

    write({**m, "reward": {**m["reward"], "omega": 0.5}}, rehash=False)
    with pytest.raises(HashMismatchError, match="manifest.json does not match its sha256"):
        read_bundle(b)
    for change, says in (
        ({"reward": {**m["reward"], "omega": -1}}, r"reward.omega = -1 is not a number in"),
        ({"control": {**m["control"], "substeps": 1e9}}, r"control.substeps = 1000000000.0 is not a whole number"),
        ({"control": {**m["control"], "timestep": "fast"}}, r"control.timestep = 'fast'"),
        ({"control": None}, r"no 'control' section"),
    ):
        write({**m, **change}, rehash=True)
        with pytest.raises(BundleError, match=says) as e:
            read_bundle(b)
        assert "\n" not in str(e.value)
    write(m, rehash=True)
    assert read_bundle(b).manifest["reward"] == m["reward"]
    (b / "manifest.sha256").unlink()  # a v5 bundle without its hash file
    with pytest.raises(BundleError, match="manifest.sha256 is missing"):
        read_bundle(b)


def test_an_empty_reference_with_its_hash_redone_is_named(tmp_path):
    from task_compiler.hashing import sha256_file

    dest = _write(tmp_path / "v1")
    (dest / "reference.npz").write_bytes(b"")
    m = json.loads((dest / schema.MANIFEST).read_text())
    m["files"]["reference.npz"] = sha256_file(dest / "reference.npz")
    rewrite_manifest(dest, m)
    with pytest.raises(BundleError, match="cannot read reference.npz") as e:
        read_bundle(dest)
    assert "\n" not in str(e.value)
