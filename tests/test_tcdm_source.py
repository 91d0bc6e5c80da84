"""TCDM task files as a source (needs ../shared): trajectories kept exactly, frames converted."""

from __future__ import annotations

import numpy as np
import pytest

from task_compiler.bundle.reader import read_bundle
from task_compiler.errors import TaskFileError
from task_compiler.pipeline import Cache, compile_task


@pytest.mark.slow
def test_bundle_trajectory_is_the_tcdm_trajectory(tcdm_tree, tmp_path, shared_cache):
    """TCDM tracks the object's COM; the bundle its body origin. Converting back gives TCDM's
    file to 1e-6 m; quaternions equal up to sign."""
    import mujoco
    from scipy.spatial.transform import Rotation

    from task_compiler.sources.tcdm import load_tcdm_task, object_xml

    f = tcdm_tree / "trajectories" / "banana_pass1.npz"
    res = compile_task(f, "dmanus", tmp_path / "out", Cache(shared_cache))
    b = read_bundle(res.bundle)
    t = load_tcdm_task(f)
    model = mujoco.MjModel.from_xml_path(str(object_xml(tcdm_tree, "banana")))
    com_local = model.body_ipos[model.body("object").id]
    q = np.asarray(b.arrays["object_quat"])
    com = b.arrays["object_pos"] + Rotation.from_quat(q[:, [1, 2, 3, 0]]).apply(com_local)
    assert np.max(np.abs(com - t.object_pos)) <= 1e-6
    # the file's quaternions as stored, sign included (TCDM's goals show them so)
    assert np.allclose(q, t.object_quat / np.linalg.norm(t.object_quat, axis=1, keepdims=True), atol=1e-12)
    assert "compiler profile" in " ".join(b.manifest["provenance"]["notes"])
    m = b.manifest
    assert m["control"]["substeps"] == t.substeps and m["object"]["mass_from"] == "model"
    assert any(s["role"].startswith("TCDM task file") and "MIT" in s["licence"] for s in m["sources"])
    assert len(m["object"]["parts"]) == 5  # TCDM's convex pieces, as-is


@pytest.mark.slow
def test_penetrating_tcdm_label_is_repaired_on_its_own_robot(tcdm_tree, tmp_path, shared_cache):
    """duck_lift's Adroit label penetrates the duck by ~9 mm; compiled onto Adroit it is repaired
    (5 mm clearance, tendon limits) near the label, and the bundle passes the gate."""
    from task_compiler.bundle.validate import validate
    from task_compiler.retarget.ik import fk_keypoints
    from task_compiler.robots import get_robot
    from task_compiler.sources.tcdm import load_tcdm_task

    f = tcdm_tree / "trajectories" / "duck_lift.npz"
    b = read_bundle(compile_task(f, None, tmp_path / "out", Cache(shared_cache), fidelity="compiler").bundle)
    assert validate(b.path, b.manifest, dict(b.arrays)).ok
    assert any("repaired" in n for n in b.manifest["provenance"]["notes"])
    adroit = get_robot("adroit")
    label, names = fk_keypoints(adroit, load_tcdm_task(f).robot_qpos)
    ours, _ = fk_keypoints(adroit, np.asarray(b.arrays["pregrasp_qpos"]))
    tips = [i for i, n in enumerate(names) if n.endswith("_tip")]
    moved = np.linalg.norm(label[0, tips] - ours[0, tips], axis=1)
    assert np.median(moved) <= 0.015 and moved.max() <= 0.04  # measured: 7.3 mm median, 36 mm max (the pinky)


def test_truncated_tcdm_file(tmp_path):
    from task_compiler.sources.tcdm import load_tcdm_task

    bad = tmp_path / "banana_pass1.npz"
    bad.write_bytes(b"PK\x03\x04 truncated")
    with pytest.raises(TaskFileError, match="not a readable .npz"):
        load_tcdm_task(bad)
    np.savez(tmp_path / "x_y.npz", object_translation=np.zeros((2, 3)))
    with pytest.raises(TaskFileError, match="lacks 'object_orientation'"):
        load_tcdm_task(tmp_path / "x_y.npz")


@pytest.mark.parametrize("task", [pytest.param("banana_pass1", marks=pytest.mark.slow), pytest.param("spheremedium_lift", marks=pytest.mark.slow), pytest.param("duck_lift", marks=pytest.mark.slow)])
def test_tcdm_tasks_onto_three_robots_keep_the_trajectory(task, tcdm_tree, tmp_path, shared_cache):
    """#6's CI check: 3 task files x 3 robots; each bundle's trajectory is the file's (1e-6 m,
    quaternions equal up to sign) and the Adroit label round-trips FK + IK within 1 mm (median)."""
    from task_compiler.retarget.run import pregrasp_roundtrip
    from task_compiler.sources.tcdm import trajectory_error

    f = tcdm_tree / "trajectories" / f"{task}.npz"
    for robot in ("adroit", "dhand", "dmanus"):
        b = read_bundle(compile_task(f, robot, tmp_path / "out", Cache(shared_cache)).bundle)
        dpos, dq = trajectory_error(b, f)
        assert dpos <= 1e-6 and dq <= 1e-9, (robot, dpos, dq)
    assert np.median(pregrasp_roundtrip(f)) <= 0.001


