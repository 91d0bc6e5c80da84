"""The wrist's force and torque limits (robots/wrist.py): derived from the arm, applied to the
compiled scene, recorded in the manifest, chosen by the task file."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import mujoco
import numpy as np
import pytest

from task_compiler.errors import TaskFileError
from task_compiler.robots import get_robot
from task_compiler.robots.wrist import WRIST_ARMS, WRIST_SERVOS, limit_wrist, stiffen_wrist, wrist_limits
from task_compiler.taskspec import load_task_file
from tests.helpers import sphere_task_text


def _flange_jacobian(arm: str):
    """The arm's spec, its flange's 6 x n Jacobian (translation, rotation) at the ready posture
    from its URDF, and the joints' gravity torques there."""
    from task_compiler.playback.arms import arm_mjspec, arm_spec

    a = arm_spec(arm)
    m = arm_mjspec(arm).compile()
    d = mujoco.MjData(m)
    for j, v in zip(a.joints, a.ready):
        d.qpos[m.joint(j).qposadr[0]] = v
    mujoco.mj_forward(m, d)
    jp, jr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
    mujoco.mj_jacBody(m, d, jp, jr, m.body(a.flange).id)
    dofs = [m.joint(j).dofadr[0] for j in a.joints]
    return a, np.vstack([jp[:, dofs], jr[:, dofs]]), d.qfrc_bias[dofs]


@pytest.mark.parametrize("arm", sorted(WRIST_ARMS))
def test_the_limits_are_the_arms_flange_wrench_at_its_ready_posture(arm):
    """Recomputed from the arm's URDF: for a wrench along one world axis tau = J^T w, so the largest
    is min_j (effort_j - |gravity_j|) / |(J^T e)_j|; the smallest over the axes, to 0.1."""
    a, jac, bias = _flange_jacobian(arm)
    free = np.array(a.effort) - np.abs(bias)
    best = []
    for row in np.abs(jac):
        moved = row > 1e-9
        best.append(np.min(free[moved] / row[moved]))
    lim = WRIST_ARMS[arm]
    assert lim.force == pytest.approx(min(best[:3]), abs=0.051)
    assert lim.torque == pytest.approx(min(best[3:]), abs=0.051)
    # the flange's speed over every direction: min_j qd_max_j / |row j of J^+| (translation, rotation)
    pinv = np.linalg.pinv(jac)
    qd = np.array(a.velocity)
    assert lim.speed == pytest.approx(np.min(qd / np.linalg.norm(pinv[:, :3], axis=1)), abs=0.00051)
    assert lim.turn == pytest.approx(np.min(qd / np.linalg.norm(pinv[:, 3:], axis=1)), abs=0.00051)
    for e in np.eye(3):  # no single axis is slower than the bound over every direction
        assert np.all(np.abs(pinv[:, :3] @ e) * lim.speed <= qd * 1.001)


def test_the_default_wrist_is_tcdms_unlimited_one(sphere_bundle):
    """The compiler profile's wrist is TCDM's by default (the wrist PGDM trained on): no servo
    force limit, no target rate limit, and the manifest records none."""
    from task_compiler.robots.wrist import DEFAULT_WRIST_ARM
    from task_compiler.runtime.env import TaskEnv

    manifest = json.loads((sphere_bundle / "manifest.json").read_text())
    assert DEFAULT_WRIST_ARM == "none" and manifest["robot"]["wrist_limits"] is None
    env = TaskEnv(sphere_bundle)
    assert not env.model.actuator_forcelimited.any() and not env.wrist_rate


@pytest.fixture(scope="module")
def arm_sphere(tmp_path_factory, shared_cache) -> Path:
    """The sphere task compiled with the wrist as a UR5's (``compile --wrist-arm ur5``; the Panda
    cannot hold Adroit's hand and forearm: ``test_an_arm_that_cannot_hold_the_hand_is_refused``)."""
    from tests.helpers import compiled_sphere

    return compiled_sphere(tmp_path_factory.mktemp("ur5"), shared_cache, wrist_arm="ur5")


