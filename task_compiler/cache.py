"""The stage cache: a stage's key (everything its output depends on) and the content-addressed store.

A stage's key is sha256 of (stage name, stage version, config, input hashes, tool versions). A
cached stage output is a folder ``<cache>/<stage>/<key>/`` written atomically and checked on every
hit (the sha256 of each file it wrote). The last key components of each (task, robot) are recorded
so ``status`` can say why a stage is stale.
"""

from __future__ import annotations

import json
import os
import shutil
import sys
import uuid
from collections.abc import Callable
from dataclasses import asdict, dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

from task_compiler.hashing import sha256_file, sha256_json

KEY_FILE = "key.json"
#: The cache root's marker (the Cache Directory Tagging Specification's file: backup tools skip the
#: folder). ``verify`` and ``clean`` touch only a folder that holds it.
MARKER = "CACHEDIR.TAG"
MARKER_TEXT = "Signature: 8a477f597d28d172789f06886806bc55\n# task-compiler stage cache (task_compiler/cache.py)\n"


def _is_digest(name: str) -> bool:
    return len(name) == 64 and all(c in "0123456789abcdef" for c in name)


def _writer_alive(tmp: Path) -> bool:
    """A ``.tmp-<name>-<pid>-<random>`` folder's writer still runs."""
    try:
        pid = int(tmp.name.split("-")[-2])
    except (ValueError, IndexError):
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


@dataclass(frozen=True)
class StageKey:
    """Everything a stage's output depends on."""

    stage: str
    version: int
    config: dict[str, Any]
    inputs: dict[str, str]
    tools: dict[str, str]

    @cached_property
    def digest(self) -> str:
        return sha256_json(asdict(self))

    def diff(self, old: dict[str, Any]) -> list[str]:
        """Human-readable reasons this key differs from an older one."""
        reasons = []
        new = json.loads(json.dumps(asdict(self), sort_keys=True, default=str))
        if old.get("version") != self.version:
            reasons.append(f"stage version {old.get('version')} -> {self.version}")
        for part in ("config", "inputs", "tools"):
            a, b = old.get(part, {}), new[part]
            for k in sorted(set(a) | set(b)):
                if a.get(k) != b.get(k):
                    av, bv = _short(a.get(k)), _short(b.get(k))
                    reasons.append(f"{part}.{k}: {av} -> {bv}")
        return reasons


def _short(v: Any) -> str:
    s = json.dumps(v, sort_keys=True, default=str) if not isinstance(v, str) else v
    return s if len(s) <= 40 else s[:16] + "..." + s[-8:]


