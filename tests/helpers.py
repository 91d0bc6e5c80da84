"""Small builders used by several tests."""

from __future__ import annotations

from pathlib import Path

from task_compiler.taskspec import load_task_file

REPO = Path(__file__).resolve().parent.parent


def sphere_task_text(task_id: str, pregrasp: str, threshold: float = 0.05) -> str:
    """A short task file: an 8 cm ball lifted 10 cm, with the given [pregrasp...] block."""
    return f"""
schema = 1
[task]
id = "{task_id}"
robot = "adroit"
licence = "MIT (test fixture)"
[object]
name = "ball"
shape = "sphere"
radius = 0.04
[object.decomposition]
threshold = {threshold}
[trajectory]
[[trajectory.keyframes]]
t = 0.0
position = [0.0, 0.0, 0.04]
[[trajectory.keyframes]]
t = 0.4
position = [0.0, 0.0, 0.04]
[[trajectory.keyframes]]
t = 1.0
position = [0.0, 0.0, 0.14]
{pregrasp}
"""


def sphere_task_with_pregrasp(tmp: Path, threshold: float = 0.05, task_id: str = "test-sphere") -> Path:
    """The embedded sphere-pass task's object and pre-grasp with a shorter trajectory."""
    src = load_task_file(REPO / "raw_data" / "tasks" / "sphere-pass.toml")
    joints = "\n".join(f"{k} = {v}" for k, v in src.pregrasp["joints"].items())
    p = tmp / f"{task_id}.toml"
    p.write_text(sphere_task_text(task_id, "[pregrasp.joints]\n" + joints, threshold))
    return p


def compiled_sphere(tmp_root: Path, cache_root: Path) -> Path:
    """Compile the short sphere task; returns the bundle folder."""
    from task_compiler.pipeline import Cache, compile_task

    tmp_root.mkdir(parents=True, exist_ok=True)
    return compile_task(sphere_task_with_pregrasp(tmp_root), None, tmp_root / "out", Cache(cache_root)).bundle


def rewrite_manifest(bundle: Path, manifest: dict) -> None:
    """A deliberate edit of a bundle's manifest: the JSON and its sha256 (manifest.sha256) both
    rewritten, as a tool editing bundles would (the reader's value checks still apply)."""
    import json

    from task_compiler.hashing import sha256_file

    (bundle / "manifest.json").write_text(json.dumps(manifest))
    (bundle / "manifest.sha256").write_text(f"{sha256_file(bundle / 'manifest.json')}  manifest.json\n")
