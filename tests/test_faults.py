"""Faults a sceptical user tries: damaged caches, killed writers. Nothing is lost, nothing wrong is trusted."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from task_compiler.cli import main
from tests.conftest import RAW_DATA

TASK = str(RAW_DATA / "tasks" / "sphere-pass.toml")


def _compile(out, cache) -> int:
    return main(["compile", TASK, "--out", str(out), "--cache", str(cache)])


def _damage(path, how: str) -> None:
    data = path.read_bytes()
    if how == "truncate":
        path.write_bytes(data[: len(data) // 2])
    elif how == "garbage":
        path.write_bytes(b"\x00not what was written\xff" + data[32:])
    elif how == "remove":
        path.unlink()


@pytest.mark.parametrize(
    "stage, pattern, how",
    [
        ("source", "demo.npz", "truncate"),
        ("source", "demo.json", "garbage"),
        ("objects", "*.stl", "truncate"),  # a hull
        ("objects", "*.json", "garbage"),
        ("objects", "*.stl", "remove"),
        ("source", "key.json", "garbage"),
    ],
)
def test_a_damaged_cache_entry_is_reported_and_rebuilt(tmp_path, capsys, stage, pattern, how):
    out, cache = tmp_path / "out", tmp_path / "cache"
    assert _compile(out, cache) == 0
    entry = next((cache / stage).iterdir())
    victim = sorted(p for p in entry.rglob(pattern) if p.name != "key.json" or pattern == "key.json")[0]
    _damage(victim, how)
    capsys.readouterr()
    assert main(["status", TASK, "--out", str(out), "--cache", str(cache)]) == 0
    assert f"{stage:8s} stale: cache entry damaged" in capsys.readouterr().out
    assert main(["cache", "verify", "--cache", str(cache)]) == 0
    assert "damaged" in capsys.readouterr().out
    # a fresh output folder: the stage must really run again (not trust the damaged files)
    assert _compile(tmp_path / "out2", cache) == 0
    err = capsys.readouterr().err
    assert f"cache entry for {stage} damaged" in err and "rebuilt" in err
    assert main(["cache", "verify", "--cache", str(cache)]) == 0
    assert "every entry intact" in capsys.readouterr().out


def test_cache_clean_removes_what_a_killed_writer_left(tmp_path, capsys):
    out, cache = tmp_path / "out", tmp_path / "cache"
    assert _compile(out, cache) == 0
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True).stdout.strip()
    left = cache / "objects" / f".tmp-{'a' * 64}-{dead}-ffffff"
    left.mkdir()
    (left / "half.stl").write_bytes(b"solid")
    mine = cache / "objects" / f".tmp-{'b' * 64}-{os.getpid()}-eeeeee"  # a live writer's: kept
    mine.mkdir()
    capsys.readouterr()
    assert main(["cache", "verify", "--cache", str(cache)]) == 0
    assert "stale" in capsys.readouterr().out
    assert main(["cache", "clean", "--cache", str(cache)]) == 0
    assert "removed 0 damaged entries and 1 stale temporary folders" in capsys.readouterr().out
    assert not left.exists() and mine.exists()


def test_cache_clean_touches_only_what_is_provably_the_caches(tmp_path, capsys):
    """A folder without the cache's marker is refused whole (one line, nothing removed); inside a
    marked cache, folders that are not entries (no key.json, not named by a digest) are left alone."""
    home = tmp_path / "home"
    for rel in ("projects/thesis/paper.tex", "projects/robot-code/main.py", "Documents/taxes/2026.pdf"):
        (home / rel).parent.mkdir(parents=True, exist_ok=True)
        (home / rel).write_text("mine")
    capsys.readouterr()
    for action in ("verify", "clean"):
        assert main(["cache", action, "--cache", str(home)]) == 2
        err = capsys.readouterr().err.strip()
        assert "not a task-compiler cache" in err and "CACHEDIR.TAG" in err and "\n" not in err
    assert sorted(p.relative_to(home).as_posix() for p in home.rglob("*") if p.is_file()) == ["Documents/taxes/2026.pdf", "projects/robot-code/main.py", "projects/thesis/paper.tex"]
    out, cache = tmp_path / "out", tmp_path / "cache"
    assert _compile(out, cache) == 0
    assert (cache / "CACHEDIR.TAG").read_text().startswith("Signature: 8a477f597d28d172789f06886806bc55")
    stray = cache / "objects" / "notes"
    stray.mkdir()
    (stray / "todo.txt").write_text("mine")
    assert main(["cache", "clean", "--cache", str(cache)]) == 0
    assert "removed 0 damaged entries and 0 stale" in capsys.readouterr().out and (stray / "todo.txt").is_file()


def test_misleading_messages_now_say_what_is_wrong(tmp_path):
    """Each of these used to blame the wrong thing (a missing module, 0 open edges, degenerate faces)."""
    import numpy as np
    import trimesh

    from task_compiler.errors import MeshError
    from task_compiler.objects.mesh import load_mesh, repair_mesh

    garbage = tmp_path / "garbage.stl"
    garbage.write_bytes(b"\x13\x37 this is not a mesh " * 50)
    with pytest.raises(MeshError, match="not an STL file"):
        load_mesh(garbage)
    ball = tmp_path / "ball.stl"
    trimesh.creation.icosphere(radius=0.03).export(ball)
    with pytest.raises(MeshError, match=r"e-11 m across.*set \[object\] scale"):
        load_mesh(ball, scale=1e-9)
    # a sphere with a cap cut away (too big a hole to fill): the count of open edges is not 0
    s = trimesh.creation.icosphere(subdivisions=3, radius=0.03)
    keep = s.triangles_center[:, 2] < 0.02
    holed = trimesh.Trimesh(s.vertices, s.faces[keep], process=False)
    with pytest.raises(MeshError, match=r"not watertight after repair \(([1-9][0-9]*) open edges, 0 edges shared"):
        repair_mesh(holed)
    # two boxes glued along one edge: non-manifold, no open edge
    a = trimesh.creation.box((0.02, 0.02, 0.02))
    b = a.copy()
    b.apply_translation((0.02, 0.02, 0.0))
    glued = trimesh.Trimesh(np.vstack([a.vertices, b.vertices]), np.vstack([a.faces, b.faces + len(a.vertices)]))
    try:
        repair_mesh(glued)
    except MeshError as e:
        assert "edges shared by more than two faces" in str(e) and "(0 open edges, 0 edges" not in str(e), str(e)


def test_a_pickle_in_a_tcdm_array_names_its_member(tmp_path):
    import pickle

    from task_compiler.sources.safe_pickle import load_npz

    class Evil:
        def __reduce__(self):
            return (print, ("pwned",))

    f = tmp_path / "x_lift.npz"
    import numpy as np

    np.savez(f, object_translation=np.array([Evil()], dtype=object), s_0=np.array({"initialized": {}}, dtype=object))
    with pytest.raises(pickle.UnpicklingError, match="member 'object_translation'"):
        load_npz(f)


def test_binary_latest_and_a_failed_validation_leave_nothing_misleading(tmp_path, capsys):
    from task_compiler.bundle.reader import resolve_bundle
    from tests.helpers import sphere_task_text

    out, cache = tmp_path / "out", tmp_path / "cache"
    assert _compile(out, cache) == 0
    home = out / "sphere-pass" / "adroit"
    (home / "LATEST").write_bytes(b"\xff\xfe\x00binary")
    assert resolve_bundle(home).name == "v1"  # the highest version, not a UnicodeDecodeError
    # a task that fails the gate (no pre-grasp near the ball): no empty task/robot folders are left
    bad = tmp_path / "nopre.toml"
    bad.write_text(sphere_task_text("no-pregrasp", ""))
    assert main(["compile", str(bad), "--out", str(out), "--cache", str(cache)]) == 2
    assert not (out / "no-pregrasp").exists()


def test_mesh_files_that_are_damaged_empty_or_too_large_say_so(tmp_path):
    """A NaN vertex is named as damage (not a scale problem); a valid 0-triangle STL as empty (not
    "not an STL"); a mesh past MuJoCo's 200k faces is refused before any decomposition, naming the
    fix."""
    import numpy as np
    import trimesh

    from task_compiler.errors import MeshError
    from task_compiler.objects.mesh import MAX_FACES, load_mesh

    box = trimesh.creation.box(extents=[0.05, 0.05, 0.05])
    v = box.vertices.copy()
    v[3, 1] = np.nan
    trimesh.Trimesh(v, box.faces, process=False).export(tmp_path / "nan.stl")
    with pytest.raises(MeshError, match=r"vertex \d+ is not a finite number") as e:
        load_mesh(tmp_path / "nan.stl")
    assert "scale" not in str(e.value)
    (tmp_path / "empty.stl").write_bytes(b"\0" * 80 + (0).to_bytes(4, "little"))
    with pytest.raises(MeshError, match="holds no triangles"):
        load_mesh(tmp_path / "empty.stl")
    big = trimesh.creation.icosphere(subdivisions=7, radius=0.04)
    assert len(big.faces) > MAX_FACES
    big.export(tmp_path / "big.stl")
    with pytest.raises(MeshError, match=r"327680 faces, more than the 200000 MuJoCo takes.*simplify") as e:
        load_mesh(tmp_path / "big.stl")
    assert "\n" not in str(e.value)
