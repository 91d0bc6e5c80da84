"""Runtime env: spaces, TCDM reward/termination/success by hand, determinism, modes, baselines, errors."""

from __future__ import annotations

import json
import math
import os
import warnings

import gymnasium as gym
import numpy as np
import pytest

from task_compiler.bundle.reader import read_bundle
from task_compiler.bundle.writer import derive_bundle
from task_compiler.errors import BundleError, HashMismatchError, SchemaVersionError
from task_compiler.pipeline import Cache, compile_task
from task_compiler.runtime import make_env, register_bundle
from task_compiler.runtime.env import BaselineParams, Randomization, TaskEnv
from task_compiler.runtime.reward import ErrorTracker, rotation_distance
from task_compiler.taskspec import embedded_tasks
from tests.conftest import RAW_DATA


@pytest.fixture(scope="module")
def embedded_bundles(tmp_path_factory, shared_cache):
    out = tmp_path_factory.mktemp("emb")
    return [compile_task(t, None, out, Cache(shared_cache)).bundle for t in embedded_tasks(RAW_DATA)]


def test_check_env_passes_without_warnings_on_every_embedded_bundle(embedded_bundles):
    from gymnasium.utils.env_checker import check_env

    for b in embedded_bundles:
        env = TaskEnv(b)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            check_env(env, skip_render_check=True)
        assert [str(w.message) for w in caught] == [], b


def test_spaces_and_layout(sphere_bundle):
    env = make_env(sphere_bundle)
    assert env.action_space.shape == (30,) and env.action_space.dtype == np.float32
    assert env.action_space.low.min() == -1 and env.action_space.high.max() == 1
    sizes = {k: s.stop - s.start for k, s in env.obs_layout.items()}
    assert sizes == {"robot_qpos": 30, "robot_qvel": 30, "keypoints": 63, "object_pos": 3, "object_quat": 4, "object_vel": 6, "goal": 21, "time": 8}
    obs, info = env.reset(seed=0)
    assert obs.dtype == np.float32 and obs.shape == env.observation_space.shape
    L = env.obs_layout
    b = read_bundle(sphere_bundle)
    assert np.allclose(obs[L["robot_qpos"]], b.arrays["pregrasp_qpos"], atol=1e-6)  # initialized mode
    assert np.allclose(obs[L["object_pos"]], b.arrays["object_pos"][0], atol=1e-6)
    assert np.allclose(obs[L["time"]], [0, 0, 0, 0, 1, 1, 1, 1])
    assert np.allclose(obs[L["goal"]][:4], b.arrays["object_quat"][1]) and np.allclose(obs[L["goal"]][4:7], b.arrays["object_pos"][1])
    assert np.allclose(obs[L["goal"]][18:21], b.arrays["object_pos"][10], atol=1e-6)
    tip = env.model.site("S_thtip").id
    assert np.allclose(obs[L["keypoints"]][12:15], env.data.site_xpos[tip], atol=1e-6)  # thumb tip is keypoint 4


def _place(env, t, pos, quat=(1, 0, 0, 0)):
    import mujoco

    env.t = t
    env.data.qpos[env.obj_qpos_idx] = np.concatenate([pos, quat])
    mujoco.mj_forward(env.model, env.data)
    return env.evaluate_state()