def test_the_compiled_wrist_saturates_at_the_limits_and_the_manifest_says_so(arm_sphere, capsys):
    bundle = arm_sphere
    m = mujoco.MjModel.from_xml_path(str(bundle / "scene.xml"))
    manifest = json.loads((bundle / "manifest.json").read_text())
    lim = manifest["robot"]["wrist_limits"]
    assert lim["arm"] == "ur5" and manifest["schema_version"] >= 7
    wrist = {m.joint(n).id for n in manifest["robot"]["wrist_joints"]}
    acts = [i for i in range(m.nu) if m.actuator_trnid[i, 0] in wrist]
    assert len(acts) == 6
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    d.ctrl[:] = m.key_ctrl[0]
    d.ctrl[acts] = m.actuator_ctrlrange[acts, 1]  # every wrist servo to the far end of its range
    mujoco.mj_forward(m, d)
    saturated = 0
    for i in acts:
        cap = lim["force_n"] if m.jnt_type[m.actuator_trnid[i, 0]] == mujoco.mjtJoint.mjJNT_SLIDE else lim["torque_nm"]
        q = d.qpos[m.jnt_qposadr[m.actuator_trnid[i, 0]]]
        pd = m.actuator_gainprm[i, 0] * d.ctrl[i] + m.actuator_biasprm[i, 1] * q  # the servo's unlimited force (at rest)
        assert abs(d.actuator_force[i]) == pytest.approx(min(abs(pd), cap)), m.actuator(i).name
        saturated += abs(pd) > cap
    assert saturated >= 3  # the hinges (150 N m/rad) and the long slide reach their limits
    fingers = [i for i in range(m.nu) if i not in acts]
    assert not m.actuator_forcelimited[fingers].any()  # the hand's own servos as the robot model has them
    from task_compiler.cli import main

    assert main(["show", str(bundle)]) == 0
    speed_up = f"speeding up within 0.5 of {lim['accel_m_s2']:g} m/s^2 and {lim['angular_accel_rad_s2']:g} rad/s^2"
    assert f"wrist      as ur5: slides <= 275.5 N, hinges <= 27.8 N m; targets within 0.75 of 0.898 m/s and 2.578 rad/s, one budget for both, {speed_up}" in capsys.readouterr().out


def test_an_arm_that_cannot_hold_the_hand_is_refused(tmp_path, shared_cache):
    """Adroit's hand with its forearm (4.9 kg, its centre of mass 0.32 m out) on the Panda's flange
    at its ready posture asks its wrist joints for more than their 12 N m just to hold it: a
    compile for that arm stops with one line naming the joint and the fix, and writes nothing."""
    from task_compiler.errors import BundleError
    from tests.helpers import compiled_sphere

    with pytest.raises(BundleError) as e:
        compiled_sphere(tmp_path, shared_cache, wrist_arm="franka")
    msg = str(e.value)
    assert "the franka cannot hold this adroit hand" in msg and "panda_joint6 needs 15.7 of its 12 N m" in msg and "--wrist-arm ur5" in msg and "\n" not in msg
    assert not list((tmp_path / "out").rglob("manifest.json"))


def test_the_wrist_targets_move_no_faster_than_the_arm(arm_sphere):
    """Every wrist action at the far end of its range: each step the slide targets and the hinge
    targets move in the commanded directions by one factor, so that the slides' step over
    share x speed x dt plus the hinges' over share x turn x dt is exactly 1 (one budget: the
    arm's joints, each within its speed for either alone, are within it for both), until they
    arrive; the finger targets jump as commanded. A bundle of schema 8-11 (no ``twist``) bounds
    each apart at the whole flange speed; one with an unlimited wrist has no rate limit."""
    from task_compiler.constants import VELOCITY_SHARE
    from task_compiler.runtime.env import TaskEnv
    from task_compiler.runtime.kernels import rate_limit, wrist_rate_groups

    env = TaskEnv(arm_sphere)
    env.reset(seed=0)
    m, dt = env.model, env.model.opt.timestep * env.substeps
    lim = env.bundle.manifest["robot"]["wrist_limits"]
    speed_only = {k: v for k, v in lim.items() if k not in ("accel_m_s2", "angular_accel_rad_s2", "accel_share", "accel_from")}  # a schema-12 bundle's
    env.wrist_rate = wrist_rate_groups(m, {**env.bundle.manifest, "robot": {**env.bundle.manifest["robot"], "wrist_limits": speed_only}}, dt)
    assert not env.wrist_rate.accel
    assert lim["twist"] == "shared" and lim["velocity_share"] == VELOCITY_SHARE == 0.75 and env.wrist_rate.shared
    (slides, ds), (hinges, dh) = env.wrist_rate
    assert ds == pytest.approx(0.75 * lim["speed_m_s"] * dt) and dh == pytest.approx(0.75 * lim["turn_rad_s"] * dt) and len(slides) == len(hinges) == 3
    a = np.ones(m.nu, dtype=np.float32)
    goal = env.ctrl_mid + env.ctrl_half
    prev = env.data.ctrl.copy()
    for _ in range(3):
        env.step(a)
        now = env.data.ctrl.copy()
        used = sum(np.linalg.norm(now[idx] - prev[idx]) / step for idx, step in ((slides, ds), (hinges, dh)))
        assert used == pytest.approx(1.0, rel=1e-9)
        k = np.linalg.norm(now[slides] - prev[slides]) / np.linalg.norm(goal[slides] - prev[slides])
        assert np.allclose(now[hinges] - prev[hinges], k * (goal[hinges] - prev[hinges]), atol=1e-12)  # one factor, the commanded direction
        fingers = np.setdiff1d(np.arange(m.nu), np.concatenate([slides, hinges]))
        assert np.array_equal(now[fingers], goal[fingers])
        prev = now
    old = {k: v for k, v in lim.items() if k not in ("twist", "velocity_share")}  # a schema-11 bundle's
    apart = wrist_rate_groups(m, {**env.bundle.manifest, "robot": {**env.bundle.manifest["robot"], "wrist_limits": old}}, dt)
    assert not apart.shared and [s for _, s in apart] == pytest.approx([lim["speed_m_s"] * dt, lim["turn_rad_s"] * dt])
    ctrl = goal.copy()
    rate_limit(ctrl, prev, apart)
    assert np.linalg.norm(ctrl[slides] - prev[slides]) == pytest.approx(lim["speed_m_s"] * dt) and np.linalg.norm(ctrl[hinges] - prev[hinges]) == pytest.approx(lim["turn_rad_s"] * dt)
    near = prev.copy()
    near[slides] += 0.1 * ds  # a step well within the budget is left as it is
    kept = near.copy()
    rate_limit(kept, prev, env.wrist_rate)
    assert np.array_equal(kept, near)
    manifest = {**env.bundle.manifest, "robot": {**env.bundle.manifest["robot"], "wrist_limits": None}}
    assert not wrist_rate_groups(m, manifest, dt)


