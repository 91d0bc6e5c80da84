"""Keypoint trajectories: the file format and the name mapping between hands.

Keypoint file (``.npz``, loaded with allow_pickle=False)::

    keypoints  (N, K, 3) float   positions [m], world (task) frame
    names      (K,) str          e.g. MANO's "wrist", "thumb_knuckle", ..., "pinky_tip"
    fps        ()  float         frames per second

Names are ``wrist`` and ``<finger>_<part>``; fingers are MANO's (thumb, index, middle, ring,
pinky) or a robot's own (e.g. ``ff_tip``), parts knuckle, middle, distal, tip (MANO's MCP,
PIP, DIP joints and the fingertip).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from task_compiler.errors import TaskCompilerError
from task_compiler.robots.spec import MANO_FINGERS, MANO_KEYPOINTS, PARTS, RobotSpec  # noqa: F401 - MANO_KEYPOINTS: the module's API


class KeypointError(TaskCompilerError):
    """A keypoint input is malformed."""


@dataclass(frozen=True)
class KeypointTrajectory:
    keypoints: np.ndarray  # (N, K, 3) [m]
    names: tuple[str, ...]
    fps: float

    def __post_init__(self) -> None:
        k = self.keypoints
        if k.ndim != 3 or k.shape[2] != 3 or k.shape[1] != len(self.names) or k.shape[0] < 1:
            raise KeypointError(f"keypoints have shape {k.shape}, expected (N, {len(self.names)}, 3) for {len(self.names)} names", fix="give keypoints as (frames, keypoints, 3)")
        bad = np.argwhere(~np.isfinite(k))
        if len(bad):
            f, j, _ = bad[0]
            raise KeypointError(f"keypoint '{self.names[j]}' is not finite at frame {f}", fix="fill or drop frames with missing keypoints")
        if len(set(self.names)) != len(self.names):
            raise KeypointError("keypoint names repeat", fix="give each keypoint once")
        if not (np.isfinite(self.fps) and self.fps > 0):
            raise KeypointError(f"fps {self.fps} is not positive", fix="give the frame rate")

    def __len__(self) -> int:
        return int(self.keypoints.shape[0])


def load_keypoints(path: str | Path) -> KeypointTrajectory:
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            missing = [k for k in ("keypoints", "names", "fps") if k not in z.files]
            if missing:
                raise KeypointError(f"keypoint file lacks '{missing[0]}'", where=path, fix="save keypoints, names and fps (docs: retarget/keypoints.py)")
            traj = KeypointTrajectory(np.asarray(z["keypoints"], dtype=float), tuple(str(n) for n in z["names"]), float(z["fps"]))
    except (OSError, ValueError) as e:
        if isinstance(e, KeypointError):
            raise
        raise KeypointError(f"cannot read keypoint file ({e})", where=path, fix="write it with numpy.savez") from None
    except KeypointError as e:
        raise KeypointError(e.what, where=path, fix=e.fix) from None
    return traj


def save_keypoints(path: str | Path, traj: KeypointTrajectory) -> None:
    np.savez(path, keypoints=traj.keypoints, names=np.array(traj.names), fps=np.float64(traj.fps))


def to_mano_names(names: tuple[str, ...], source: RobotSpec | None) -> dict[str, str]:
    """Input keypoint name -> MANO name (identity for MANO input; via the source robot's finger map)."""
    if source is None:
        return {n: n for n in names if n in MANO_KEYPOINTS}
    inv = {rf: mf for mf, rf in source.finger_map.items()}
    out = {}
    for n in names:
        if n == "wrist":
            out[n] = n
            continue
        finger, _, part = n.rpartition("_")
        if finger in inv and part in PARTS:
            out[n] = f"{inv[finger]}_{part}"
    return out


def robot_keypoint_positions(robot: RobotSpec, model, data) -> np.ndarray:
    """(K, 3) world positions of the robot's keypoints (after forward kinematics)."""
    out = np.zeros((len(robot.keypoints), 3))
    for i, (_, kind, element) in enumerate(robot.keypoints):
        out[i] = getattr(data, kind)(element).xpos
    return out


def hand_length(robot: RobotSpec, model, data) -> float:
    """Mean wrist-to-mapped-fingertip distance at the current pose [m]."""
    names = [k[0] for k in robot.keypoints]
    pos = robot_keypoint_positions(robot, model, data)
    wrist = pos[names.index("wrist")] if "wrist" in names else data.body(robot.root_body).xpos
    tips = [pos[names.index(f"{f}_tip")] for f in robot.finger_map.values() if f"{f}_tip" in names]
    return float(np.mean([np.linalg.norm(t - wrist) for t in tips]))
