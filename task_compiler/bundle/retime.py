"""The reference retimed for the arm the wrist stands for (``[control] retime``, ``compile --retime``;
in the TCDM profile with ``--wrist-arm``).

A recorded or authored track may move its object faster than the arm can carry the hand: TCDM's
lift tracks start at 0.91-1.07 m/s from rest, where the Panda's flange moves at 0.62 m/s and the
UR5's at 0.90 m/s (``robots/wrist.py``). A policy trained on the floating wrist then moves faster
than the arm (``playback``), and one trained within the arm's speed falls behind its track from
the first step. Retimed, the object follows the same path and the same orientations, only slower
where it has to be:

- its speed along the path over the wrist's speed (``speed``) plus its turning rate over the
  wrist's turning rate (``turn``) at most ``SPEED_SHARE``: the two share the wrist's budget
  (``robots/wrist.WristLimits.rates``), the rest is the hand's lag behind its servo targets;
- from rest, its speed at most sqrt(2 g s) after a path length s: an acceleration of 1 g, the
  most a grasp that holds the object's weight with a safety factor of 2 can give it by friction;
- never faster than the track itself: a frame the limits do not touch keeps its time.

Each segment between two frames gets the longer of its own duration and its length over the
speed allowed along it (integrated over ``SUBSTEPS`` pieces) plus its rotation over the turning
rate;
every per-frame array is then sampled at the control rate along the new times (positions and
joint values linearly, orientations by slerp). A track within the limits is returned unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: the share of the wrist's budget (its speed and turning rate together) the object may use
SPEED_SHARE = 0.8
#: the acceleration from rest [m/s^2]: 1 g
START_ACCEL = 9.81
#: pieces per segment for the speed-limited duration
SUBSTEPS = 16


def key_config() -> dict[str, float]:
    """The retiming's constants, as a bundle's build key records them."""
    return {"speed_share": SPEED_SHARE, "start_accel": START_ACCEL, "substeps": SUBSTEPS, "twist": "shared"}


@dataclass(frozen=True)
class Retimed:
    """The new frame times as fractional indices into the old frames, and what changed."""

    index: np.ndarray  # (M,) the old frame (fractional) each new frame samples
    frames: tuple[int, int]  # (old, new) frame counts
    peak_speed: tuple[float, float]  # the object's largest speed [m/s], old and new
    changed: bool

    def note(self) -> str:
        old, new = self.frames
        speeds = f"the object's peak speed {self.peak_speed[0]:.2f} -> {self.peak_speed[1]:.2f} m/s"
        return f"reference retimed for the arm: {old} -> {new} frames, {speeds} (its speed and turning together at most {SPEED_SHARE:g} of the wrist's budget, from rest at 1 g)"


def plan(position: np.ndarray, quaternion: np.ndarray, dt: float, speed: float, turn: float) -> Retimed:
    """The retiming of a track (positions (N, 3) [m], unit quaternions (N, 4) wxyz, one per control
    step ``dt``) for a wrist that moves at ``speed`` [m/s] or turns at ``turn`` [rad/s], the two
    from one budget (``WristLimits.rates``)."""
    from task_compiler.quat import angle as quat_angle

    pos = np.asarray(position, dtype=float)
    n = len(pos)
    seg = np.linalg.norm(np.diff(pos, axis=0), axis=1)
    rot = np.asarray(quat_angle(np.asarray(quaternion[:-1], dtype=float), np.asarray(quaternion[1:], dtype=float)), dtype=float).reshape(-1)
    start = np.concatenate([[0.0], np.cumsum(seg)])[:-1]  # path length at each segment's start
    v_cap, w_cap = SPEED_SHARE * speed, SPEED_SHARE * turn
    # each segment in SUBSTEPS pieces: a piece's time is the longer of its share of the segment's
    # own duration and its length over the speed allowed there plus its rotation over the turning
    # rate (one budget: v / v_cap + w / w_cap <= 1 over the piece)
    piece = np.full((n - 1, SUBSTEPS), dt / SUBSTEPS)
    for k in range(n - 1):
        s = start[k] + (np.arange(SUBSTEPS) + 0.5) * seg[k] / SUBSTEPS
        v = np.minimum(v_cap, np.sqrt(2.0 * START_ACCEL * s))
        need = (seg[k] / SUBSTEPS / v if seg[k] > 0 else 0.0) + rot[k] / SUBSTEPS / w_cap
        piece[k] = np.maximum(piece[k], need)
    old_peak = float(seg.max() / dt) if n > 1 else 0.0
    if np.allclose(piece, dt / SUBSTEPS, rtol=0, atol=1e-15):
        return Retimed(np.arange(n, dtype=float), (n, n), (old_peak, old_peak), False)
    times = np.concatenate([[0.0], np.cumsum(piece.reshape(-1))])
    at = np.concatenate([[0.0], (np.arange((n - 1) * SUBSTEPS) + 1.0) / SUBSTEPS])  # the old frame index at each piece's end
    m = int(np.ceil(times[-1] / dt - 1e-9)) + 1
    new_t = np.minimum(np.arange(m) * dt, times[-1])  # the last new frame is the track's last
    index = np.interp(new_t, times, at)
    new_pos = sample(pos, index)
    new_peak = float(np.linalg.norm(np.diff(new_pos, axis=0), axis=1).max() / dt) if m > 1 else 0.0
    return Retimed(index, (n, m), (old_peak, new_peak), True)


def sample(values: np.ndarray, index: np.ndarray) -> np.ndarray:
    """A per-frame array (N, ...) at fractional frame indices: linear between neighbours."""
    v = np.asarray(values, dtype=float)
    lo = np.clip(np.floor(index).astype(int), 0, len(v) - 1)
    hi = np.minimum(lo + 1, len(v) - 1)
    w = (index - lo).reshape((-1,) + (1,) * (v.ndim - 1))
    return (1.0 - w) * v[lo] + w * v[hi]


def sample_quaternions(quat: np.ndarray, index: np.ndarray) -> np.ndarray:
    """Unit quaternions (N, 4) wxyz at fractional frame indices: slerp between neighbours, each
    keeping the stored sign of the frame it starts from."""
    from scipy.spatial.transform import Rotation, Slerp

    q = np.asarray(quat, dtype=float)
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    rots = Rotation.from_quat(q[:, [1, 2, 3, 0]])
    out = Slerp(np.arange(len(q), dtype=float), rots)(np.clip(index, 0, len(q) - 1)).as_quat()[:, [3, 0, 1, 2]]
    lo = np.clip(np.floor(index).astype(int), 0, len(q) - 1)
    flip = np.sum(out * q[lo], axis=1) < 0
    out[flip] *= -1
    return out


def resample(arrays: dict[str, np.ndarray], plan: Retimed, per_frame: tuple[str, ...], dt: float) -> None:
    """A bundle's reference arrays along the plan's new frames, in place: each of ``per_frame``
    present linearly, ``object_quat`` by slerp, ``time`` rebuilt at the control step ``dt``."""
    for name in per_frame:
        if name in arrays:
            arrays[name] = sample(arrays[name], plan.index)
    arrays["object_quat"] = sample_quaternions(arrays["object_quat"], plan.index)
    arrays["time"] = np.arange(len(plan.index)) * dt
