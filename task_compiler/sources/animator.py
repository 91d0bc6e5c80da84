"""Animator keyframes: object poses at a few times, interpolated to the control rate.

Format (inside a task file, see docs/task-format.md)::

    [trajectory]
    position_interpolation = "pchip"     # "pchip" (monotone cubic: holds stay flat, no overshoot)
                                         # | "cubic" (clamped spline, C2, may overshoot) | "linear"
    orientation_interpolation = "slerp"  # "slerp" | "spline" (scipy RotationSpline, C2)

    [[trajectory.keyframes]]
    t = 0.0                          # [s], strictly increasing, first must be 0
    position = [0.0, 0.0, 0.105]     # [m], task frame (table top z = 0)
    euler = [0.0, 0.0, 90.0]         # [deg], extrinsic x-y-z; or quat = [w, x, y, z]

    [pregrasp.joints]                # labelled pre-grasp, robot joint values by name
    ARTx = 0.01
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from task_compiler.errors import TaskFileError
from task_compiler.quat import rotation as quat_rotation
from task_compiler.quat import wxyz as quat_wxyz
from task_compiler.sources import Source
from task_compiler.types import RESTING_TOLERANCE, Demonstration, ObjectTrajectory, SourceFile, TaskSpec

if TYPE_CHECKING:  # scipy is imported where it is used: keys and a cached compile do not load it
    from scipy.spatial.transform import Rotation

log = logging.getLogger(__name__)

POSITION_MODES = ("pchip", "cubic", "linear")
ORIENTATION_MODES = ("slerp", "spline")
#: |q| within this of 1 is normalised with a warning; beyond it, refused.
QUAT_NORM_TOLERANCE = 0.05


def _vec(kf: dict[str, Any], key: str, n: int, where: str, path) -> np.ndarray:
    v = kf.get(key)
    if not isinstance(v, (list, tuple)) or len(v) != n:
        example = {"quat": "[1.0, 0.0, 0.0, 0.0] (w, x, y, z: the identity)", "euler": "[0.0, 0.0, 90.0] (degrees)", "position": "[0.0, 0.0, 0.05] (m)"}.get(key, f"[{', '.join(['0.0'] * n)}]")
        raise TaskFileError(f"{where}: '{key}' must be a list of {n} numbers, got {v!r}", where=path, fix=f"write {key} = {example}")
    try:
        arr = np.asarray(v, dtype=float)
    except (TypeError, ValueError):
        raise TaskFileError(f"{where}: '{key}' has a non-number in {v!r}", where=path, fix="use plain numbers") from None
    if not np.all(np.isfinite(arr)):
        raise TaskFileError(f"{where}: '{key}' = {v!r} is not finite", where=path, fix="replace nan/inf with finite values")
    return arr


#: the longest authored task [s]: TCDM's longest episode is 3.7 s; a keyframe at 1e9 s would
#: otherwise allocate 2.5e10 frames
MAX_DURATION = 600.0


def parse_keyframes(spec: TaskSpec) -> tuple[np.ndarray, np.ndarray, Rotation, str, str]:
    """Check the keyframes; returns times (K,), positions (K, 3), rotations (K), modes."""
    from scipy.spatial.transform import Rotation

    path = spec.path
    traj = spec.config.trajectory
    if not isinstance(traj, dict):
        raise TaskFileError("missing [trajectory] section", where=path, fix="add [trajectory] with [[trajectory.keyframes]] entries")
    pos_mode = str(traj.get("position_interpolation", "pchip"))
    rot_mode = str(traj.get("orientation_interpolation", "slerp"))
    if pos_mode not in POSITION_MODES:
        raise TaskFileError(f"position_interpolation '{pos_mode}' unknown", where=path, fix=f"known: {', '.join(POSITION_MODES)}")
    if rot_mode not in ORIENTATION_MODES:
        raise TaskFileError(f"orientation_interpolation '{rot_mode}' unknown", where=path, fix=f"known: {', '.join(ORIENTATION_MODES)}")
    kfs = traj.get("keyframes")
    if not isinstance(kfs, list) or len(kfs) < 2:
        raise TaskFileError("trajectory needs at least 2 keyframes", where=path, fix="add [[trajectory.keyframes]] entries with t, position and euler or quat")
    times, positions, quats = [], [], []
    for i, kf in enumerate(kfs):
        where = f"keyframe {i}"
        if not isinstance(kf, dict):
            raise TaskFileError(f"{where} is not a table", where=path, fix="write each as [[trajectory.keyframes]]")
        t = kf.get("t")
        if isinstance(t, bool) or not isinstance(t, (int, float)) or not math.isfinite(t):
            raise TaskFileError(f"{where}: t = {t!r} is not a finite number", where=path, fix="give the time in seconds, e.g. t = 0.5")
        times.append(float(t))
        positions.append(_vec(kf, "position", 3, where, path))
        has_q, has_e = "quat" in kf, "euler" in kf
        if has_q and has_e:
            raise TaskFileError(f"{where} gives both quat and euler", where=path, fix="keep one of them")
        if has_q:
            q = _vec(kf, "quat", 4, where, path)
            norm = float(np.linalg.norm(q))
            if abs(norm - 1.0) > QUAT_NORM_TOLERANCE:
                raise TaskFileError(
                    f"{where}: quat {kf['quat']} has norm {norm:.3f}, not a unit quaternion",
                    where=path,
                    fix="give a unit quaternion [w, x, y, z] or use euler = [x, y, z] degrees",
                )
            if abs(norm - 1.0) > 1e-9:
                log.warning("%s: %s quat norm %.4f normalised to 1", path, where, norm)
            quats.append(q / norm)
        elif has_e:
            e = _vec(kf, "euler", 3, where, path)
            xyzw = Rotation.from_euler("xyz", e, degrees=True).as_quat()
            quats.append(np.array([xyzw[3], xyzw[0], xyzw[1], xyzw[2]]))
        else:
            quats.append(np.array([1.0, 0.0, 0.0, 0.0]))
    t_arr = np.asarray(times)
    if t_arr[0] != 0.0:
        raise TaskFileError(f"keyframe 0 has t = {t_arr[0]}, must be 0", where=path, fix="start the keyframes at t = 0")
    bad = np.nonzero(np.diff(t_arr) <= 0)[0]
    if bad.size:
        i = int(bad[0]) + 1
        raise TaskFileError(
            f"keyframe times not strictly increasing: keyframe {i} t = {t_arr[i]} <= keyframe {i - 1} t = {t_arr[i - 1]}",
            where=path,
            fix="sort the keyframes by time and remove duplicates",
        )
    if t_arr[-1] > MAX_DURATION:
        raise TaskFileError(f"the last keyframe is at t = {t_arr[-1]:g} s; a task lasts at most {MAX_DURATION:g} s", where=path, fix="check the keyframe times (seconds, not frames or milliseconds)")
    q = np.asarray(quats)
    rot = quat_rotation(q)
    return t_arr, np.asarray(positions), rot, pos_mode, rot_mode


def interpolate(times: np.ndarray, positions: np.ndarray, rotations: Rotation, dt: float, pos_mode: str, rot_mode: str) -> ObjectTrajectory:
    """Resample keyframes at the control period dt [s] (frames at 0, dt, 2 dt, ... <= last keyframe)."""
    from scipy.interpolate import CubicSpline, PchipInterpolator, interp1d
    from scipy.spatial.transform import RotationSpline, Slerp

    n = int(math.floor(times[-1] / dt + 1e-9)) + 1
    t = np.arange(n) * dt
    if pos_mode == "pchip":
        pos = PchipInterpolator(times, positions, axis=0)(t)
    elif pos_mode == "cubic":
        pos = CubicSpline(times, positions, axis=0, bc_type="clamped")(t)
    else:
        pos = interp1d(times, positions, axis=0)(t)
    if rot_mode == "spline" and len(times) >= 3:
        r = RotationSpline(times, rotations)(t)
    else:
        r = Slerp(times, rotations)(t)
    quat = quat_wxyz(r)
    quat = make_sign_continuous(quat)
    return ObjectTrajectory(time=t, position=pos, quaternion=quat)


def resample_track(t_src: np.ndarray, positions: np.ndarray, quats: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A recorded track (times, positions, wxyz quaternions) at the control period dt: positions by
    cubic spline (linear for two samples), orientations by SLERP, sign-continuous; frames at
    0, dt, ... <= t_src[-1]. Returns (t, positions, quaternions)."""
    from scipy.interpolate import CubicSpline, interp1d
    from scipy.spatial.transform import Slerp

    n = int(math.floor(t_src[-1] / dt + 1e-9)) + 1
    t = np.arange(n) * dt
    if len(t_src) > 2:
        pos = CubicSpline(t_src, positions, axis=0)(t)
    else:
        pos = interp1d(t_src, positions, axis=0)(t)
    q = quat_wxyz(Slerp(t_src, quat_rotation(quats))(t))
    return t, pos, make_sign_continuous(q / np.linalg.norm(q, axis=1, keepdims=True))


