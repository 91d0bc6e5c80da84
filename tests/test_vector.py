"""The batched env equals N TaskEnvs (same seeds, same actions, same-step resets) to 1e-9."""

from __future__ import annotations

import numpy as np
import pytest

from task_compiler.runtime.env import TaskEnv
from task_compiler.runtime.vector import BatchedTaskEnv


@pytest.fixture
def sphere(sphere_bundle):
    return sphere_bundle


def _compare(bundle, n: int, steps: int, pregrasp: str = "initialized", seed: int = 0, **kw) -> int:
    """Steps both sides with the same random actions; returns how many episodes ended."""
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


def test_batched_equals_taskenvs_over_300_steps_with_resets(sphere):
    assert _compare(sphere, 4, 300) >= 4  # episodes ended and were reset along the way


def test_batched_motion_planned_replays_once(sphere, tmp_path):
    """motion_planned: the approach replayed once at construction gives what TaskEnv's replay at
    every reset gives (a simple descent from 5 cm above stands in for a planned approach)."""
    from task_compiler.bundle.reader import read_bundle
    from task_compiler.bundle.writer import derive_bundle

    b = read_bundle(sphere)
    pre = np.asarray(b.arrays["pregrasp_qpos"])
    start = pre.copy()
    start[b.manifest["robot"]["joints"].index("ARTz")] += 0.05
    steps = np.linspace(0, 1, 20)[:, None]
    actions = start[None] + steps * (pre - start)[None]  # the servo targets: the joints, down to the pre-grasp
    planned = derive_bundle(b, tmp_path / "v2", {"approach_start_qpos": start, "approach_actions": actions}, role="test approach")
    assert _compare(planned, 3, 120, pregrasp="motion_planned") >= 1


@pytest.mark.parametrize("stem", [pytest.param("duck_lift", marks=pytest.mark.slow), pytest.param("dhand_cup", marks=pytest.mark.slow), "dmanus_crackerbox"])  # make test-fast keeps one
def test_batched_equals_taskenvs_tcdm_profile(tcdm_tree, tmp_path, stem):
    from task_compiler.pipeline import Cache, compile_task

    root = tcdm_tree
    b = compile_task(root / "trajectories" / f"{stem}.npz", None, tmp_path / "out", Cache(tmp_path / "cache"), tcdm_root=root).bundle
    assert _compare(b, 3, 300) >= 3
    assert _compare(b, 2, 100, pregrasp="motion_planned") >= 2