def test_the_wrist_targets_speed_up_no_faster_than_the_arm(arm_sphere):
    """From rest, every wrist action at the far end of its range: each step the targets' step
    changes from the one before by exactly the acceleration budget (the slides' change over
    share x accel x dt^2 plus the hinges' over share x angular accel x dt^2 is 1) until the speed
    budget holds them; turned around, the step turns within the same budget, never at once. A
    step within both budgets is left as it is, and the targets stay within their control range."""
    from task_compiler.constants import ACCEL_SHARE
    from task_compiler.runtime.env import TaskEnv
    from task_compiler.runtime.kernels import rate_limit

    env = TaskEnv(arm_sphere)
    env.reset(seed=0)
    m, dt = env.model, env.model.opt.timestep * env.substeps
    lim = env.bundle.manifest["robot"]["wrist_limits"]
    assert env.bundle.manifest["schema_version"] >= 13 and lim["accel_share"] == ACCEL_SHARE
    rate = env.wrist_rate
    (slides, ds), (hinges, dh) = rate
    da, dw = rate.accel
    assert da == pytest.approx(ACCEL_SHARE * lim["accel_m_s2"] * dt**2) and dw == pytest.approx(ACCEL_SHARE * lim["angular_accel_rad_s2"] * dt**2)
    lo, hi = m.actuator_ctrlrange.T

    def budgets(step, before):
        accel = np.linalg.norm((step - before)[slides]) / da + np.linalg.norm((step - before)[hinges]) / dw
        speed = np.linalg.norm(step[slides]) / ds + np.linalg.norm(step[hinges]) / dh
        return accel, speed

    prev, before = env.data.ctrl.copy(), np.zeros(m.nu)
    accels, speeds, turn = [], [], None
    for k in range(60):
        env.step(np.ones(m.nu, dtype=np.float32) * (1 if turn is None else -1))
        now = env.data.ctrl.copy()
        step = now - prev
        a, v = budgets(step, before)
        accels.append(a)
        speeds.append(v)
        assert v <= 1 + 1e-9 and a <= 1 + 1e-9 and np.all((now >= lo - 1e-12) & (now <= hi + 1e-12))
        if turn is None and v > 1 - 1e-9:
            turn = k + 1  # at speed: turn around
        prev, before = now, step
        if turn is not None and k > turn:
            break
    assert accels[0] == pytest.approx(1.0) and speeds[0] < 0.99  # from rest: not yet at speed
    assert turn is not None and turn > 1 and all(x == pytest.approx(1.0) for x in accels[: turn - 1])  # speeding up as fast as allowed
    assert accels[turn] == pytest.approx(1.0) and speeds[turn] > 0.5  # turned around: slowing, not reversed at once
    step = np.zeros(m.nu)
    step[slides] = 0.5 * ds
    ctrl = prev + step * 1.05
    rate_limit(ctrl, prev, rate, step)  # within both budgets: left as it is
    assert np.allclose(ctrl, prev + step * 1.05, atol=0)