#: A recorded object "moves" while its tracked frame moves faster than this [m/s] or turns faster [rad/s].
MOTION_SPEED = 0.01
MOTION_TURN = 0.05


def motion_end(positions: np.ndarray, quats: np.ndarray, dt: float, contact: int, start: int, max_seconds: float | None = None) -> int:
    """The last frame of a recorded manipulation: one past the object's last motion (at least one
    past the first ``contact``), capped at ``max_seconds`` after ``start``."""
    from task_compiler.quat import angle

    speed = np.linalg.norm(np.diff(positions, axis=0), axis=1) / dt
    turn = angle(quats[1:], quats[:-1]) / dt
    moving = np.nonzero((speed > MOTION_SPEED) | (turn > MOTION_TURN))[0]
    end = int(moving[-1]) + 1 if len(moving) else len(positions) - 1
    end = max(end, contact + 1)
    if max_seconds:
        end = min(end, start + int(round(max_seconds / dt)))
    return end


def make_sign_continuous(quat: np.ndarray) -> np.ndarray:
    """Flip quaternions (N, 4) so consecutive ones have a non-negative dot product; first has w >= 0."""
    q = np.array(quat, dtype=float, copy=True)
    if q[0, 0] < 0:
        q[0] = -q[0]
    for i in range(1, len(q)):
        if np.dot(q[i], q[i - 1]) < 0:
            q[i] = -q[i]
    return q


