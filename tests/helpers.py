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


def compiled_sphere(tmp_root: Path, cache_root: Path, wrist_arm: str | None = None, wrist_servo: str | None = None) -> Path:
    """Compile the short sphere task (``wrist_arm``, ``wrist_servo``: compile --wrist-arm,
    --wrist-servo); returns the bundle folder."""
    from task_compiler.pipeline import Cache, compile_task

    tmp_root.mkdir(parents=True, exist_ok=True)
    return compile_task(sphere_task_with_pregrasp(tmp_root), None, tmp_root / "out", Cache(cache_root), wrist_arm=wrist_arm, wrist_servo=wrist_servo).bundle


def rewrite_manifest(bundle: Path, manifest: dict) -> None:
    """A deliberate edit of a bundle's manifest: the JSON and its sha256 (manifest.sha256) both
    rewritten, as a tool editing bundles would (the reader's value checks still apply)."""
    import json

    from task_compiler.hashing import sha256_file

    (bundle / "manifest.json").write_text(json.dumps(manifest))
    (bundle / "manifest.sha256").write_text(f"{sha256_file(bundle / 'manifest.json')}  manifest.json\n")


def compare_batched(bundle, n: int, steps: int, pregrasp: str = "initialized", seed: int = 0, **kw) -> int:
    """``BatchedTaskEnv(bundle, n)`` against n TaskEnvs (seeds seed..seed+n-1), stepped with the same
    random actions, compared to 1e-9 at every step; returns how many episodes ended."""
    import numpy as np

    from task_compiler.runtime.env import TaskEnv
    from task_compiler.runtime.vector import BatchedTaskEnv

    vec = BatchedTaskEnv(bundle, n, pregrasp=pregrasp, nthread=2, **kw)
    refs = [TaskEnv(bundle, pregrasp=pregrasp, **kw) for _ in range(n)]
    obs, _ = vec.reset(seed=seed)
    ref_obs = np.stack([e.reset(seed=seed + i)[0] for i, e in enumerate(refs)])
    np.testing.assert_allclose(obs, ref_obs, atol=1e-9, rtol=0)
    rng = np.random.default_rng(seed)
    ends = 0
    for t in range(steps):
        a = rng.uniform(-1, 1, (n,) + refs[0].action_space.shape).astype(np.float32)
        obs, rew, term, trunc, info = vec.step(a)
        for i, e in enumerate(refs):
            o, r, te, tr, inf = e.step(a[i])
            assert (te, tr) == (bool(term[i]), bool(trunc[i])), (t, i)
            assert abs(r - rew[i]) <= 1e-9, (t, i, r, rew[i])
            if te or tr:
                ends += 1
                np.testing.assert_allclose(info["final_obs"][i], o, atol=1e-9, rtol=0)
                fi = info["final_info"][i]
                assert abs(fi["obj_err"] - inf["obj_err"]) <= 1e-9 and abs(fi["obj_success"] - inf["obj_success"]) <= 1e-9
                o, _ = e.reset()
            else:
                assert abs(info["obj_err"][i] - inf["obj_err"]) <= 1e-9 and abs(info["obj_success"][i] - inf["obj_success"]) <= 1e-9
            np.testing.assert_allclose(obs[i], o, atol=1e-9, rtol=0, err_msg=f"step {t}, env {i}")
    vec.close()
    return ends