def test_reward_matches_hand_computation(sphere_bundle):
    env = TaskEnv(sphere_bundle)
    env.reset(seed=0)
    ref, z0 = env.ref_pos, env.start_z
    lifted_t = int(np.argmax(ref[:, 2] >= z0 + 0.02 + 0.01))  # a frame whose target is lifted
    flat_t = 1  # target still resting
    # on target, not lifted
    r, term, info = _place(env, flat_t, ref[flat_t])
    assert r == pytest.approx(10.0) and not term and not info["lifted"]
    # on target and lifted: + 2.5
    r, term, info = _place(env, lifted_t, ref[lifted_t])
    assert r == pytest.approx(12.5) and info["lifted"]
    # target lifted, object left on the table: no bonus, and the distance costs
    table = ref[lifted_t].copy()
    table[2] = z0
    r, term, info = _place(env, lifted_t, table)
    dx = ref[lifted_t][2] - z0
    assert r == pytest.approx(10 * math.exp(-50 * dx)) and not info["lifted"]
    # 1 cm off
    r, term, info = _place(env, flat_t, ref[flat_t] + [0.01, 0, 0])
    assert r == pytest.approx(10 * math.exp(-0.5)) and info["step_obj_err"] == pytest.approx(0.01)
    # rotated 90 degrees about z
    q90 = [math.cos(math.pi / 4), 0, 0, math.sin(math.pi / 4)]
    r, term, info = _place(env, flat_t, ref[flat_t], q90)
    assert info["step_rot_err"] == pytest.approx(math.pi / 2)
    assert r == pytest.approx(10 * math.exp(-50 * 0.1 * 0.5))
    # 30 cm off: terminated; 0.249 m not yet
    r, term, info = _place(env, flat_t, ref[flat_t] + [0.30, 0, 0])
    assert term and r == pytest.approx(10 * math.exp(-15))
    _, term, _ = _place(env, flat_t, ref[flat_t] + [0.249, 0, 0])
    assert not term


def test_constants_come_from_the_manifest(sphere_bundle, tmp_path):
    b = read_bundle(sphere_bundle)
    new = derive_bundle(b, tmp_path / "v2", {}, manifest_update={"reward": {**b.manifest["reward"], "lambda1": 4.0, "alpha": 10.0}})
    env = TaskEnv(new)
    env.reset(seed=0)
    r, _, _ = _place(env, 1, env.ref_pos[1] + [0.01, 0, 0])
    assert r == pytest.approx(4.0 * math.exp(-0.1))


def test_rotation_distance_double_cover():
    q = np.array([0.9238795, 0.3826834, 0, 0])  # 45 deg about x
    assert rotation_distance(q, -q) == pytest.approx(0.0, abs=1e-6)
    assert rotation_distance(np.array([1.0, 0, 0, 0]), q) == pytest.approx(math.pi / 4, rel=1e-6)


def test_tcdm_success_metric_by_hand():
    targets = np.array([[0, 0, 0], [0, 0, 0.1], [0, 0, 0.2], [0, 0, 0.3]], dtype=float)
    tr = ErrorTracker(targets)
    tr.append(np.array([0, 0, 0.005]))  # 5 mm off: a success
    tr.append(np.array([0, 0, 0.1]))  # on target
    # episode ends here: the last value fills the remaining slots (0.1 vs 0.2 and 0.3)
    err, succ = tr.stats()
    assert succ == pytest.approx(2 / 4)
    assert err == pytest.approx(math.sqrt(0.005**2 + 0 + 0.1**2 + 0.2**2) / 4)
    assert tr.distances() == pytest.approx([0.005, 0.0, 0.1, 0.2])


def test_episode_truncates_at_the_end_of_the_reference(sphere_bundle):
    env = TaskEnv(sphere_bundle)
    env.reset(seed=0)
    n, done, dxs = 0, False, []
    while not done:
        _, _, term, trunc, info = env.step(env.zero_action())
        n += 1
        done = term or trunc
        dxs.append(info["step_obj_err"])
    assert trunc and not term and n == env.length - 1
    # an episode run to its end: TCDM's success is the share of its steps within 1 cm of the reference
    assert info["obj_success"] == pytest.approx(np.mean(np.array(dxs) <= 0.01)) and 0 < info["obj_success"] < 1
    assert info["time_frac"] == pytest.approx((env.length - 1) / env.length)


def test_reset_is_seeded_and_deterministic(sphere_bundle):
    def rollout(seed):
        env = TaskEnv(sphere_bundle, randomization=Randomization(mass_scale=(0.8, 1.2), friction=(0.5, 1.0)))
        rng = np.random.default_rng(123)
        obs, _ = env.reset(seed=seed)
        out = [obs]
        while len(out) < 100:
            obs, _, term, trunc, _ = env.step(rng.uniform(-1, 1, 30).astype(np.float32))
            out.append(obs)
            if term or trunc:
                obs, _ = env.reset()
                out.append(obs)
        return np.array(out[:100])

    a, b = rollout(7), rollout(7)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, rollout(8)), "another seed samples other models: its rollout must differ"