def test_the_wrist_acceleration_is_the_arms_with_the_hand(arm_sphere):
    """Recomputed from the arm's URDF with the bundle's hand on its flange: at the recorded
    accelerations along the worst direction one joint's torque, less gravity's, is its effort
    exactly, and along the axes and random directions no joint is past it (inverse dynamics,
    from rest, the joints' accelerations J^+ alpha)."""
    from task_compiler.playback.arms import arm_spec
    from task_compiler.playback.scene import at_posture, carrying

    manifest = json.loads((arm_sphere / "manifest.json").read_text())
    lim = manifest["robot"]["wrist_limits"]
    arm = arm_spec(lim["arm"])
    m = carrying(arm, mujoco.MjModel.from_xml_path(str(arm_sphere / "scene.xml")), manifest)
    n = len(arm.joints)
    d, J = at_posture(m, arm, arm.ready)
    pinv = np.linalg.pinv(J)
    room = np.array(arm.effort) - np.abs(d.qfrc_bias[:n])

    def torque_share(alpha):
        d.qacc[:n] = pinv @ alpha
        mujoco.mj_inverse(m, d)
        return np.max(np.abs(d.qfrc_inverse[:n] - d.qfrc_bias[:n]) / room)

    rng = np.random.default_rng(0)
    for i, cap in ((slice(0, 3), lim["accel_m_s2"]), (slice(3, 6), lim["angular_accel_rad_s2"])):
        A = np.zeros((n, 6))
        for c in range(6):
            e = np.zeros(6)
            e[c] = 1.0
            d.qacc[:n] = pinv @ e
            mujoco.mj_inverse(m, d)
            A[:, c] = d.qfrc_inverse[:n] - d.qfrc_bias[:n]
        j = int(np.argmin(room / np.linalg.norm(A[:, i], axis=1)))
        worst = np.zeros(6)
        worst[i] = A[j, i] / np.linalg.norm(A[j, i])
        assert torque_share(cap * worst) == pytest.approx(1.0, abs=1e-3)
        for e in [*np.eye(3), *rng.normal(size=(20, 3))]:
            alpha = np.zeros(6)
            alpha[i] = cap * e / np.linalg.norm(e)
            assert torque_share(alpha) <= 1.0 + 1e-3
    assert 1.0 < lim["accel_m_s2"] < 100.0 and 1.0 < lim["angular_accel_rad_s2"] < 500.0


def test_wrist_arm_none_keeps_the_servos_unlimited_and_a_tighter_limit_is_kept():
    robot = get_robot("adroit")
    spec = robot.build()
    limit_wrist(spec, robot.wrist_joints, wrist_limits("none"))
    m = spec.compile()
    assert not m.actuator_forcelimited[:6].any()
    spec = robot.build()
    tight = spec.actuators[3]  # A_ARRx
    tight.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
    tight.forcerange = [-2.0, 5.0]
    limit_wrist(spec, robot.wrist_joints, wrist_limits("ur5"))
    m = spec.compile()
    assert m.actuator_forcerange[3].tolist() == [-2.0, 5.0]
    assert m.actuator_forcerange[0].tolist() == [-275.5, 275.5] and m.actuator_forcerange[4].tolist() == [-27.8, 27.8]


@pytest.mark.parametrize(("name", "own"), [("adroit", ["WRJ1", "WRJ0"]), ("dhand", ["WR_ADB", "WR_UD"]), ("dmanus", [])])
def test_the_hands_own_wrist_is_found_in_its_model(name, own):
    """The joints between the mount and the palm (the deepest body every fingertip hangs from),
    the 6 mount joints left out: what the penetration benchmark caps in memory; the compiler
    leaves their servos as the model has them."""
    from task_compiler.robots.wrist import hand_wrist_joints

    robot = get_robot(name)
    spec = robot.build()
    limit_wrist(spec, robot.wrist_joints, wrist_limits("franka"))
    m = spec.compile()
    assert hand_wrist_joints(m, robot.wrist_joints, robot.tip_geoms()) == own
    assert not any(m.actuator_forcelimited[i] for i in range(m.nu) if m.joint(int(m.actuator_trnid[i, 0])).name in own)


def test_the_task_file_chooses_the_arm_and_the_choice_enters_the_build_key(tmp_path):
    from task_compiler.bundle import assemble
    from task_compiler.pipeline import context

    keys = {}
    for arm in ("franka", "ur5", "none"):
        p = tmp_path / f"{arm}.toml"
        p.write_text(sphere_task_text("test-sphere", "").replace("[object]", f'[control]\nwrist_arm = "{arm}"\n[object]'))
        spec = load_task_file(p)
        assert spec.wrist_arm == arm
        keys[arm] = assemble.key(context(spec, get_robot("adroit"))).digest
    assert len(set(keys.values())) == 3
    bad = tmp_path / "kuka.toml"
    bad.write_text(sphere_task_text("test-sphere", "").replace("[object]", '[control]\nwrist_arm = "kuka"\n[object]'))
    with pytest.raises(TaskFileError) as e:
        load_task_file(bad)
    assert "kuka.toml" in str(e.value) and "franka, ur5, none" in str(e.value) and "\n" not in str(e.value)


