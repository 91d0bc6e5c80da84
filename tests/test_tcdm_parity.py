"""TCDM profile: a TCDM task file compiled here is TCDM's task, step for step against TCDM's own env.

With ../shared (TCDM's code and assets) and dm_control (the ``parity`` extra), 3 tasks x 3 robots
run side by side with the original env (bench/bench_tcdm_parity.py, which prints all 49). Without
dm_control, the bundle's physics is checked against the values read from TCDM's XML.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parent.parent

pytestmark = pytest.mark.reference

TASKS = ("banana_pass1", "duck_lift", "flashlight_lift", "dhand_cup", "dhand_alarmclock", "dhand_waterbottle", "dmanus_crackerbox", "dmanus_coffeecan", "hammer_strike")


@pytest.fixture(scope="module")
def tcdm_root(reference_data) -> Path:
    root = reference_data / "tcdm"
    if not (root / "tcdm" / "envs" / "suite").is_dir():
        pytest.skip("../shared has no TCDM code")
    return root


def _compile(root: Path, stem: str, tmp: Path, **kw):
    from task_compiler.pipeline import Cache, compile_task

    return compile_task(root / "trajectories" / f"{stem}.npz", None, tmp / "out", Cache(tmp / "cache"), tcdm_root=root, **kw)


@pytest.mark.parametrize("stem", [s if s == "dmanus_crackerbox" else pytest.param(s, marks=pytest.mark.slow) for s in TASKS])  # make test-fast keeps one
def test_side_by_side_with_the_original_env(tcdm_root, tmp_path, stem):
    import tcdm_reference

    why = tcdm_reference.why_unavailable()
    if why:
        pytest.skip(why)
    import bench_tcdm_parity as bp

    row = bp.parity(stem, tmp_path / "out", tmp_path / "cache", seeds=1, min_states=300)
    assert row["states"][2] >= 300
    assert bp.verdict(row) == []


def test_profile_bundle_holds_tcdms_physics(tcdm_root, tmp_path):
    """Our side alone: the bundle's model against TCDM's XML numbers, the file's s_0 and length."""
    from task_compiler.bundle.reader import read_bundle
    from task_compiler.runtime.env import TaskEnv
    from task_compiler.sources.tcdm import load_tcdm_task

    res = _compile(tcdm_root, "dhand_cup", tmp_path)
    b = read_bundle(res.bundle)
    m = b.manifest
    assert m["fidelity"] == "tcdm" and m["episode"] == {"length": 70, "data_substeps": 1, "end": "terminate"}
    assert m["control"]["gravity_compensation"] == {"kind": "qfrc_bias", "dofs": 24} and m["control"]["stepping"] == "dm_control"
    env = TaskEnv(b)
    model = env.model
    assert (model.opt.timestep, model.opt.iterations, model.opt.noslip_iterations) == (0.004, 20, 20)
    # D'Hand's wrist servos (class WR: kp 1600) and TCDM's ARTz range, from actuators.xml
    for name, kp, rng in (("dhand/WR_ADB", 1600, (-0.436, 0.436)), ("dhand/A_ARTz", 175, (-0.3, 0.5))):
        a = model.actuator(name)
        assert a.gainprm[0] == kp and tuple(a.ctrlrange) == rng
    j = model.joint("cup/OBJRx")
    assert (j.armature[0], j.frictionloss[0], j.margin[0]) == (0.001, 0.001, 0.01)
    assert model.geom("table_contact").margin[0] == 0.0005 and tuple(model.geom("table_contact").friction) == (1, 0.5, 0.01)
    t = load_tcdm_task(tcdm_root / "trajectories" / "dhand_cup.npz")
    env.reset(seed=0)
    assert np.array_equal(env.data.qpos, t.initialized_qpos) and np.array_equal(env.data.qvel, t.initialized_qvel)
    assert np.array_equal(b.arrays["object_com"], t.object_pos) and np.array_equal(b.arrays["object_quat"], t.object_quat)
    steps, done = 0, False
    while not done:
        _, _, term, trunc, _ = env.step(env.zero_action())
        steps += 1
        done = term or trunc
    assert steps <= 69 and (term and not trunc)  # TCDM ends the episode (discount 0), it does not truncate
    assert isinstance(env.observation_space.sample(), np.ndarray) and env.observation_space.shape == (271,)


def test_profile_needs_its_own_robot(tcdm_root, tmp_path):
    from task_compiler.errors import TaskFileError
    from task_compiler.pipeline import Cache, compile_task

    with pytest.raises(TaskFileError, match="--fidelity compiler"):
        compile_task(tcdm_root / "trajectories" / "dhand_cup.npz", "dmanus", tmp_path / "out", Cache(tmp_path / "c"), tcdm_root=tcdm_root, fidelity="tcdm")


