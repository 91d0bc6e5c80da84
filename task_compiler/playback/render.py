"""Pictures of a playback: the composed scene at the start, then frames of the replay."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np


def render_replay(pb, path: Path, frames: int = 5, size: tuple[int, int] = (360, 270)) -> Path:
    """``frames`` pictures of the replay side by side (the first at its start, the last at the
    episode's end: the stop after it is not drawn), from one free
    camera that keeps the arm's base and the hand's track in view."""
    from task_compiler.runtime.render import _renderer, save_png
    from task_compiler.train.diagnose import _label

    c = pb.composed
    model = c.model
    data = mujoco.MjData(model)
    qpos = pb.report.qpos
    end = pb.lead_steps + len(pb.solved.q) - 1  # the episode's last state (the stop after it not drawn)
    steps = sorted({int(s) for s in np.linspace(0, min(end, len(qpos) - 1), frames)})
    track = pb.rollout.reached[:, :3, 3]
    base = np.array(c.base.as_list()[:3])
    pts = np.vstack([track, base[None]])
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.lookat[:] = (pts.min(axis=0) + pts.max(axis=0)) / 2 + np.array([0.0, 0.0, 0.1])
    side = track.mean(axis=0)[:2] - base[:2]
    cam.azimuth = float(np.degrees(np.arctan2(side[1], side[0]))) + 90.0  # across the arm's reach
    cam.elevation = -25.0
    cam.distance = max(1.0, 1.5 * float(np.linalg.norm(pts.max(axis=0) - pts.min(axis=0))) + 0.5)
    model.vis.map.znear = min(float(model.vis.map.znear), 0.05 * cam.distance / model.stat.extent)
    r = _renderer(model, *size)
    pics = []
    for s in steps:
        data.qpos[:] = qpos[s]
        mujoco.mj_forward(model, data)
        r.update_scene(data, camera=cam)
        e = s - pb.lead_steps  # the episode's step
        label = "start" if s == 0 else ("lead-in" if e <= 0 else (f"step {e} (approach)" if e <= pb.rollout.approach_steps else f"step {e}"))
        pics.append(_label(r.render().copy(), label))
    r.close()
    return save_png(np.concatenate(pics, axis=1), Path(path))