@pytest.mark.slow
def test_compile_wrist_arm_overrides_the_task_and_limits_the_tcdm_profiles_wrist(tmp_path, tcdm_tree):
    """--wrist-arm names a known arm; in the TCDM profile it gives TCDM's model with that arm's
    wrist limits (its own build key, the manifest's wrist_limits, force-limited wrist servos, the
    targets rate-limited in the env), while "none" and the default keep TCDM's bundle as it is."""
    from task_compiler.bundle.reader import read_bundle
    from task_compiler.pipeline import Cache, compile_task
    from task_compiler.runtime.env import TaskEnv
    from task_compiler.runtime.vector import BatchedTaskEnv

    p = tmp_path / "ball.toml"
    p.write_text(sphere_task_text("test-sphere", ""))
    with pytest.raises(TaskFileError) as e:
        compile_task(p, None, tmp_path / "out", Cache(tmp_path / "cache"), wrist_arm="kuka")
    assert "franka, ur5, none" in e.value.fix
    npz = tcdm_tree / "trajectories" / "dmanus_crackerbox.npz"
    args = (npz, None, tmp_path / "out", Cache(tmp_path / "cache"))
    plain = read_bundle(compile_task(*args, tcdm_root=tcdm_tree).bundle)
    assert read_bundle(compile_task(*args, tcdm_root=tcdm_tree, wrist_arm="none").bundle).manifest["build_key"] == plain.manifest["build_key"]
    ur5 = read_bundle(compile_task(*args, tcdm_root=tcdm_tree, wrist_arm="ur5").bundle)
    assert ur5.manifest["build_key"] != plain.manifest["build_key"] and ur5.manifest["fidelity"] == "tcdm"
    assert "wrist_limits" not in plain.manifest["robot"] and ur5.manifest["robot"]["wrist_limits"]["arm"] == "ur5"
    free, limited = TaskEnv(plain.path), TaskEnv(ur5.path)
    assert not free.model.actuator_forcelimited[:6].any() and not free.wrist_rate
    assert limited.model.actuator_forcerange[:3].tolist() == [[-275.5, 275.5]] * 3 and limited.model.actuator_forcerange[3:6].tolist() == [[-27.8, 27.8]] * 3
    (slides, ds), (hinges, dh) = limited.wrist_rate
    dt = limited.model.opt.timestep * limited.substeps
    assert ds == pytest.approx(0.75 * 0.898 * dt) and dh == pytest.approx(0.75 * 2.578 * dt)
    limited.reset(seed=0)
    before = limited.data.ctrl.copy()
    # TCDM's stored start holds ctrl 0; the rate limit starts where the wrist is, not at the origin
    wrist_q = limited.data.qpos[limited._act_joint_qpos[:6]]
    assert np.allclose(before[:6], wrist_q) and np.abs(wrist_q[:3]).max() > 0.1
    assert np.allclose(BatchedTaskEnv(ur5.path, 2, nthread=1)._start_ctrl[:6], wrist_q)
    limited.step(np.ones(limited.model.nu, dtype=np.float32))
    used = np.linalg.norm(limited.data.ctrl[slides] - before[slides]) / ds + np.linalg.norm(limited.data.ctrl[hinges] - before[hinges]) / dh
    da, dw = limited.wrist_rate.accel  # from rest the first step is the acceleration budget's
    speeding = np.linalg.norm(limited.data.ctrl[slides] - before[slides]) / da + np.linalg.norm(limited.data.ctrl[hinges] - before[hinges]) / dw
    assert speeding == pytest.approx(1.0, rel=1e-9) and used < 1.0


def test_a_wrist_curriculum_scales_the_arms_limits_in_every_env(arm_sphere, sphere_bundle, tmp_path):
    """``scale_wrist_limits(k)``: the wrist servos' force and torque limits and the targets' rate
    limit times k, the fingers' untouched, in TaskEnv and in every env of the batched one; 1 gives
    the bundle's back; an unlimited wrist stays unlimited. The curriculum's schedule runs from k0
    down to 1 at its span, and train refuses it on an unlimited wrist."""
    from task_compiler.errors import EnvStateError, TaskCompilerError
    from task_compiler.runtime.env import TaskEnv
    from task_compiler.runtime.kernels import wrist_actuators
    from task_compiler.runtime.vector import BatchedTaskEnv
    from task_compiler.train.ppo import TrainConfig, train, wrist_scale

    env = TaskEnv(arm_sphere)
    acts = wrist_actuators(env.model, env.bundle.manifest)
    base, steps = env.model.actuator_forcerange.copy(), [s for _, s in env.wrist_rate]
    env.scale_wrist_limits(4.0)
    assert np.allclose(env.model.actuator_forcerange[acts], 4.0 * base[acts]) and [s for _, s in env.wrist_rate] == pytest.approx([4.0 * s for s in steps])
    others = np.setdiff1d(np.arange(env.model.nu), acts)
    assert np.array_equal(env.model.actuator_forcerange[others], base[others])
    env.scale_wrist_limits(1.0)
    assert np.array_equal(env.model.actuator_forcerange, base) and [s for _, s in env.wrist_rate] == pytest.approx(steps)
    with pytest.raises(EnvStateError, match="at least 1"):
        env.scale_wrist_limits(0.5)
    batched = BatchedTaskEnv(arm_sphere, 2)
    batched.models = [batched.model, copy.copy(batched.model)]  # as a task that draws its object: a model per env
    batched.scale_wrist_limits(3.0)
    for mm in batched.models:
        assert np.allclose(mm.actuator_forcerange[acts], 3.0 * base[acts])
    free = TaskEnv(sphere_bundle)
    free.scale_wrist_limits(3.0)
    assert not free.wrist_rate and not free.model.actuator_forcelimited.any()
    assert wrist_scale((20.0, 1000), 0) == pytest.approx(20.0) and wrist_scale((20.0, 1000), 500) == pytest.approx(20.0**0.5)
    assert wrist_scale((20.0, 1000), 1000) == wrist_scale((20.0, 1000), 5000) == wrist_scale(None, 0) == 1.0
    with pytest.raises(TaskCompilerError, match="the bundle's wrist is unlimited"):
        train(TrainConfig(bundle=str(sphere_bundle), steps=64, out=str(tmp_path / "run"), wrist_curriculum=(20.0, 1000), progress=False))


