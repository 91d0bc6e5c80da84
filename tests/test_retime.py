"""The reference retimed for the wrist's arm (bundle/retime.py, ``[control] retime``)."""

from __future__ import annotations

import numpy as np
import pytest

from task_compiler.bundle import retime
from task_compiler.errors import TaskFileError


def _lift(n: int = 30, dt: float = 0.04, speed: float = 1.0):
    """A box lifted along z at ``speed`` from its first step (an instant start), turning about z."""
    from scipy.spatial.transform import Rotation

    z = 0.05 + speed * dt * np.arange(n)
    pos = np.stack([np.zeros(n), np.zeros(n), z], axis=1)
    quat = Rotation.from_euler("z", np.linspace(0, 60, n)[:, None], degrees=True).as_quat()[:, [3, 0, 1, 2]]
    return pos, quat


def test_a_fast_track_keeps_its_path_within_the_arms_speed_from_rest():
    dt, speed, turn = 0.04, 0.6, 2.5
    pos, quat = _lift()
    plan = retime.plan(pos, quat, dt, speed, turn)
    new = retime.sample(pos, plan.index)
    step = np.linalg.norm(np.diff(new, axis=0), axis=1) / dt
    assert plan.changed and plan.frames[0] == 30 and plan.frames[1] > 30
    assert step.max() <= retime.SPEED_SHARE * speed * (1 + 1e-6) and plan.peak_speed == (pytest.approx(1.0), pytest.approx(step.max()))
    # the speed and the turning rate share one budget: v / speed + w / turn within the share at every step
    q = retime.sample_quaternions(quat, plan.index)
    w = 2 * np.arccos(np.clip(np.abs(np.sum(q[1:] * q[:-1], axis=1)), 0, 1)) / dt
    assert np.max(step / speed + w / turn) <= retime.SPEED_SHARE * (1 + 1e-3) and np.max(step / speed + w / turn) > 0.9 * retime.SPEED_SHARE
    # from rest at 1 g: after the first control step the box has moved about g dt^2 / 2, not 40 mm
    assert np.linalg.norm(new[1] - new[0]) <= retime.START_ACCEL * dt**2 * 1.5
    # the same path (x, y untouched, z through the old values in order) and the same end
    assert np.all(np.diff(plan.index) >= 0) and np.array_equal(new[-1], pos[-1]) and np.array_equal(new[0], pos[0])
    assert np.allclose(new[:, :2], 0.0) and np.all(np.diff(new[:, 2]) >= 0)
    q = retime.sample_quaternions(quat, plan.index)
    assert np.allclose(np.linalg.norm(q, axis=1), 1.0) and np.allclose(q[-1], quat[-1]) and np.allclose(q[0], quat[0])


def test_a_track_within_the_limits_is_left_as_it_is():
    """A lift that eases in from rest (smoothstep, 0.1 m at most 0.096 m/s) needs no retiming:
    its frames, and so its bundle, stay as they are."""
    n = 40
    u = np.arange(n) / (n - 1)
    pos = np.stack([np.zeros(n), np.zeros(n), 0.05 + 0.1 * u * u * (3 - 2 * u)], axis=1)
    plan = retime.plan(pos, np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)), 0.04, 0.623, 2.465)
    assert not plan.changed and plan.frames == (40, 40) and np.array_equal(plan.index, np.arange(40))