def test_physics_error_ends_the_episode(tcdm_root, tmp_path):
    """A model made unstable on purpose: the env reports the warning and never returns the reset state."""
    from task_compiler.runtime.env import TaskEnv

    res = _compile(tcdm_root, "duck_lift", tmp_path)
    env = TaskEnv(res.bundle)
    env.model.actuator_gainprm[:, 0] *= 1e6  # servos far too stiff for a 4 ms step
    env.model.actuator_biasprm[:, 1] *= 1e6
    obs, _ = env.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(200):
        last = obs
        obs, r, term, trunc, info = env.step(rng.uniform(-1, 1, env.action_space.shape).astype(np.float32))
        if term:
            break
    assert term and "physics_error" in info, "the unstable model ran 200 steps without a MuJoCo warning"
    assert np.array_equal(obs, last) and r == 0.0 and env.physics_errors == 1
    from task_compiler.bundle.validate import PHYSICS_WARNINGS

    assert set(info["physics_error"].split(", ")) <= set(PHYSICS_WARNINGS)


def test_gate_stress_check_names_the_warning(tcdm_root, tmp_path):
    """The gate's short stress run: clean on the TCDM bundle, a failure naming the body and dof on a
    copy made unstable on purpose."""
    from task_compiler.bundle.reader import load_model, read_bundle
    from task_compiler.bundle.validate import Report, stress_check

    b = read_bundle(_compile(tcdm_root, "duck_lift", tmp_path).bundle)
    model, _ = load_model(b.path, b.manifest)
    rep = Report()
    stress_check(rep, model, b.manifest)
    assert rep.ok and rep.checks[0].value == "none"
    model.actuator_gainprm[:, 0] *= 1e6
    model.actuator_biasprm[:, 1] *= 1e6
    rep = Report()
    stress_check(rep, model, b.manifest)
    assert not rep.ok and "mjWARN_" in rep.checks[0].value and ("body '" in rep.checks[0].value or "info" in rep.checks[0].value)


def test_a_policy_scores_the_same_in_the_original_env(tcdm_root, tmp_path):
    """bench_tcdm_learning's adapter: one deterministic episode of a policy (here a fixed
    open-loop sway about the hold action) in TaskEnv and in TCDM's env, from the motion_planned start."""
    import tcdm_reference

    why = tcdm_reference.why_unavailable()
    if why:
        pytest.skip(why)
    import bench_tcdm_learning as bl

    from task_compiler.runtime.env import TaskEnv

    ours_env = TaskEnv(_compile(tcdm_root, "duck_lift", tmp_path).bundle, pregrasp="motion_planned")
    theirs_env = bl.OriginalEnv("duck_lift")
    ours_env.reset(seed=0)
    hold = ours_env.zero_action().astype(np.float32)

    class Sway:  # the predict() of a policy: the same actions in both envs, step by step
        def __init__(self):
            self.t = 0

        def predict(self, obs, deterministic=True):
            self.t += 1
            return np.clip(hold + 0.3 * np.sin(0.4 * self.t + np.arange(hold.size)), -1, 1).astype(np.float32), None

    ours, o_obs = bl._episode(ours_env, Sway())
    theirs, t_obs = bl._episode(theirs_env, Sway())
    assert ours["length"] == theirs["length"] > 1
    for k in ("success", "err", "return"):
        assert abs(ours[k] - theirs[k]) <= 1e-6, (k, ours[k], theirs[k])
    assert np.abs(o_obs - t_obs).max() <= 1e-6


@pytest.mark.slow
def test_sim2real_draws_are_tcdms(tcdm_root, tmp_path):
    """dmanus_sim2real: with one seed, our resets draw TCDM's boxes, reset for reset (1000 of
    them), and the episodes run step for step (the parity bench's verdict)."""
    import tcdm_reference

    why = tcdm_reference.why_unavailable()
    if why:
        pytest.skip(why)
    import bench_tcdm_parity as bp

    from task_compiler.runtime.env import TaskEnv

    res = _compile(tcdm_root, "dmanus_sim2real", tmp_path)
    env = TaskEnv(res.bundle)
    ref = tcdm_reference.load("dmanus_sim2real")
    ref.task._random = np.random.RandomState(3)
    g = env.task_rand.geom
    name = env.model.geom(g).name
    for i in range(1000):
        ref.reset()
        env.reset(seed=3 if i == 0 else None)
        p = ref.physics.named.model
        assert env.model.geom_size[g, 0] == p.geom_size[name][0]
        assert np.array_equal(env.model.geom_friction[g], p.geom_friction[name])
        assert env.model.geom_priority[g] == p.geom_priority[name] == 10
    row = bp.parity("dmanus_sim2real", tmp_path / "out", tmp_path / "cache", seeds=1, min_states=300)
    assert bp.verdict(row) == []