@pytest.mark.slow
def test_training_under_a_wrist_curriculum_sets_its_scale_at_each_rollout(arm_sphere, tmp_path):
    pytest.importorskip("stable_baselines3")
    from task_compiler.train.plot import read_scalars
    from task_compiler.train.ppo import PPOConfig, TrainConfig, train

    ppo = PPOConfig(steps_per_iteration=64, batch_size=64, n_epochs=1)
    cfg = TrainConfig(bundle=str(arm_sphere), steps=192, out=str(tmp_path / "run"), n_envs=2, pregrasp="initialized", eval_every=10**6, eval_episodes=1, progress=False, ppo=ppo)
    cfg.wrist_curriculum = (16.0, 128)
    train(cfg)
    steps, scale = read_scalars(tmp_path / "run" / "tb")["train/wrist_limit_scale"]
    assert scale == pytest.approx([16.0, 4.0, 1.0], rel=1e-6)  # the rollouts from step 0, 64 and 128: 16 ** (1 - t / 128)


@pytest.mark.parametrize("arm", sorted(WRIST_SERVOS))
def test_the_arm_servo_is_the_arms_flange_stiffness(arm):
    """Recomputed from the arm's model: its joint servos hold the flange with the compliance
    C = J diag(kp)^-1 J^T; along one world axis, the rest free, it gives 1 / C_ii; the softest
    translation and the softest rotation, to 1 in the last place quoted. Its inertia there, the
    same way: 1 / (J M^-1 J^T)_ii, the lightest translation and rotation."""
    a, jac, _ = _flange_jacobian(arm)
    k = 1.0 / np.diag(jac @ np.diag(1.0 / np.array(a.kp)) @ jac.T)
    assert WRIST_SERVOS[arm].kp_slide == pytest.approx(k[:3].min(), abs=0.51)
    assert WRIST_SERVOS[arm].kp_hinge == pytest.approx(k[3:].min(), abs=0.051)
    # the arm's own inertia at the flange along one axis, the rest free: 1 / (J M^-1 J^T)_ii, to 1 in the last place
    from task_compiler.playback.arms import arm_mjspec

    m = arm_mjspec(arm).compile()
    d = mujoco.MjData(m)
    for j, v in zip(a.joints, a.ready):
        d.qpos[m.joint(j).qposadr[0]] = v
    mujoco.mj_forward(m, d)
    M = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, M)
    dofs = [m.joint(j).dofadr[0] for j in a.joints]
    felt = 1.0 / np.diag(jac @ np.linalg.solve(M[np.ix_(dofs, dofs)], jac.T))
    assert (m.dof_armature[dofs] == a.armature).all() and m.nv == len(dofs)
    assert WRIST_SERVOS[arm].flange_mass == pytest.approx(felt[:3].min(), abs=0.0051)
    assert WRIST_SERVOS[arm].flange_inertia == pytest.approx(felt[3:].min(), abs=0.00051)


@pytest.fixture(scope="module")
def stiff_sphere(tmp_path_factory, shared_cache) -> Path:
    """The sphere task with the wrist as a UR5's, its servos as stiff as the UR5's flange (Adroit's
    wrist roll is too light for the Franka's at the scene's 4 ms: the test below)."""
    from tests.helpers import compiled_sphere

    return compiled_sphere(tmp_path_factory.mktemp("stiff"), shared_cache, wrist_arm="ur5", wrist_servo="arm")


