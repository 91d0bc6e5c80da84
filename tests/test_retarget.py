"""Retargeting: self-consistency on every hand, bad keypoints, MANO input, pre-grasp transfer."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.interpolate import CubicSpline

from task_compiler.cli import main
from task_compiler.retarget.ik import RetargetConfig, Retargeter, fk_keypoints
from task_compiler.retarget.keypoints import MANO_KEYPOINTS, KeypointError, KeypointTrajectory, load_keypoints, save_keypoints
from task_compiler.robots import BUILTIN, get_robot


def _clip(robot, frames=40, seed=0):
    m = robot.build().compile()
    lo, hi = m.jnt_range[[m.joint(n).id for n in robot.joints]].T
    rng = np.random.default_rng(seed)
    keys = rng.uniform(lo + 0.2 * (hi - lo), hi - 0.2 * (hi - lo), size=(4, robot.nq))
    return np.clip(CubicSpline(np.linspace(0, frames - 1, 4), keys, axis=0)(np.arange(frames)), lo, hi)


@pytest.mark.parametrize("name", BUILTIN)
def test_self_consistency(name):
    """Forward kinematics of a smooth joint trajectory -> keypoints -> retarget reproduces them."""
    robot = get_robot(name)
    q = _clip(robot)
    kp, names = fk_keypoints(robot, q)
    res = Retargeter(robot, source=robot, config=RetargetConfig(table=False)).trajectory(KeypointTrajectory(kp, names, 10.0), q0=q[0])
    assert res.qpos.shape == q.shape and res.residuals.shape == (len(q), len(robot.finger_map))
    assert np.median(res.residuals) <= 1e-3 and np.percentile(res.residuals, 95) <= 3e-3
    kp2, _ = fk_keypoints(robot, res.qpos)
    tips = [names.index(f"{f}_tip") for f in robot.finger_map.values()]
    assert np.allclose(np.linalg.norm(kp2[:, tips] - kp[:, tips], axis=2), res.residuals, atol=1e-9)
    assert not len(res.frames_over)


def _mano_from_adroit(q):
    adroit = get_robot("adroit")
    kp, names = fk_keypoints(adroit, q)
    inv = {v: k for k, v in adroit.finger_map.items()}
    mano = [n if n == "wrist" else f"{inv[n.split('_')[0]]}_{n.split('_')[1]}" for n in names]
    return kp, tuple(mano)


def test_mano_named_input_and_other_hands():
    q = _clip(get_robot("adroit"), frames=10)
    kp, names = _mano_from_adroit(q)
    assert set(names) == set(MANO_KEYPOINTS)
    res = Retargeter(get_robot("adroit"), config=RetargetConfig(table=False, scale=1.0)).trajectory(KeypointTrajectory(kp, names, 30.0), q0=q[0])
    assert np.median(res.residuals) <= 1e-3
    rt = Retargeter(get_robot("dmanus"), config=RetargetConfig(table=False))
    assert rt.scale > 1.1  # D'Manus is larger than a human hand
    out = rt.trajectory(KeypointTrajectory(kp, names, 30.0))
    assert out.fingers == ("th", "ff", "rf") and np.all(np.isfinite(out.residuals))


def test_unreachable_targets_are_flagged_not_hidden():
    robot = get_robot("dmanus")
    q = _clip(robot, frames=6)
    kp, names = fk_keypoints(robot, q)
    kp[3, names.index("ff_tip")] += [1.0, 0, 0]  # a fingertip 1 m away in frame 3
    res = Retargeter(robot, source=robot, config=RetargetConfig(table=False)).trajectory(KeypointTrajectory(kp, names, 30.0), q0=q[0])
    assert 3 in res.frames_over and res.report()["frames_over_tolerance"] == list(res.frames_over)
    assert "frame(s) over 3 mm" in res.report_line()


def test_bad_keypoints(tmp_path):
    robot = get_robot("dmanus")
    kp, names = fk_keypoints(robot, _clip(robot, frames=3))
    bad = kp.copy()
    bad[1, 2, 0] = np.nan
    with pytest.raises(KeypointError, match=f"keypoint '{names[2]}' is not finite at frame 1"):
        KeypointTrajectory(bad, names, 30.0)
    with pytest.raises(KeypointError, match=r"shape \(3, 13, 3\), expected \(N, 12, 3\)"):
        KeypointTrajectory(kp[:, :, :], names[:12], 30.0)
    with pytest.raises(KeypointError, match=r"shape \(3, 13, 2\)"):
        KeypointTrajectory(kp[:, :, :2], names, 30.0)
    keep = [i for i, n in enumerate(names) if n != "rf_tip"]
    short = KeypointTrajectory(kp[:, keep], tuple(names[i] for i in keep), 30.0)
    with pytest.raises(KeypointError, match="keypoints lack ring_tip needed by dmanus's finger map"):
        Retargeter(robot, source=robot).trajectory(short)
    np.savez(tmp_path / "k.npz", keypoints=kp)
    with pytest.raises(KeypointError, match="lacks 'names'"):
        load_keypoints(tmp_path / "k.npz")


def test_keypoint_file_and_cli(tmp_path, capsys):
    q = _clip(get_robot("adroit"), frames=8)
    kp, names = _mano_from_adroit(q)
    save_keypoints(tmp_path / "hand.npz", KeypointTrajectory(kp, names, 30.0))
    assert load_keypoints(tmp_path / "hand.npz").names == names
    assert main(["retarget", "--robot", "dhand", str(tmp_path / "hand.npz"), "-o", str(tmp_path / "out")]) == 0
    z = np.load(tmp_path / "out.npz", allow_pickle=False)
    assert z["hand_qpos"].shape == (8, 24) and list(z["joints"])[:6] == ["ARTx", "ARTy", "ARTz", "ARRx", "ARRy", "ARRz"]
    assert (tmp_path / "out.json").is_file() and "fingertip residual median" in capsys.readouterr().out


TCDM_TASKS = ["banana_pass1", "spheremedium_lift", "duck_lift", "flute_pass1", "mug_drink3"]


@pytest.mark.slow
@pytest.mark.parametrize("target", ["dmanus", "dhand"])
@pytest.mark.parametrize("task", TCDM_TASKS)  # one test each: xdist spreads them over the cores
def test_tcdm_pregrasps_transfer_to_robel_hands_into_bundles(tcdm_tree, task, target, tmp_path, shared_cache):
    """5 TCDM task files compiled onto D'Hand / D'Manus: the Adroit pre-grasp is transferred
    (FK -> IK -> clearance refine) into a bundle; every mapped fingertip is within 2 cm of the
    object surface, no penetration deeper than 1 mm (hand-object: none at all)."""
    from task_compiler.bundle.reader import read_bundle
    from task_compiler.bundle.validate import validate
    from task_compiler.pipeline import Cache, compile_task

    res = compile_task(tcdm_tree / "trajectories" / f"{task}.npz", target, tmp_path / "out", Cache(shared_cache))
    b = read_bundle(res.bundle)
    checks = {c.name: c for c in validate(b.path, b.manifest, dict(b.arrays)).checks}
    assert checks["pre-grasp: fingertips near object"].value <= 0.02, (task, checks["pre-grasp: fingertips near object"].message)
    assert checks["pre-grasp: no hand-object contact"].passed, task
    assert checks["pre-grasp: hand-table penetration"].value <= 0.001, task
    assert checks["pre-grasp: hand self-penetration"].value <= 0.001, task


@pytest.mark.slow
def test_cli_retarget_tcdm_task_file(tcdm_tree, tmp_path, capsys):
    f = tcdm_tree / "trajectories" / "spheremedium_lift.npz"
    assert main(["retarget", "--robot", "dmanus", str(f), "-o", str(tmp_path / "pg.npz")]) == 0
    z = np.load(tmp_path / "pg.npz", allow_pickle=False)
    assert z["pregrasp_qpos"].shape == (16,) and str(z["robot"]) == "dmanus"
    assert "fingertip gaps to the object" in capsys.readouterr().out


def test_restricted_unpickler_refuses_code(tmp_path):
    from task_compiler.errors import TaskFileError
    from task_compiler.sources.tcdm import load_tcdm_task

    marker = tmp_path / "pwned"

    class Evil:
        def __reduce__(self):
            import os

            return (os.system, (f"touch {marker}",))

    s0 = np.empty((), dtype=object)
    s0[()] = {"initialized": Evil()}
    np.savez(tmp_path / "evil_task.npz", object_translation=np.zeros((2, 3)), object_orientation=np.tile([1.0, 0, 0, 0], (2, 1)), s_0=s0)
    with pytest.raises(TaskFileError, match="refused by the restricted unpickler"):
        load_tcdm_task(tmp_path / "evil_task.npz")
    assert not marker.exists()


def test_joint_speed_is_limited_between_frames():
    """A target that jumps is followed no faster than the speed limits allow."""
    robot = get_robot("dmanus")
    q = _clip(robot, frames=2)
    q[1] = q[0]
    q[1][robot.joints.index("IFJ2")] = min(q[0][robot.joints.index("IFJ2")] + 1.0, 1.7)
    kp, names = fk_keypoints(robot, q)
    cfg = RetargetConfig(table=False, max_joint_speed=6.0)
    res = Retargeter(robot, source=robot, config=cfg).trajectory(KeypointTrajectory(kp, names, 30.0), q0=q[0])
    step = np.abs(res.qpos[1] - res.qpos[0])
    assert step.max() <= 6.0 / 30.0 + 1e-6
    assert 1 in res.frames_over  # the jump could not be followed in one frame, and that is reported


def test_pregrasp_continuation_when_no_start_meets_the_conditions(monkeypatch):
    """Where every start's refine leaves the hand in the table (targets the hand cannot reach, as
    mug_drink3's Adroit label onto D'Hand under daqp 0.11), best_of_starts continues them with the
    conditions' terms stiffer and keeps the first result that meets them; where a start meets them,
    no continuation runs."""
    import numpy as np

    from task_compiler.retarget import pregrasp as pg

    def result(table_mm, resid_mm):
        return pg.PregraspResult(np.zeros(3), np.full(2, resid_mm / 1000), {"th": 0.01, "ff": 0.01}, 0.006, table_mm / 1000, ("th", "ff"))

    calls = []

    def fake(rt, kp, names, geoms, q0=None, clearance=0.005, refine_only=False, stiff=1.0, **kw):
        calls.append(stiff)
        return result(4.0, 120.0) if stiff == pg.STIFFER[-1] else result(-30.0, 50.0)

    monkeypatch.setattr(pg, "solve_pregrasp", fake)
    monkeypatch.setattr(pg, "_lifted", lambda rt, q0, lift: q0)
    kp = np.zeros((2, 3))
    best = pg.best_of_starts(None, kp, ("a", "b"), ["o"], np.zeros(3), 0.005)
    assert best.violation() == 0.0 and best.table_clearance == 0.004  # the stiffer refine's, despite its larger residual
    assert calls == [1.0] * 5 + list(pg.STIFFER)  # five starts, then the best one's continuation

    calls.clear()
    monkeypatch.setattr(pg, "solve_pregrasp", lambda *a, stiff=1.0, **k: calls.append(stiff) or result(2.0, 80.0))
    assert pg.best_of_starts(None, kp, ("a", "b"), ["o"], np.zeros(3), 0.005).violation() == 0.0
    assert calls == [1.0] * 5  # the five starts as before (none scores < 0.05), no continuation: the best meets the conditions


def test_table_gap_is_mujocos_distance_above_the_table_and_continuous_below():
    """table_gap (the refine's hand-table measure) equals mj_geomDistance for every primitive and
    a mesh held above the table at random orientations, and stays continuous in penetration,
    where MuJoCo's capsule-box distance jumps with the contact feature."""
    import mujoco
    import numpy as np

    from task_compiler.retarget.ik import table_gap

    spec = mujoco.MjSpec()
    spec.worldbody.add_geom(name="table_top", type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.6, 0.6, 0.025], pos=[0, 0, -0.025])
    spec.add_mesh(name="tet", uservert=[0, 0, 0, 0.03, 0, 0, 0, 0.02, 0, 0, 0, 0.04])
    g = mujoco.mjtGeom
    kinds = [(g.mjGEOM_SPHERE, [0.02, 0, 0]), (g.mjGEOM_CAPSULE, [0.01, 0.03, 0]), (g.mjGEOM_CYLINDER, [0.015, 0.02, 0])]
    kinds += [(g.mjGEOM_BOX, [0.01, 0.02, 0.03]), (g.mjGEOM_ELLIPSOID, [0.01, 0.02, 0.03]), (g.mjGEOM_MESH, None)]
    for i, (kind, size) in enumerate(kinds):
        body = spec.worldbody.add_body(name=f"b{i}", mocap=True)
        geom = body.add_geom(name=f"g{i}", type=kind)
        if size is None:
            geom.meshname = "tet"
        else:
            geom.size = size
    m = spec.compile()
    d = mujoco.MjData(m)
    rng = np.random.default_rng(0)
    table, ft = m.geom("table_top").id, np.zeros(6)
    for _ in range(20):
        q = rng.normal(size=(m.nmocap, 4))
        d.mocap_quat[:] = q / np.linalg.norm(q, axis=1, keepdims=True)
        d.mocap_pos[:] = np.c_[rng.uniform(-0.3, 0.3, (m.nmocap, 2)), rng.uniform(0.06, 0.2, m.nmocap)]
        mujoco.mj_kinematics(m, d)
        for i in range(len(kinds)):
            gid = m.geom(f"g{i}").id
            assert abs(table_gap(m, d, gid, table) - mujoco.mj_geomDistance(m, d, gid, table, 1.0, ft)) < 1e-6, m.geom(gid).name

    # into the table: a capsule lowered 1 mm at a time loses 1 mm of gap per step, no jump
    d.mocap_quat[1] = [np.cos(0.3), np.sin(0.3), 0, 0]
    cap = m.geom("g1").id
    gaps = []
    for z in np.arange(0.01, -0.03, -0.001):
        d.mocap_pos[1] = [0, 0, z]
        mujoco.mj_kinematics(m, d)
        gaps.append(table_gap(m, d, cap, table))
    assert np.allclose(np.diff(gaps), -0.001, atol=1e-9)


