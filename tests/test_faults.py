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


@pytest.mark.parametrize("stage, pattern, how", [
    ("source", "demo.npz", "truncate"),
    ("source", "demo.json", "garbage"),
    ("objects", "*.stl", "truncate"),  # a hull
    ("objects", "*.json", "garbage"),
    ("objects", "*.stl", "remove"),
    ("source", "key.json", "garbage"),
])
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
    left = cache / "objects" / f".tmp-abc123-{dead}-ffffff"
    left.mkdir()
    (left / "half.stl").write_bytes(b"solid")
    mine = cache / "objects" / f".tmp-abc124-{os.getpid()}-eeeeee"  # a live writer's: kept
    mine.mkdir()
    capsys.readouterr()
    assert main(["cache", "verify", "--cache", str(cache)]) == 0
    assert "stale" in capsys.readouterr().out
    assert main(["cache", "clean", "--cache", str(cache)]) == 0
    assert "removed 0 damaged entries and 1 stale temporary folders" in capsys.readouterr().out
    assert not left.exists() and mine.exists()