def test_domain_randomization_samples_in_range(sphere_bundle):
    env = TaskEnv(sphere_bundle, randomization=Randomization(width_scale=(0.8, 1.2), mass_scale=(0.5, 2.0), friction=(0.3, 0.7), width_bins=3))
    base = read_bundle(sphere_bundle).manifest["object"]["mass_properties"]["mass"]
    seen = set()
    for s in range(12):
        _, info = env.reset(seed=s)
        r = info["randomization"]
        seen.add(r["width_scale"])
        assert 0.5 <= r["mass_scale"] <= 2.0 and 0.3 <= r["friction"] <= 0.7
        mass = env.model.body_mass[env.obj_body]
        assert mass == pytest.approx(base * r["width_scale"] ** 2 * r["mass_scale"], rel=1e-6)
        assert env.model.geom_friction[env.obj_geoms[0], 0] == pytest.approx(r["friction"])
    assert seen == {0.8, 1.0, 1.2}
    assert TaskEnv(sphere_bundle).model.body_mass[env.obj_body] == pytest.approx(base)  # off by default


def test_motion_planned_mode(sphere_bundle, tmp_path):
    with pytest.raises(BundleError, match="lacks array 'approach_start_qpos' needed by motion_planned; .*pregrasp='initialized'"):
        TaskEnv(sphere_bundle, pregrasp="motion_planned")
    b = read_bundle(sphere_bundle)
    pre = np.asarray(b.arrays["pregrasp_qpos"])
    start = pre.copy()
    start[1] += 0.08  # ARTy: 8 cm higher
    start[6:] = np.clip(start[6:] * 0.3, None, None)
    env0 = TaskEnv(b)
    lo, hi = env0.model.actuator_ctrlrange.T
    actions = np.array([np.clip(start + (pre - start) * k / 40, lo, hi) for k in range(1, 41)])
    new = derive_bundle(b, tmp_path / "v2", {"approach_start_qpos": start, "approach_actions": actions}, role="test approach")
    env = TaskEnv(new, pregrasp="motion_planned")
    obs, _ = env.reset(seed=0)
    assert np.max(np.abs(obs[env.obs_layout["robot_qpos"]][:6] - pre[:6])) < 0.02


def test_baselines_need_their_arrays(sphere_bundle, tmp_path):
    with pytest.raises(BundleError, match="lacks array 'hand_qpos' needed by deepmimic"):
        TaskEnv(sphere_bundle, baseline="deepmimic")
    with pytest.raises(BundleError, match="lacks array 'contact_targets' needed by graff"):
        TaskEnv(sphere_bundle, baseline="graff")
    b = read_bundle(sphere_bundle)
    n = len(b.arrays["time"])
    env0 = TaskEnv(b)
    env0.reset(seed=0)
    tips = env0.data.site_xpos[env0.tip_sites].copy()
    new = derive_bundle(b, tmp_path / "v2", {"hand_qpos": np.tile(b.arrays["pregrasp_qpos"], (n, 1)), "contact_targets": np.tile(tips, (n, 1, 1))})
    dm = TaskEnv(new, baseline="deepmimic")
    dm.reset(seed=0)
    r, term, info = _place(dm, 1, dm.ref_pos[1])
    assert info["hand_err"] == pytest.approx(0.0, abs=1e-9) and r == pytest.approx(10.0 + 1.0)
    gr = TaskEnv(new, baseline="graff")
    gr.reset(seed=0)
    r, _, info = _place(gr, 1, gr.ref_pos[1])
    assert info["contact_err"] == pytest.approx(0.0, abs=1e-9) and r == pytest.approx(11.0)
    # DeepMimic terminates when the hand leaves its reference by more than 0.1 (mean |dq|)
    dm.data.qpos[dm.robot_qpos_idx] += 0.2
    _, term, info = _place(dm, 1, dm.ref_pos[1])
    assert term and info["hand_err"] == pytest.approx(0.2)