def test_retargeters_reported_clearance_measures_the_table_by_its_top_face():
    """Retargeter.min_distance (a pre-grasp's min_clearance_m) measures the table with table_gap:
    lowering the hand on its vertical wrist slide into the table drops the clearance by exactly the slide's
    step, with no jump where a finger capsule goes deep."""
    import mujoco
    import numpy as np

    from task_compiler.bundle.scene import TABLE_GEOM
    from task_compiler.retarget.ik import table_gap

    rt = Retargeter(get_robot("adroit"))
    m, d = rt.model, rt.data
    table = m.geom(TABLE_GEOM).id
    d.qpos[rt.qadr] = rt.rest
    mujoco.mj_kinematics(m, d)
    slides = [m.joint(n).id for n in rt.robot.joints if m.joint(n).type == mujoco.mjtJoint.mjJNT_SLIDE]
    lift = max(slides, key=lambda j: abs(d.xaxis[j][2]))  # the wrist's vertical slide (Adroit: ARTy)
    assert abs(d.xaxis[lift][2]) > 0.999
    z = m.jnt_qposadr[lift]
    top = rt.min_distance()
    assert top == pytest.approx(min(table_gap(m, d, h, table) for h in rt.hand_geoms))
    ft = np.zeros(6)
    if top > 0:
        assert top == pytest.approx(min(mujoco.mj_geomDistance(m, d, h, table, 1.0, ft) for h in rt.hand_geoms), abs=1e-6)
    down = -np.sign(d.xaxis[lift][2])
    d.qpos[z] += down * (top - 0.01)  # start 1 cm over the table
    step, gaps = 0.002, []
    for _ in range(30):  # 6 cm down
        d.qpos[z] += down * step
        mujoco.mj_kinematics(m, d)
        gaps.append(rt.min_distance())
    assert gaps[-1] < -0.04
    assert np.allclose(np.diff(gaps), -step * abs(d.xaxis[lift][2]), atol=1e-9)