def test_an_arm_servo_holds_the_hand_as_stiffly_as_the_arm_and_settles(stiff_sphere, arm_sphere, capsys):
    """With --wrist-servo arm each wrist servo has the arm's stiffness and its joint the critical
    damping for what it carries (the manifest says so, and its own build key); pushed along x by
    10 N, the hand gives 10 N / kp and comes to rest, where on the model's servo it gives 10 N over
    the model's stiffness (Adroit's: 22x as far as on the UR5's)."""
    from task_compiler.cli import main

    manifest = json.loads((stiff_sphere / "manifest.json").read_text())
    servo = manifest["robot"]["wrist_servo"]
    assert servo["arm"] == "ur5" and servo["kp_slide_n_m"] == WRIST_SERVOS["ur5"].kp_slide and servo["targets"] == "ramp" and manifest["schema_version"] >= 11
    plain = json.loads((arm_sphere / "manifest.json").read_text())
    assert "wrist_servo" not in plain["robot"] and plain["build_key"] != manifest["build_key"]

    def push(bundle: Path) -> tuple[float, float]:
        m = mujoco.MjModel.from_xml_path(str(bundle / "scene.xml"))
        man = json.loads((bundle / "manifest.json").read_text())
        m.opt.gravity[:] = 0.0
        m.geom_contype[:] = 0  # the hand in free space
        m.geom_conaffinity[:] = 0
        d = mujoco.MjData(m)
        mujoco.mj_resetDataKeyframe(m, d, 0)
        d.ctrl[:] = m.key_ctrl[0]
        tx = m.joint(man["robot"]["wrist_joints"][0])  # the x slide
        root = int(m.jnt_bodyid[tx.id])
        x0 = float(d.qpos[tx.qposadr[0]])
        d.ctrl[[a for a in range(m.nu) if m.actuator_trnid[a, 0] == tx.id]] = x0
        d.xfrc_applied[root, 0] = 10.0
        for _ in range(2500):  # 10 s
            mujoco.mj_step(m, d)
        return abs(float(d.qpos[tx.qposadr[0]]) - x0), float(abs(d.qvel[tx.dofadr[0]]))  # the slide's axis may point along -x

    stiff, rest = push(stiff_sphere)
    soft, _ = push(arm_sphere)
    assert stiff == pytest.approx(10.0 / WRIST_SERVOS["ur5"].kp_slide, rel=0.05) and rest < 1e-4
    soft_model = mujoco.MjModel.from_xml_path(str(arm_sphere / "scene.xml"))
    kp_model = soft_model.actuator_gainprm[[a for a in range(soft_model.nu) if soft_model.actuator_trnid[a, 0] == soft_model.joint(plain["robot"]["wrist_joints"][0]).id][0], 0]
    assert soft == pytest.approx(10.0 / kp_model, rel=0.05) and soft / stiff == pytest.approx(WRIST_SERVOS["ur5"].kp_slide / kp_model, rel=0.1)
    m = mujoco.MjModel.from_xml_path(str(stiff_sphere / "scene.xml"))
    for name, g in servo["joints"].items():
        act = next(a for a in range(m.nu) if m.actuator_trnid[a, 0] == m.joint(name).id)
        assert -m.actuator_biasprm[act, 2] == pytest.approx(g["kv"], rel=1e-5) and g["kv"] > 0 and m.dof_damping[m.joint(name).dofadr[0]] == 0.0
        hinge = m.jnt_type[m.joint(name).id] == mujoco.mjtJoint.mjJNT_HINGE
        assert m.dof_armature[m.joint(name).dofadr[0]] == g["armature"]
        # the arm's own inertia at the flange (robots/wrist.py): what the servo's force accelerates with the hand
        assert g["armature"] >= (servo["flange_inertia_kg_m2"] if hinge else servo["flange_mass_kg"]) > 0
    assert main(["show", str(stiff_sphere)]) == 0
    assert "servos as the ur5's flange: slides 3922 N/m, hinges 333.3 N m/rad, critically damped, targets ramped over each step" in capsys.readouterr().out


def test_an_arm_servo_tracks_its_ramped_set_points_as_an_arm_does(stiff_sphere):
    """An arm-stiff wrist's set-points ramp over each control step with their velocity fed forward
    (``control_step``'s ramp): driven along its x slide at 0.4 m/s from rest, the hand lags its
    targets at the end of each step by no more than a critically damped servo's peak lag, v / (e
    omega) (omega = sqrt(kp / m), m the hand with the arm's flange mass), and by 2 mm from the
    fourth step on. Held at each step's target, the same servo lags 15 mm and more (its damping
    brakes the motion); the batched env ramps as TaskEnv does."""
    from task_compiler.runtime.env import TaskEnv
    from task_compiler.runtime.kernels import control_step
    from tests.helpers import compare_batched

    env = TaskEnv(stiff_sphere)
    env.reset(seed=0)
    idx, lead = env.wrist_ramp
    m, x = env.model, int(env.wrist_ramp[0][0])
    qx = int(m.jnt_qposadr[m.actuator_trnid[x, 0]])
    assert lead[0] == pytest.approx(-m.actuator_biasprm[x, 2] / m.actuator_gainprm[x, 0]) and (lead > 0).all()

    def lags(ramped: bool) -> list[float]:
        d = mujoco.MjData(m)
        mujoco.mj_copyData(d, m, env.data)
        prev, out = d.ctrl.copy(), []
        for _ in range(8):
            goal = prev.copy()
            goal[x] += 0.4 * env.substeps * m.opt.timestep
            d.ctrl[:] = goal
            control_step(m, d, env.substeps, ramp=(idx, prev[idx], lead) if ramped else None)
            assert d.ctrl[x] == goal[x]  # the step ends on its target
            out.append(abs(goal[x] - d.qpos[qx]))
            prev = goal
        return out

    ramped, held = lags(True), lags(False)
    M = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, env.data, M)
    dof = int(m.jnt_dofadr[m.actuator_trnid[x, 0]])
    omega = np.sqrt(m.actuator_gainprm[x, 0] / (M[dof, dof] + m.dof_armature[dof]))
    assert max(ramped) < 1.05 * 0.4 / (np.e * omega) and max(ramped[3:]) < 0.002 and min(held[2:]) > 0.015
    compare_batched(stiff_sphere, 2, 60)  # asserts equality at every step