@pytest.mark.slow
def test_compiler_profile_keeps_the_files_length(tcdm_tree, tmp_path, shared_cache):
    """duck_lift stores 38 frames for a 21-frame episode: the bundle holds 21 (20 steps, as TCDM)."""
    from task_compiler.runtime.env import TaskEnv

    f = tcdm_tree / "trajectories" / "duck_lift.npz"
    b = read_bundle(compile_task(f, "dmanus", tmp_path / "out", Cache(shared_cache)).bundle)
    assert b.manifest["length"] == 21 and len(b.arrays["object_pos"]) == 21
    env = TaskEnv(b)
    env.reset(seed=0)
    n = 0
    while True:
        _, _, term, trunc, _ = env.step(env.zero_action())
        n += 1
        if term or trunc:
            break
    assert n <= 20


def _variant(src, dest, **change):
    """A copy of a real TCDM file with some members replaced (s_0 pickled as numpy saves it)."""
    from task_compiler.sources.safe_pickle import load_npz

    a = load_npz(src, keys=("object_translation", "object_orientation", "SIM_SUBSTEPS", "length", "s_0"))
    a.update(change)
    np.savez(dest, **{k: (np.array(v, dtype=object) if isinstance(v, dict) else v) for k, v in a.items() if v is not None})
    return dest


@pytest.mark.parametrize(
    "what, change, says",
    [
        ("wrong shape", lambda a: {"object_translation": a["object_translation"][:, :2]}, "shape"),
        ("one frame", lambda a: {"object_translation": a["object_translation"][:1], "object_orientation": a["object_orientation"][:1]}, "shape"),
        ("strings", lambda a: {"object_translation": a["object_translation"].astype(str)}, "not numbers"),
        ("NaN quaternion", lambda a: {"object_orientation": np.where(np.arange(len(a["object_orientation"]))[:, None] == 3, np.nan, a["object_orientation"])}, "non-finite"),
        ("zero quaternion", lambda a: {"object_orientation": np.where(np.arange(len(a["object_orientation"]))[:, None] == 3, 0.0, a["object_orientation"])}, "zero quaternion"),
        ("no initialized", lambda a: {"s_0": {"motion_planned": a["s_0"]["motion_planned"]}}, "'initialized'"),
        ("5 positions", lambda a: {"s_0": {**a["s_0"], "initialized": {"position": np.zeros(5), "velocity": np.zeros(5)}}}, "at least 36"),
        ("length past the frames", lambda a: {"length": np.array(10_000)}, "length"),
    ],
)
def test_malformed_tcdm_arrays_are_named(tcdm_tree, tmp_path, what, change, says):
    from task_compiler.sources.safe_pickle import load_npz
    from task_compiler.sources.tcdm import load_tcdm_task

    src = tcdm_tree / "trajectories" / "duck_lift.npz"
    a = load_npz(src, keys=("object_translation", "object_orientation", "s_0"))
    bad = _variant(src, tmp_path / "duck_lift.npz", **change(a))
    with pytest.raises(TaskFileError) as e:
        load_tcdm_task(bad)
    msg = str(e.value)
    assert says in msg and "duck_lift.npz" in msg and "\n" not in msg, (what, msg)


def test_tcdm_profile_start_velocity_as_stored_or_at_rest(tcdm_tree, tmp_path):
    """TCDM's released motion_planned states repeat the planned positions in their velocity field,
    and TCDM's env starts there moving: the TCDM profile keeps that start by default (its key
    unchanged), ``rest`` zeroes it as a new build, and the compiler profile refuses the option."""
    from task_compiler.runtime.env import TaskEnv
    from task_compiler.sources.tcdm import load_tcdm_task

    f = tcdm_tree / "trajectories" / "dmanus_crackerbox.npz"
    t = load_tcdm_task(f)
    assert np.array_equal(t.motion_planned_qvel, t.motion_planned_qpos) and np.abs(t.motion_planned_qvel).max() > 1.0
    cache = Cache(tmp_path / "cache")
    stored = read_bundle(compile_task(f, None, tmp_path / "out", cache).bundle)
    same = read_bundle(compile_task(f, None, tmp_path / "out", cache, tcdm_start="as-stored").bundle)
    rest = read_bundle(compile_task(f, None, tmp_path / "out", cache, tcdm_start="rest").bundle)
    assert same.path == stored.path and rest.path != stored.path
    assert rest.manifest["build_key"] != stored.manifest["build_key"]
    assert any("at rest" in n for n in rest.manifest["provenance"]["notes"])
    moving, still = TaskEnv(stored, pregrasp="motion_planned"), TaskEnv(rest, pregrasp="motion_planned")
    moving.reset(seed=0)
    still.reset(seed=0)
    assert np.array_equal(moving.data.qvel, t.motion_planned_qvel) and not still.data.qvel.any()
    assert np.array_equal(moving.data.qpos, still.data.qpos)
    with pytest.raises(TaskFileError, match="--fidelity tcdm"):
        compile_task(f, None, tmp_path / "out", cache, fidelity="compiler", tcdm_start="rest")
    with pytest.raises(TaskFileError, match="as-stored, rest"):
        compile_task(f, None, tmp_path / "out", cache, tcdm_start="still")


def test_the_tcdm_profile_refuses_a_pregrasp_clearance(tcdm_tree, tmp_path):
    """TCDM's own pre-grasp is kept in the TCDM profile: a clearance for a solved one is refused, naming the fix."""
    with pytest.raises(TaskFileError, match="the TCDM profile keeps TCDM's pre-grasp.*--fidelity compiler"):
        compile_task(tcdm_tree / "trajectories" / "duck_lift.npz", None, tmp_path / "out", Cache(tmp_path / "c"), pregrasp_clearance=0.001)