def test_curriculum_ramps_lambda1(sphere_bundle):
    env = TaskEnv(sphere_bundle, baseline="curriculum", n_envs=2, baseline_params=BaselineParams(ramp_steps=100))
    env.reset(seed=0)
    for _ in range(10):
        env.step(env.zero_action())
    r, _, _ = _place(env, 1, env.ref_pos[1])
    assert r == pytest.approx(10.0 * 10 * 2 / 100)


def test_bad_bundles_fail_at_construction(sphere_bundle, tmp_path):
    import shutil

    b = tmp_path / "copy"
    shutil.copytree(sphere_bundle, b)
    (b / "scene.xml").write_text((b / "scene.xml").read_text() + "<!-- -->")
    with pytest.raises(HashMismatchError, match="scene.xml"):
        TaskEnv(b)
    shutil.rmtree(b)
    shutil.copytree(sphere_bundle, b)
    (b / "meshes" / "object" / "visual.stl").unlink()
    with pytest.raises(BundleError, match="visual.stl' listed in the manifest is missing"):
        TaskEnv(b)
    shutil.rmtree(b)
    shutil.copytree(sphere_bundle, b)
    m = json.loads((b / "manifest.json").read_text())
    m["schema_version"] = 99
    (b / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(SchemaVersionError):
        TaskEnv(b)


def test_register_and_make(sphere_bundle):
    env_id = register_bundle(sphere_bundle)
    assert env_id == "TaskCompiler/test-sphere-adroit-v1"
    env = gym.make(env_id)
    obs, _ = env.reset(seed=0)
    assert obs.shape == env.observation_space.shape
    env.close()


def test_render_rgb_array(sphere_bundle):
    env = TaskEnv(sphere_bundle, render_mode="rgb_array", width=160, height=120)
    env.reset(seed=0)
    try:
        img = env.render()
    except Exception as e:  # no offscreen GL on this machine: skip only then (CI sets MUJOCO_GL, so it must render)
        if os.environ.get("MUJOCO_GL") or "gl" not in str(e).lower():
            raise
        pytest.skip(f"offscreen rendering unavailable: {e}")
    assert img.shape == (120, 160, 3) and img.std() > 5
    env.close()


def test_rotation_distance_matches_scipy_geodesic():
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(0)
    for _ in range(200):
        a, b = Rotation.random(random_state=rng), Rotation.random(random_state=rng)
        qa, qb = a.as_quat()[[3, 0, 1, 2]], b.as_quat()[[3, 0, 1, 2]]
        assert rotation_distance(qa, qb) == pytest.approx((b * a.inv()).magnitude(), abs=1e-9)


def test_out_of_turn_steps_and_non_finite_actions_say_what_to_do(sphere_bundle):
    """step() before reset() or after the episode ended, a NaN action or one of the wrong shape:
    an error naming the fix (MuJoCo would otherwise zero every control on a NaN and carry on)."""
    from task_compiler.errors import EnvStateError
    from task_compiler.runtime.vector import BatchedTaskEnv

    env = TaskEnv(sphere_bundle)
    with pytest.raises(EnvStateError, match=r"before reset\(\).*call env.reset\(\) first"):
        env.step(np.zeros(env.action_space.shape))
    env.reset(seed=0)
    bad = env.zero_action()
    bad[3] = np.nan
    with pytest.raises(EnvStateError, match=r"action\[3\] is nan.*NaN or Inf"):
        env.step(bad)
    with pytest.raises(EnvStateError, match="shape"):
        env.step(np.zeros(3))
    done = False
    while not done:
        _, _, term, trunc, _ = env.step(env.zero_action())
        done = term or trunc
    with pytest.raises(EnvStateError, match=r"after the episode ended.*reset\(\)"):
        env.step(env.zero_action())
    env.reset(seed=1)
    env.step(env.zero_action())  # a new episode steps again
    venv = BatchedTaskEnv(sphere_bundle, 2)
    with pytest.raises(EnvStateError, match="before reset"):
        venv.step(np.zeros((2, venv.single_action_space.shape[0])))
    venv.reset(seed=0)
    a = np.zeros((2, venv.single_action_space.shape[0]))
    a[1, 5] = np.inf
    with pytest.raises(EnvStateError, match=r"actions\[1, 5\] is inf"):
        venv.step(a)
    venv.close()
