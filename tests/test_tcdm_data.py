"""TCDM's data shipped in raw_data/tcdm: its hashes, the resolution order, and what a manifest records."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import pytest

from task_compiler.errors import DataNotFoundError, TaskFileError
from task_compiler.hashing import sha256_file
from task_compiler.pipeline import Cache, compile_task
from task_compiler.sources import tcdm_data


def _linked_copy(src: Path, dst: Path, *real: str) -> Path:
    """A tree of symlinks to ``src`` with the files ``real`` copied (so a test can change them)."""
    shutil.copytree(src, dst, copy_function=os.symlink)
    for rel in real:
        (dst / rel).unlink()
        shutil.copyfile(src / rel, dst / rel)
    return dst


def test_every_shipped_file_matches_its_recorded_hash(tcdm_tree):
    """README.md lists the sha256 of every shipped file, and only of those; each matches; each
    folder's licence file is there."""
    hashes = tcdm_data.shipped_hashes()
    on_disk = {p.relative_to(tcdm_tree).as_posix() for p in tcdm_tree.rglob("*") if p.is_file()} - {tcdm_data.README}
    assert len(hashes) > 300 and set(hashes) == on_disk
    assert tcdm_data.damaged() == []
    assert sum((tcdm_tree / p).stat().st_size for p in on_disk) < 40e6  # the size budget
    for lic in (
        "LICENSE.md",
        "tcdm/envs/assets/meshes/objects/LICENSE",
        "tcdm/envs/assets/meshes/robel/LICENSE",
        "tcdm/envs/assets/meshes/dmanus_sim/LICENSE",
        "tcdm/envs/assets/meshes/YCB_sim/LICENSE",
    ):
        assert lic in hashes
    assert len(list((tcdm_tree / "trajectories").glob("*.npz"))) == 50  # 49 of TCDM-50 (door-open is DAPG's) + dmanus_sim2real
    assert not list(tcdm_tree.rglob("*.py"))  # TCDM's code never ships


def test_resolution_order(tcdm_tree, tmp_path, monkeypatch):
    """--tcdm-root, then TCDM_ROOT, then the shipped copy; a named folder that is no TCDM tree is an error."""
    other = _linked_copy(tcdm_tree, tmp_path / "clone", "tcdm/envs/assets/common.xml")
    monkeypatch.delenv("TCDM_ROOT", raising=False)
    assert tcdm_data.find() == tcdm_data.Root(tcdm_tree, "shipped")
    monkeypatch.setenv("TCDM_ROOT", str(other))
    assert tcdm_data.find() == tcdm_data.Root(other.resolve(), "TCDM_ROOT")
    assert tcdm_data.find(tcdm_tree).origin == "--tcdm-root"
    assert tcdm_data.task_file("banana_pass1.npz") == other / "trajectories" / "banana_pass1.npz"
    with pytest.raises(DataNotFoundError, match="not a TCDM tree"):
        tcdm_data.find(tmp_path / "empty")


def test_a_tcdm_root_that_differs_is_recorded(tcdm_tree, tmp_path, monkeypatch):
    """A TCDM_ROOT whose common.xml differs from the shipped copy compiles, and its manifest names
    the file; the same task from the shipped copy matches."""
    other = _linked_copy(tcdm_tree, tmp_path / "clone", "tcdm/envs/assets/common.xml")
    xml = other / "tcdm/envs/assets/common.xml"
    xml.write_text(xml.read_text().replace(' margin="0.01"', ""))
    monkeypatch.setenv("TCDM_ROOT", str(other))
    task = tcdm_tree / "trajectories" / "duck_lift.npz"
    b = compile_task(task, None, tmp_path / "out", Cache(tmp_path / "cache")).bundle
    rec = json.loads((b / "manifest.json").read_text())["provenance"]["tcdm_data"]
    assert rec["origin"] == "TCDM_ROOT" and rec["differs_from_shipped"] == ["tcdm/envs/assets/common.xml"] and not rec["matches_shipped"]
    monkeypatch.delenv("TCDM_ROOT")
    b2 = compile_task(task, None, tmp_path / "out2", Cache(tmp_path / "cache")).bundle
    rec2 = json.loads((b2 / "manifest.json").read_text())["provenance"]["tcdm_data"]
    assert rec2["origin"] == "shipped" and rec2["matches_shipped"] and rec2["differs_from_shipped"] == []


def test_a_damaged_shipped_file_is_named(tcdm_tree, tmp_path, monkeypatch):
    """A shipped file whose content no longer matches README.md's sha256 is found by the hash
    check, and a compile that reads it stops with a one-line error naming it."""
    copy = _linked_copy(tcdm_tree, tmp_path / "tcdm", "tcdm/envs/assets/objects/duck.xml", "trajectories/duck_lift.npz", tcdm_data.README)
    monkeypatch.setattr(tcdm_data, "shipped_root", lambda: copy.resolve())
    monkeypatch.delenv("TCDM_ROOT", raising=False)
    duck = copy / "tcdm/envs/assets/objects/duck.xml"
    duck.write_text(duck.read_text().replace("<mujoco", "<!-- edited -->\n<mujoco", 1))
    assert tcdm_data.damaged() == ["tcdm/envs/assets/objects/duck.xml"]
    assert sha256_file(duck) != tcdm_data.shipped_hashes()["tcdm/envs/assets/objects/duck.xml"]
    with pytest.raises(TaskFileError, match="damaged") as e:
        compile_task(copy / "trajectories" / "duck_lift.npz", None, tmp_path / "out", Cache(tmp_path / "cache"))
    assert "duck.xml" in str(e.value) and "\n" not in str(e.value)