def parse_fingertips(spec: TaskSpec) -> dict[str, tuple[float, float, float]] | None:
    """[pregrasp.fingertips]: MANO finger -> [x, y, z] in the object's start frame [m]."""
    from task_compiler.robots.spec import MANO_FINGERS

    pre = spec.pregrasp
    tips = pre.get("fingertips") if isinstance(pre, dict) else None
    if tips is None:
        return None
    if not isinstance(tips, dict) or not tips:
        raise TaskFileError("[pregrasp.fingertips] must map MANO fingers to [x, y, z]", where=spec.path, fix="e.g. thumb = [0.0, -0.05, 0.0]")
    out = {}
    for finger, v in tips.items():
        if finger not in MANO_FINGERS:
            raise TaskFileError(f"pre-grasp fingertip '{finger}' is not a MANO finger", where=spec.path, fix=f"known: {', '.join(MANO_FINGERS)}")
        out[finger] = tuple(_vec({"v": v}, "v", 3, f"pre-grasp fingertip {finger}", spec.path).tolist())
    if "thumb" not in out:
        raise TaskFileError("pre-grasp fingertips need the thumb", where=spec.path, fix="add thumb = [x, y, z]")
    return out


def parse_pregrasp(spec: TaskSpec) -> dict[str, float] | None:
    pre = spec.pregrasp
    if pre is None:
        return None
    joints = pre.get("joints") if isinstance(pre, dict) else None
    if joints is None and isinstance(pre, dict) and "fingertips" in pre:
        return None
    if not isinstance(joints, dict) or not joints:
        raise TaskFileError("[pregrasp] needs [pregrasp.joints] (joint values by name) or [pregrasp.fingertips] (targets)", where=spec.path, fix="add e.g. ARTx = 0.0 under [pregrasp.joints]")
    if "fingertips" in pre:
        raise TaskFileError("[pregrasp] gives both joints and fingertips", where=spec.path, fix="keep one of them")
    out = {}
    for name, v in joints.items():
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise TaskFileError(f"pre-grasp joint {name} = {v!r} is not a finite number", where=spec.path, fix="give the joint value in rad (hinge) or m (slide)")
        out[str(name)] = float(v)
    return out


def load(spec: TaskSpec) -> Demonstration:
    """Read the animator source of a task file."""
    times, positions, rotations, pos_mode, rot_mode = parse_keyframes(spec)
    traj = interpolate(times, positions, rotations, spec.control.control_dt, pos_mode, rot_mode)
    return Demonstration(
        task_id=str(spec.task_id),
        trajectory=traj,
        robot=spec.robot,
        pregrasp_joints=parse_pregrasp(spec),
        pregrasp_fingertips=parse_fingertips(spec),
        sources=(SourceFile(path=spec.path.name, sha256=spec.sha256, licence=spec.licence, role="animator keyframes and pre-grasp label"),),
        source_kind="animator",
        notes=(f"{len(times)} keyframes, {pos_mode} positions, {rot_mode} orientations",),
    )


def check_resting(traj: ObjectTrajectory, vertices: np.ndarray, path, tol: float = RESTING_TOLERANCE["animator"]) -> None:
    """Refuse a trajectory whose object does not start resting on the table (bottom at z = 0).

    vertices: (V, 3) object mesh in the object frame [m].
    """

    q = traj.quaternion[0]
    rot = quat_rotation(q)
    z = rot.apply(vertices)[:, 2] + traj.position[0, 2]
    bottom = float(z.min())
    if abs(bottom) > tol:
        fixed = traj.position[0, 2] - bottom
        raise TaskFileError(
            f"object does not start resting on the table: its lowest point is at z = {bottom * 1000:.1f} mm at t = 0 (tolerance {tol * 1000:.0f} mm)",
            where=path,
            fix=f"set keyframe 0 position z to {fixed:.4f}",
        )


@dataclass(frozen=True)
class AnimatorConfig:
    """An animator task file's [trajectory] table (keyframes and interpolation; module docstring)."""

    trajectory: dict[str, Any] | None


def _from_file(raw: dict[str, Any], path) -> AnimatorConfig:
    return AnimatorConfig(raw.get("trajectory"))


def _key_config(spec: TaskSpec, obj) -> dict[str, Any]:
    return {"robot": spec.robot, "trajectory": spec.config.trajectory, "pregrasp": spec.pregrasp, "licence": spec.licence}


SOURCE = Source("animator", 1, ("numpy", "scipy"), load, _key_config, from_file=_from_file)