class Cache:
    """Content-addressed stage outputs under ``root``: ``<root>/<stage>/<key digest>/``.

    Each entry's ``key.json`` records the key and the sha256 of every file the stage wrote; a hit
    verifies them, and an entry that is damaged (a file changed, truncated or missing, an
    unreadable key.json) is reported in one line ("cache entry for objects damaged: rebuilt") and
    rebuilt. Entries are written to a temporary folder and renamed into place, so a killed stage
    leaves only a ``.tmp-*`` folder, which ``clean`` removes once its writer is gone.
    """

    def __init__(self, root: Path):
        self.root = Path(root)

    def path(self, key: StageKey) -> Path:
        return self.root / key.stage / key.digest

    def has(self, key: StageKey) -> bool:
        """An intact entry for ``key``."""
        return self.check(self.path(key)) is None

    @staticmethod
    def check(entry: Path) -> str | None:
        """None for an intact entry, else what is wrong with it."""
        kf = entry / KEY_FILE
        if not kf.is_file():
            return "no key.json"
        try:
            rec = json.loads(kf.read_text())
        except (OSError, ValueError, UnicodeDecodeError):
            return "key.json unreadable"
        files = rec.get("files") if isinstance(rec, dict) else None
        if not isinstance(files, dict):
            return "written by an older task-compiler (no file hashes)"
        on_disk = {p.relative_to(entry).as_posix() for p in entry.rglob("*") if p.is_file() and p.name != KEY_FILE}
        if set(files) != on_disk:
            extra = sorted(on_disk ^ set(files))
            return f"files {'missing' if set(files) - on_disk else 'added'}: {extra[0]}"
        for rel, digest in files.items():
            if sha256_file(entry / rel) != digest:
                return f"{rel} changed"
        return None

    def run(self, key: StageKey, fn: Callable[[Path], None]) -> tuple[Path, bool]:
        """Return (output folder, hit). On a miss, ``fn(tmp)`` fills a temporary folder renamed into place."""
        final = self.path(key)
        if final.exists():
            why = self.check(final)
            if why is None:
                return final, True
            print(f"warning: cache entry for {key.stage} damaged ({why}): rebuilt", file=sys.stderr)
            self._discard(final)
        final.parent.mkdir(parents=True, exist_ok=True)
        self._mark()
        for left in final.parent.glob(f".tmp-{final.name}-*"):  # a killed writer's folder for this entry
            if not _writer_alive(left):
                shutil.rmtree(left, ignore_errors=True)
        tmp = final.parent / f".tmp-{final.name}-{os.getpid()}-{uuid.uuid4().hex[:6]}"
        tmp.mkdir()
        try:
            fn(tmp)
            files = {p.relative_to(tmp).as_posix(): sha256_file(p) for p in sorted(tmp.rglob("*")) if p.is_file()}
            (tmp / KEY_FILE).write_text(json.dumps({**asdict(key), "files": files}, indent=2, sort_keys=True, default=str))
            try:
                os.rename(tmp, final)
            except OSError:
                if self.check(final) is not None:
                    raise
                shutil.rmtree(tmp)  # a concurrent run finished the same stage first: keep its output
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
        return final, False

    @staticmethod
    def _discard(entry: Path) -> None:
        """Move a damaged entry aside (atomic, so a concurrent reader never sees half of it), then delete it."""
        aside = entry.parent / f".tmp-damaged-{entry.name}-{os.getpid()}-{uuid.uuid4().hex[:6]}"
        try:
            os.rename(entry, aside)
        except OSError:
            return
        shutil.rmtree(aside, ignore_errors=True)

    def _mark(self) -> None:
        marker = self.root / MARKER
        if not marker.is_file():
            tmp = self.root / f".{MARKER}.{os.getpid()}.tmp"
            tmp.write_text(MARKER_TEXT)
            os.replace(tmp, marker)

    def is_cache(self) -> bool:
        """The folder holds this tool's marker (written with its first entry)."""
        try:
            return (self.root / MARKER).read_text().startswith(MARKER_TEXT.splitlines()[0])
        except (OSError, UnicodeDecodeError):
            return False

    def _require_cache(self) -> None:
        if not self.is_cache():
            from task_compiler.errors import TaskCompilerError

            raise TaskCompilerError(
                f"not a task-compiler cache (no {MARKER} at its root): nothing was touched",
                where=self.root,
                fix="pass the cache folder (default ~/.cache/task-compiler, or TASK_COMPILER_CACHE); a cache gets its marker with its first entry",
            )

    def verify(self) -> tuple[list[tuple[Path, str]], list[Path]]:
        """(damaged entries with what is wrong, temporary folders whose writer is gone). Only what
        is provably the cache's: under a marked root, ``<stage>/<sha256 digest>`` folders holding a
        key.json, and ``<stage>/.tmp-<digest>-<pid>-<random>`` folders. Anything else is left alone."""
        damaged, stale = [], []
        if not self.root.is_dir():
            return damaged, stale
        self._require_cache()
        for stage in sorted(p for p in self.root.iterdir() if p.is_dir() and not p.name.startswith(".") and p.name != "runs"):
            for entry in sorted(stage.iterdir()):
                parts = entry.name.split("-")
                if entry.name.startswith(".tmp-") and entry.is_dir():
                    digest = parts[2] if parts[1:2] == ["damaged"] and len(parts) > 2 else (parts[1] if len(parts) > 1 else "")
                    if _is_digest(digest) and not _writer_alive(entry):
                        stale.append(entry)
                elif entry.is_dir() and _is_digest(entry.name) and (entry / KEY_FILE).is_file():
                    why = self.check(entry)
                    if why is not None:
                        damaged.append((entry, why))
        return damaged, stale

    def clean(self) -> tuple[int, int]:
        """Remove damaged entries and stale temporary folders (``verify``'s); returns their counts."""
        damaged, stale = self.verify()
        for entry, _ in damaged:
            self._discard(entry)
        for d in stale:
            shutil.rmtree(d, ignore_errors=True)
        return len(damaged), len(stale)

    def _run_record(self, task: str, robot: str) -> Path:
        return self.root / "runs" / f"{task}__{robot}.json"

    def record_run(self, task: str, robot: str, keys: dict[str, StageKey]) -> None:
        p = self._run_record(task, robot)
        p.parent.mkdir(parents=True, exist_ok=True)
        tmp = p.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(json.dumps({k: asdict(v) for k, v in keys.items()}, indent=2, sort_keys=True, default=str))
        os.replace(tmp, p)

    def last_run(self, task: str, robot: str) -> dict[str, Any] | None:
        p = self._run_record(task, robot)
        return json.loads(p.read_text()) if p.is_file() else None
