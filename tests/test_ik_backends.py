"""IK backends (retarget/backends.py): pink and placo solve the problem mink solves, on the robot's
kinematic URDF (robots/kinematic_urdf.py), whose forward kinematics is MuJoCo's; mimic couplings
hold in all three; pre-grasps, which must avoid the object, refuse a backend without collisions."""

from __future__ import annotations

import numpy as np
import pytest

from task_compiler.errors import TaskCompilerError
from task_compiler.retarget.ik import RetargetConfig, Retargeter, fk_keypoints
from task_compiler.retarget.keypoints import KeypointTrajectory
from task_compiler.robots import get_robot

pin = pytest.importorskip("pinocchio", reason="the 'ik' extra (pin-pink, placo) is not installed")
pytest.importorskip("pink", reason="the 'ik' extra is not installed")
pytest.importorskip("placo", reason="the 'ik' extra is not installed")


@pytest.fixture()
def hands(reference_data, monkeypatch):
    root = reference_data / "urdf_hands"
    if not root.is_dir():
        pytest.skip("reference data lacks urdf_hands/")
    monkeypatch.setenv("HANDS_ROOT", str(root))
    return root


def _clip(robot, frames: int, seed: int) -> np.ndarray:
    from scipy.interpolate import CubicSpline

    m = robot.build().compile()
    lo, hi = m.jnt_range[[m.joint(n).id for n in robot.joints]].T
    keys = np.random.default_rng(seed).uniform(lo + 0.2 * (hi - lo), hi - 0.2 * (hi - lo), size=(4, robot.nq))
    return CubicSpline(np.linspace(0, frames - 1, 4), keys, axis=0)(np.arange(frames))


def _fk_agrees(robot) -> float:
    from task_compiler.robots.kinematic_urdf import kinematic_urdf

    ku = kinematic_urdf(robot)
    model = pin.buildModelFromXML(ku.text)
    data = model.createData()
    q = _clip(robot, 8, 3)
    kp, names = fk_keypoints(robot, q)
    worst = 0.0
    for qi, ki in zip(q, kp):
        qp = pin.neutral(model)
        for n, v in zip(robot.joints, qi):
            qp[model.joints[model.getJointId(n)].idx_q] = v
        for a, b, mult, off in ku.couplings:
            qp[model.joints[model.getJointId(a)].idx_q] = mult * qp[model.joints[model.getJointId(b)].idx_q] + off
        pin.framesForwardKinematics(model, data, qp)
        for i, name in enumerate(names):
            worst = max(worst, float(np.linalg.norm(data.oMf[model.getFrameId(ku.frames[name])].translation - ki[i])))
    return worst


@pytest.mark.parametrize("name", ["adroit", "dmanus"])
def test_kinematic_urdf_has_mujocos_kinematics(name):
    assert _fk_agrees(get_robot(name)) < 1e-12


@pytest.mark.slow
def test_kinematic_urdf_of_urdf_hands(hands):
    for name in ("leap", "allegro", "inspire"):
        assert _fk_agrees(get_robot(name)) < 1e-12, name


def _solve_all(robot, frames: int = 24):
    q = _clip(robot, frames, 0)
    kp, names = fk_keypoints(robot, q)
    out = {}
    for ik in ("mink", "pink", "placo"):
        rt = Retargeter(robot, source=robot, config=RetargetConfig(table=False, ik=ik))
        out[ik] = (rt, rt.trajectory(KeypointTrajectory(kp, names, 30.0), q0=q[0]))
    return out


def _tips(rt, qpos: np.ndarray) -> np.ndarray:
    kp, names = fk_keypoints(rt.robot, qpos)
    tips = [names.index(k[0]) for k in rt.robot.keypoints if k[0].endswith("_tip")]
    return kp[:, tips]


def _check_backends(robot) -> None:
    out = _solve_all(robot)
    ref_rt, ref = out["mink"]
    m = ref_rt.model
    lo, hi = m.jnt_range[[m.joint(n).id for n in robot.joints]].T
    for ik, (rt, res) in out.items():
        assert res.report()["ik"] == ik
        assert np.median(res.residuals) < 1e-3 and not len(res.frames_over), (ik, res.report_line())
        assert np.all(res.qpos >= lo - 1e-9) and np.all(res.qpos <= hi + 1e-9), f"{ik} leaves a joint range"
        gap = np.linalg.norm(_tips(rt, res.qpos) - _tips(ref_rt, ref.qpos), axis=-1)
        assert np.median(gap) <= 5e-4, f"{ik} vs mink: median fingertip difference {np.median(gap) * 1000:.3f} mm"
    # pink is mink's problem on pinocchio: the same QP, the same answer
    assert np.abs(out["pink"][1].qpos - ref.qpos).max() < 1e-8


def test_backends_agree_on_dmanus():
    _check_backends(get_robot("dmanus"))


@pytest.mark.slow
def test_backends_agree_and_hold_couplings_on_inspire(hands):
    robot = get_robot("inspire")
    _check_backends(robot)
    rt = Retargeter(robot, source=robot, config=RetargetConfig(table=False, ik="mink"))
    assert len(rt.couplings) == 6  # the URDF's six mimic joints


def test_backend_without_collisions_refuses_a_pregrasp(tmp_path):
    from task_compiler.retarget.run import retarget_input

    (tmp_path / "b").mkdir()
    (tmp_path / "b" / "manifest.json").write_text("{}")
    with pytest.raises(TaskCompilerError, match="only mink avoids collisions"):
        retarget_input(tmp_path / "b", get_robot("dmanus"), ik="pink")
    with pytest.raises(TaskCompilerError, match="cannot keep the hand clear of the object"):
        Retargeter(get_robot("dmanus"), config=RetargetConfig(ik="placo"), avoid=("table_top",))


def test_unknown_backend_says_which_exist():
    with pytest.raises(TaskCompilerError, match="mink | pink | placo"):
        Retargeter(get_robot("dmanus"), config=RetargetConfig(ik="ikpy"))


def test_cli_retarget_with_placo(tmp_path):
    from task_compiler.cli import main

    robot = get_robot("dmanus")
    q = _clip(robot, 10, 1)
    kp, names = fk_keypoints(robot, q)
    np.savez(tmp_path / "kp.npz", keypoints=kp, names=np.array(names), fps=30.0)
    assert main(["retarget", str(tmp_path / "kp.npz"), "--robot", "dmanus", "--source", "dmanus", "--ik", "placo", "-o", str(tmp_path / "out.npz")]) == 0
    import json

    rep = json.loads((tmp_path / "out.json").read_text())
    assert rep["ik"] == "placo" and rep["median_m"] < 1e-3 and "table_clearance_min_m" in rep


@pytest.mark.parametrize("ik", ["pink", "placo"])
def test_a_backend_retargets_one_input_after_another(ik):
    robot = get_robot("dmanus")
    rt = Retargeter(robot, source=robot, config=RetargetConfig(table=False, ik=ik))
    for seed in (0, 1):
        q = _clip(robot, 24, seed)
        kp, names = fk_keypoints(robot, q)
        res = rt.trajectory(KeypointTrajectory(kp, names, 30.0), q0=q[0])
        assert np.median(res.residuals) < 1e-3 and not len(res.frames_over), (seed, res.report_line())