def test_compile_retimes_the_reference_and_refuses_it_without_an_arm(tcdm_tree, tmp_path):
    from task_compiler.bundle.reader import read_bundle
    from task_compiler.pipeline import Cache, compile_task
    from task_compiler.robots.wrist import WRIST_ARMS

    f = tcdm_tree / "trajectories" / "dmanus_crackerbox.npz"
    cache = Cache(tmp_path / "cache")
    plain = read_bundle(compile_task(f, None, tmp_path / "out", cache, fidelity="compiler", wrist_arm="ur5").bundle)
    fitted = read_bundle(compile_task(f, None, tmp_path / "out", cache, fidelity="compiler", wrist_arm="ur5", retime=True).bundle)
    n, m = len(plain.arrays["time"]), len(fitted.arrays["time"])
    assert fitted.manifest["build_key"] != plain.manifest["build_key"] and m > n == plain.manifest["length"] and fitted.manifest["length"] == m
    dt = fitted.manifest["control"]["control_dt"]
    speed = np.linalg.norm(np.diff(fitted.arrays["object_pos"], axis=0), axis=1) / dt
    assert speed.max() <= retime.SPEED_SHARE * WRIST_ARMS["ur5"].rates()[0] * 1.001 < np.linalg.norm(np.diff(plain.arrays["object_pos"], axis=0), axis=1).max() / dt
    assert np.array_equal(fitted.arrays["object_pos"][[0, -1]], plain.arrays["object_pos"][[0, -1]])
    assert all(len(v) == m for k, v in fitted.arrays.items() if k in ("time", "object_pos", "object_quat", "object_com"))
    assert any("retimed for the arm: 50 -> " in s for s in fitted.manifest["provenance"]["notes"])
    with pytest.raises(TaskFileError, match="--wrist-arm franka or ur5"):
        compile_task(f, None, tmp_path / "out", cache, retime=True)
    with pytest.raises(TaskFileError, match="wrist_arm is none"):
        compile_task(f, None, tmp_path / "out", cache, fidelity="compiler", wrist_arm="none", retime=True)


def test_the_task_file_asks_for_it_in_one_word(tmp_path):
    from task_compiler.taskspec import load_task_file
    from tests.helpers import sphere_task_text

    good = tmp_path / "good.toml"
    good.write_text(sphere_task_text("test-sphere", "").replace("[object]", "[control]\nretime = true\n[object]"))
    assert load_task_file(good).retime is True
    bad = tmp_path / "bad.toml"
    bad.write_text(sphere_task_text("test-sphere", "").replace("[object]", '[control]\nretime = "yes"\n[object]'))
    with pytest.raises(TaskFileError) as e:
        load_task_file(bad)
    assert "bad.toml" in str(e.value) and "retime = true" in e.value.fix


def test_the_tcdm_profile_retimes_tcdms_reference_for_the_named_arm(tcdm_tree, tmp_path):
    """``--fidelity tcdm --wrist-arm ur5 --retime``: TCDM's model and start, its centre-of-mass
    track slowed within the UR5's speed (the same path, first and last frames kept), the episode
    as long as the new frames up to the file's last scored one, and a build key of its own."""
    from task_compiler.bundle.reader import read_bundle
    from task_compiler.pipeline import Cache, compile_task
    from task_compiler.robots.wrist import WRIST_ARMS
    from task_compiler.runtime.env import TaskEnv

    f = tcdm_tree / "trajectories" / "dmanus_crackerbox.npz"
    cache = Cache(tmp_path / "cache")
    plain = read_bundle(compile_task(f, None, tmp_path / "out", cache, tcdm_root=tcdm_tree, wrist_arm="ur5").bundle)
    fitted = read_bundle(compile_task(f, None, tmp_path / "out", cache, tcdm_root=tcdm_tree, wrist_arm="ur5", retime=True).bundle)
    assert fitted.manifest["fidelity"] == "tcdm" and fitted.manifest["build_key"] != plain.manifest["build_key"]
    n, m = len(plain.arrays["time"]), len(fitted.arrays["time"])
    assert m > n == plain.manifest["length"] and fitted.manifest["length"] == m == fitted.manifest["episode"]["length"]
    dt = fitted.manifest["control"]["control_dt"]
    com, com0 = fitted.arrays["object_com"], plain.arrays["object_com"]
    assert np.linalg.norm(np.diff(com, axis=0), axis=1).max() / dt <= retime.SPEED_SHARE * WRIST_ARMS["ur5"].rates()[0] * 1.001 < np.linalg.norm(np.diff(com0, axis=0), axis=1).max() / dt
    assert np.array_equal(com[[0, -1]], com0[[0, -1]]) and np.allclose(fitted.arrays["object_quat"][[0, -1]], plain.arrays["object_quat"][[0, -1]])
    assert all(len(fitted.arrays[k]) == m for k in ("object_pos", "object_quat", "object_joint_qpos"))
    assert np.array_equal(fitted.arrays["start_qpos"], plain.arrays["start_qpos"])  # TCDM's s_0
    assert any(f"retimed for the arm: 50 -> {m} frames" in s and f"(ur5); episode length 50 -> {m}" in s for s in fitted.manifest["provenance"]["notes"])
    env = TaskEnv(fitted.path)
    assert env.length == m and env.wrist_rate  # the episode runs over the new frames, the wrist within the arm's speed