@pytest.mark.slow
def test_the_pregrasp_refines_shortcuts_change_no_bit(tcdm_tree, tmp_path, monkeypatch):
    """The refine measures only the geom pairs whose bounding spheres come within the clearance and
    searches a fingertip's nearest object geom (of the mug's several) by those spheres: with the
    shortcuts off (an infinite slack keeps every pair and every geom), the transferred pre-grasp is
    the same to the bit (each refine cut to 40 evaluations of its Jacobian, for time)."""
    from scipy.optimize import least_squares

    from task_compiler.bundle.reader import read_bundle
    from task_compiler.pipeline import Cache, compile_task
    from task_compiler.retarget import pregrasp

    monkeypatch.setattr(pregrasp, "least_squares", lambda *a, **k: least_squares(*a, **{**k, "max_nfev": 40}))
    f = tcdm_tree / "trajectories" / "mug_drink3.npz"
    fast = read_bundle(compile_task(f, "dmanus", tmp_path / "a", Cache(tmp_path / "cache-a")).bundle)
    monkeypatch.setattr(pregrasp, "SPHERE_SLACK", np.inf)
    full = read_bundle(compile_task(f, "dmanus", tmp_path / "b", Cache(tmp_path / "cache-b")).bundle)
    assert fast.arrays["pregrasp_qpos"].tobytes() == full.arrays["pregrasp_qpos"].tobytes()