def test_an_arm_servo_stays_stable_at_its_torque_limit_by_the_arms_inertia(stiff_sphere):
    """Random hinge actions at 15x the UR5's limits (past a 10x wrist curriculum's start; the
    slides hold, so the wrist's whole budget goes to the hinges) drive the three hinges to their
    torque limit and through gimbal lock, the targets' acceleration limit lifted: with the arm's
    flange inertia on them (as built) no episode raises a bad-acceleration warning; the same
    servos without it (armature 0, kv critical for the bare joint) blow up in some
    (robots/wrist.py). With the acceleration limit (Adroit's forearm on the UR5: 4.4 rad/s^2) the
    targets turn too gently to reach the torque limit, and none blows up either way."""
    from dataclasses import replace

    from task_compiler.runtime.env import TaskEnv

    env = TaskEnv(stiff_sphere)
    m = env.model
    idx = env.wrist_ramp[0]
    dofs = [int(m.jnt_dofadr[m.actuator_trnid[a, 0]]) for a in idx]

    def blown_up(seeds: range, accel: bool = False) -> int:
        bad = 0
        for seed in seeds:
            env.reset(seed=0)
            env.scale_wrist_limits(15.0)
            if not accel:
                env.wrist_rate = replace(env.wrist_rate, accel=(), bounds=())
            rng, w0 = np.random.default_rng(seed), env.data.warning.number.copy()
            for _ in range(40):
                a = rng.uniform(-1.0, 1.0, env.action_space.shape)
                a[idx[:3]] = (env.data.ctrl[idx[:3]] - env.ctrl_mid[idx[:3]]) / env.ctrl_half[idx[:3]]  # the slides' targets stay
                _, _, term, trunc, info = env.step(a)
                if term or trunc or "physics_error" in info:
                    break
            bad += int("physics_error" in info or (env.data.warning.number > w0).any())
        return bad

    assert (m.dof_armature[dofs[3:]] >= WRIST_SERVOS["ur5"].flange_inertia).all() and blown_up(range(20)) == 0
    env.reset(seed=0)
    M = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, env.data, M)
    for a, dof in zip(idx, dofs, strict=True):
        m.dof_armature[dof] = 0.0
        m.actuator_biasprm[a, 2] = -2.0 * np.sqrt(m.actuator_gainprm[a, 0] * M[dof, dof])
    env.wrist_ramp = (idx, -m.actuator_biasprm[idx, 2] / m.actuator_gainprm[idx, 0])
    assert blown_up(range(20)) > 0 and blown_up(range(20), accel=True) == 0


def test_an_arm_servo_needs_an_arm_and_a_joint_heavy_enough_for_it(tmp_path, shared_cache):
    from task_compiler.errors import BundleError
    from task_compiler.pipeline import Cache, compile_task

    light = mujoco.MjSpec.from_string(
        '<mujoco><option timestep="0.02" integrator="implicitfast"/><worldbody><body name="b"><joint name="x" type="hinge" axis="1 0 0"/>'
        '<geom size="0.02" mass="0.05"/></body></worldbody><actuator><position joint="x" kp="10"/></actuator></mujoco>'
    )
    with pytest.raises(BundleError, match=r"wrist joint x carries 0.0901 .* rings at 1.90 rad per physics step \(at most 1\)"):
        stiffen_wrist(light, ["x"], WRIST_SERVOS["franka"])  # a bare hinge with the Panda's flange inertia at its 810.8 N m/rad, 20 ms
    euler = mujoco.MjSpec.from_string(light.to_xml())
    euler.option.integrator = mujoco.mjtIntegrator.mjINT_EULER
    with pytest.raises(BundleError, match="needs the implicitfast integrator"):
        stiffen_wrist(euler, ["x"], WRIST_SERVOS["ur5"])

    p = tmp_path / "ball.toml"
    p.write_text(sphere_task_text("test-sphere", ""))
    with pytest.raises(TaskFileError) as e:
        compile_task(p, None, tmp_path / "out", Cache(tmp_path / "cache"), wrist_servo="arm")
    assert "--wrist-arm franka or ur5" in e.value.fix
    p.write_text(sphere_task_text("test-sphere", "") + '\n[control]\nwrist_servo = "stiff"\n')  # the fixture has no [control]
    with pytest.raises(TaskFileError, match="control.wrist_servo 'stiff' unknown"):
        load_task_file(p)
