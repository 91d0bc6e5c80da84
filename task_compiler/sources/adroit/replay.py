"""An episode replayed in the suite's own physics (the stored observations are not ground truth), and the manipulation window cut from it at the control rate."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from task_compiler.errors import TaskFileError
from task_compiler.sources.adroit.readers import Episode
from task_compiler.sources.adroit.suite import FRAME_SKIP, SUITES, Suite, subtree_geoms, suite_model


@dataclass(frozen=True)
class Replay:
    """An episode replayed in physics: state at each control step 0..T (T + 1 rows).

    qpos: (T+1, nq) full scene qpos (joint_names order); object_pos/quat: the tracked frame
    (world = task frame); contact: hand-object touch (distance <= 0) at each step; measure: the success
    measure at each step; obs_error: |stored observation - replay| over the hand joints
    (median, max) or None.
    """

    episode: Episode
    dt: float
    joint_names: tuple[str, ...]
    qpos: np.ndarray
    object_pos: np.ndarray
    object_quat: np.ndarray
    contact: np.ndarray
    measure: np.ndarray
    obs_error: tuple[float, float] | None = None
    clipped: int = 0

    @property
    def suite(self) -> Suite:
        return SUITES[self.episode.env]

    @property
    def final_measure(self) -> float:
        return float(self.measure[-1])

    @property
    def success(self) -> bool:
        _, _, thr, how = self.suite.success
        v = self.final_measure
        return v >= thr if how == "ge" else v <= thr

    def score(self) -> float:
        """Higher is better (for choosing a demonstration)."""
        return self.final_measure if self.suite.success[3] == "ge" else -self.final_measure

    def line(self) -> str:
        name = self.suite.success[0]
        obs = f"; stored observations off by median {self.obs_error[0]:.4f}, max {self.obs_error[1]:.3f} (hand joints)" if self.obs_error else ""
        return f"demo {self.episode.index}: {len(self.episode)} steps, final {name} {self.final_measure:.3f} ({'success' if self.success else 'not reached'}){obs}"


def replay(episode: Episode) -> Replay:
    """Restore the initial state in the suite's scene and apply the de-normalised actions
    (clip to [-1, 1], ctrl = mid + a * half_range, FRAME_SKIP physics steps each)."""
    import mujoco

    suite = SUITES[episode.env]
    model = suite_model(episode.env)
    data = mujoco.MjData(model)
    where = episode.source
    if episode.actions.shape[1] != model.nu:
        raise TaskFileError(
            f"episode {episode.index}: actions are {episode.actions.shape[1]} wide, the {episode.env} scene has {model.nu} actuators",
            where=where,
            fix=f"is this {episode.env} data? pass the right --adroit-env",
        )
    for k, n in (("qpos", model.nq), ("qvel", model.nv)):
        if episode.init_state[k].shape != (n,):
            raise TaskFileError(
                f"episode {episode.index}: initial {k} has shape {episode.init_state[k].shape}, the {episode.env} scene needs ({n},)", where=where, fix="is this the right environment?"
            )
    suite.restore(model, data, episode.init_state)
    lo, hi = model.actuator_ctrlrange.T
    mid, half = (hi + lo) / 2.0, (hi - lo) / 2.0
    kind, name = suite.tracked
    tid = model.site(name).id if kind == "site" else model.body(name).id
    obj = set(subtree_geoms(model, suite.object_roots))
    hand = set(subtree_geoms(model, ("forearm",)))
    measure_fn = suite.success[1]
    T = len(episode)
    qpos = np.zeros((T + 1, model.nq))
    pos, quat = np.zeros((T + 1, 3)), np.zeros((T + 1, 4))
    contact = np.zeros(T + 1, dtype=bool)
    measure = np.zeros(T + 1)

    def record(t: int) -> None:
        qpos[t] = data.qpos
        if kind == "site":
            pos[t] = data.site_xpos[tid]
            mujoco.mju_mat2Quat(quat[t], data.site_xmat[tid])
        else:
            pos[t], quat[t] = data.xpos[tid], data.xquat[tid]
        for c in data.contact[: data.ncon]:  # touching, not merely inside the contact margin
            g1, g2 = int(c.geom1), int(c.geom2)
            if c.dist <= 0 and ((g1 in hand and g2 in obj) or (g2 in hand and g1 in obj)):
                contact[t] = True
                break
        measure[t] = measure_fn(model, data)

    record(0)
    clipped = int(np.sum(np.abs(episode.actions) > 1.0))
    for t, a in enumerate(episode.actions):
        data.ctrl[:] = mid + np.clip(a, -1.0, 1.0) * half
        mujoco.mj_step(model, data, nstep=FRAME_SKIP)
        mujoco.mj_forward(model, data)  # positions and contacts of the new state (mj_step leaves the old one's)
        record(t + 1)
    obs_err = None
    if episode.observations is not None:
        o_sl, q_sl = suite.obs_qpos
        if episode.observations.shape[1] >= o_sl.stop:
            err = np.abs(episode.observations[:, o_sl] - qpos[:-1, q_sl])
            obs_err = (float(np.median(err)), float(err.max()))
    from task_compiler.sources.animator import make_sign_continuous

    names = tuple(model.joint(j).name for j in range(model.njnt))
    return Replay(episode, model.opt.timestep * FRAME_SKIP, names, qpos, pos, make_sign_continuous(quat), contact, measure, obs_err, clipped)


def choose(replays: list[Replay], demo: int | None, where: str | Path) -> Replay:
    """The requested demonstration, or the best by the suite's success measure."""
    if demo is not None:
        if not 0 <= demo < len(replays):
            raise TaskFileError(f"demo {demo} does not exist ({len(replays)} episodes)", where=where, fix=f"use --demo 0..{len(replays) - 1}")
        return replays[demo]
    return max(replays, key=lambda r: r.score())


# ---------------------------------------------------------------- an episode -> a task


@dataclass(frozen=True)
class Window:
    """The manipulation window of a replay: from the pre-grasp step to the end of the object's motion."""

    pregrasp: int
    contact: int
    end: int


def manipulation_window(rep: Replay, max_seconds: float | None = None) -> Window:
    """Pre-grasp = the last step before hand-object contact begins; the window ends where the
    object last moves (or after ``max_seconds``)."""
    where = rep.episode.source
    touching = np.nonzero(rep.contact)[0]
    if len(touching) == 0:
        raise TaskFileError(f"demo {rep.episode.index} never touches the object", where=where, fix="choose another demonstration (--demo k)")
    c0 = int(touching[0])
    if c0 == 0:
        raise TaskFileError(f"demo {rep.episode.index} starts in contact with the object (no pre-grasp state)", where=where, fix="choose another demonstration (--demo k)")
    from task_compiler.sources.animator import motion_end

    end = motion_end(rep.object_pos, rep.object_quat, rep.dt, c0, c0 - 1, max_seconds)
    return Window(c0 - 1, c0, end)


def resample(rep: Replay, win: Window, control_dt: float) -> dict[str, np.ndarray]:
    """The window at the control rate: positions by cubic spline, orientations by SLERP, joints
    by linear interpolation (exact at the source steps)."""
    from task_compiler.sources.animator import resample_track

    idx = np.arange(win.pregrasp, win.end + 1)
    t_src = (idx - win.pregrasp) * rep.dt
    t, pos, quat = resample_track(t_src, rep.object_pos[idx], rep.object_quat[idx], control_dt)
    qpos = np.array([np.interp(t, t_src, rep.qpos[idx, k]) for k in range(rep.qpos.shape[1])]).T
    return {"time": t, "object_pos": pos, "object_quat": quat, "qpos": qpos}
