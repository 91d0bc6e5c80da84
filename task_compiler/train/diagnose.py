"""Why a policy falls short of its task: one deterministic episode traced step by step.

For each control step: the object's position error and rotation error against the reference,
the object-reward term and the lift bonus, the object's height above its start and the target's,
hand-object and object-table contacts and the fingertips' nearest distance to the object. The
summary says where the object leaves the track (the first step past TCDM's 1 cm success
threshold) and how: never lifted (on the table while the target is up), dropped (lifted, then
back on the table), or carried off the track (held, but elsewhere); whether the start state
holds the object (the pre-grasp reached: contacts and fingertip distances at step 0); and the
reward terms' means before and after that step; the steps on the track; and, where TCDM's metric
counts more reference frames than the episode ran (a task file whose ``length`` is shorter than
its frames, as duck_lift's 21 of 38, or an episode ended early), how the last step's position,
which stands for all of those frames, scores against them; and what the wrist took: its servos'
peak forces and torques and its joints' peak speeds, beside the limits of the arm it was compiled
for (``robot.wrist_limits``), which says whether the policy's motion is one an arm can play.
``render_strip`` draws frames of the episode with the reference position as a green ball.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np

from task_compiler.runtime.reward import SUCCESS_THRESH

#: an object this close to its start height [m] rests on the table
ON_TABLE = 0.005


@dataclass
class Trace:
    """One episode: arrays of length ``steps``."""

    dx: np.ndarray  # position error [m]
    rot: np.ndarray  # rotation error [rad]
    reward: np.ndarray
    object_term: np.ndarray  # lambda1 * exp(...)
    lifted: np.ndarray  # lift bonus paid (bool)
    height: np.ndarray  # object's centre of mass above its start [m]
    target_height: np.ndarray  # the reference's, above the same start [m]
    hand_contacts: np.ndarray  # hand-object contact pairs
    table_contacts: np.ndarray  # object-table contact pairs
    tip_distance: np.ndarray  # nearest fingertip to the object's surface [m]
    length: int  # the reference's episode length
    success: float
    error: float
    end: str  # why the episode ended
    start_contacts: int  # hand-object contacts in the start state (the pre-grasp reached)
    start_tip_distance: float  # nearest fingertip to the object there [m]
    start_error: float  # the object's distance there from the first tracked frame (frame 1) [m]
    qpos: list[np.ndarray] = field(default_factory=list)  # each step's full qpos (for pictures)
    # the wrist's six servos, each step: |force| [N for slides, N m for hinges] and |joint speed|
    # [m/s, rad/s], and the joint kinds (True: a slide); the limits of the arm it was compiled for
    wrist_force: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    wrist_speed: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    wrist_slide: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    wrist_limits: dict | None = None
    # TCDM's metric counts every reference frame after the first; frames past the episode's last
    # step (a task file whose length is shorter than its frames, or an episode ended early) are
    # held against the last step's object position (``ErrorTracker``)
    held_frames: int = 0  # how many
    held_hits: int = 0  # of those, within 1 cm of their frame
    held_error: float = 0.0  # their mean distance from the last position [m]

    @property
    def steps(self) -> int:
        return len(self.dx)

    def leaves_track(self) -> int | None:
        """Index (0: the first step) of the first step with the object more than 1 cm from the
        reference, None if it never does."""
        off = np.flatnonzero(self.dx > SUCCESS_THRESH)
        return int(off[0]) if len(off) else None

    def on_track(self) -> list[tuple[int, int]]:
        """The runs of steps within 1 cm of the reference, as (first, last) indices."""
        on = np.concatenate([[False], self.dx <= SUCCESS_THRESH, [False]])
        edges = np.flatnonzero(on[1:] != on[:-1])
        return [(int(a), int(b) - 1) for a, b in zip(edges[::2], edges[1::2])]

    def how(self) -> str:
        """How the object left the track (see the module docstring)."""
        k = self.leaves_track()
        if k is None:
            return "stays on the track"
        held = self.hand_contacts[k] > 0
        if self.height[k] < ON_TABLE and self.target_height[k] >= ON_TABLE:
            was_up = bool(np.any(self.height[:k] >= ON_TABLE))
            return "dropped (lifted, then back at its start height)" if was_up else "never lifted: on the table while the target rises"
        return "carried off the track (held by the hand)" if held else "pushed or knocked off the track (not held)"

    def summary(self) -> list[str]:
        k = self.leaves_track()
        lines = [
            f"episode: {self.steps} of {self.length} steps ({self.end}); success {100 * self.success:.1f} %, error {self.error * 1000:.2f} mm",
            f"start state: {self.start_contacts} hand-object contacts, nearest fingertip {self.start_tip_distance * 1000:.1f} mm from the object, "
            f"object {self.start_error * 1000:.1f} mm from the first tracked frame",
        ]
        if k is None:
            lines.append("the object stays within 1 cm of the reference throughout")
        else:
            lines.append(
                f"leaves the track at step {k + 1} ({100 * (k + 1) / self.length:.0f} % of the reference): {self.how()}; there: error {self.dx[k] * 1000:.1f} mm, "
                f"object {self.height[k] * 1000:.1f} mm up, target {self.target_height[k] * 1000:.1f} mm up, {int(self.hand_contacts[k])} hand and {int(self.table_contacts[k])} table contacts"
            )
            runs = self.on_track()
            where = ", ".join(f"{a + 1}" if a == b else f"{a + 1}-{b + 1}" for a, b in runs[:4]) + (", ..." if len(runs) > 4 else "")
            lines.append(f"on the track (within 1 cm) on {sum(b - a + 1 for a, b in runs)} of {self.steps} steps" + (f": steps {where}" if runs else ""))
        if self.held_frames:
            frames = self.steps + self.held_frames
            hits = sum(b - a + 1 for a, b in self.on_track()) + self.held_hits
            lines.append(
                f"TCDM's metric counts {frames} reference frames and the episode ran {self.steps} steps: the last step's object position stands for the "
                f"{self.held_frames} frames after it too, within 1 cm of {self.held_hits} of them ({self.held_error * 1000:.1f} mm off on average); success {hits} of {frames}"
            )
        for name, sl in (("before", slice(0, k if k is not None else self.steps)), ("after", slice(k, self.steps) if k is not None else slice(0, 0))):
            if sl.stop - sl.start <= 0:
                continue
            lines.append(
                f"{name} it ({sl.stop - sl.start} steps): object term {self.object_term[sl].mean():.3f}, lift bonus paid on {100 * self.lifted[sl].mean():.0f} % of steps, "
                f"error {self.dx[sl].mean() * 1000:.1f} mm, rotation {np.degrees(self.rot[sl].mean()):.1f} deg, hand contacts {self.hand_contacts[sl].mean():.1f}"
            )
        lines.append(f"lift: object highest {self.height.max() * 1000:.1f} mm, target highest {self.target_height.max() * 1000:.1f} mm")
        if self.wrist_force.size:
            lines.append(self.wrist_line())
        return lines

    def wrist_line(self) -> str:
        """The wrist's peak servo forces and joint speeds, slides then hinges, beside the arm's limits."""
        f, v, sl = self.wrist_force.max(axis=0), self.wrist_speed.max(axis=0), self.wrist_slide

        def each(x, unit):
            return " / ".join(f"{a:.1f}" if unit[0] == "N" else f"{a:.2f}" for a in x) + f" {unit}"

        line = f"wrist: peak servo force {each(f[sl], 'N')} (slides), torque {each(f[~sl], 'N m')} (hinges); peak joint speed {each(v[sl], 'm/s')}, {each(v[~sl], 'rad/s')}"
        lim = self.wrist_limits
        if lim:
            line += (
                f"; the {lim['arm']}'s limits {lim['force_n']:g} N, {lim['torque_nm']:g} N m, {lim['speed_m_s']:g} m/s, {lim['turn_rad_s']:g} rad/s at the flange"
                f" (servo peak {self.servo_peak_of(lim['force_n'], lim['torque_nm']):.2f}x its force or torque limit)"
            )
        else:
            from task_compiler.robots.wrist import WRIST_ARMS

            ratios = ", ".join(f"{self.servo_peak_of(a.force, a.torque):.1f}x the {name}'s" for name, a in WRIST_ARMS.items())
            line += f" (the wrist unlimited; its servo peak is {ratios} force or torque limit)"
        return line

    def servo_peak_of(self, force: float, torque: float) -> float:
        """The wrist servos' peak as a share of an arm's force (slides) and torque (hinges) limits."""
        f, sl = self.wrist_force.max(axis=0), self.wrist_slide
        return float(max(f[sl].max() / force if sl.any() else 0.0, f[~sl].max() / torque if (~sl).any() else 0.0))


def trace_episode(bundle, policy: str | Path | None, pregrasp: str = "auto", seed: int = 0) -> Trace:
    """One deterministic episode of ``policy`` (None: hold the pre-grasp) on ``bundle``, traced;
    pregrasp as ``evaluate``'s (auto: the start the policy was trained from)."""
    from task_compiler.runtime.env import TaskEnv
    from task_compiler.train.evaluate import load_policy, start_mode

    env = TaskEnv(bundle, pregrasp=start_mode(bundle, policy, pregrasp))
    model = load_policy(policy, env)
    m, d = env.model, env.data
    hand = np.zeros(m.ngeom, dtype=bool)
    hand[list(env.index.hand_geoms(m))] = True
    obj = np.zeros(m.ngeom, dtype=bool)
    obj[env.index.object_geoms(m)] = True
    table = env.index.table_geom
    fromto = np.zeros(6)
    rows: dict[str, list] = {k: [] for k in ("dx", "rot", "reward", "object_term", "lifted", "height", "target_height", "hand_contacts", "table_contacts", "tip_distance")}
    tip_geoms = [m.geom(v[1]).id for v in env.bundle.manifest["robot"]["fingertips"].values()]  # (site, geom) per finger
    obj_geoms = np.flatnonzero(obj)
    from task_compiler.runtime.kernels import wrist_actuators

    wrist = wrist_actuators(m, env.bundle.manifest)
    wrist_dof = np.array([m.jnt_dofadr[m.actuator_trnid[a, 0]] for a in wrist], dtype=int)
    wrist_force, wrist_speed = [], []

    def contacts_and_tip() -> tuple[int, int, float]:
        g1, g2 = d.contact.geom1[: d.ncon], d.contact.geom2[: d.ncon]
        n_hand = int(np.count_nonzero((obj[g1] & hand[g2]) | (obj[g2] & hand[g1])))
        n_table = int(np.count_nonzero((obj[g1] & (g2 == table)) | (obj[g2] & (g1 == table))))
        tip = min((mujoco.mj_geomDistance(m, d, int(g), int(t), 0.2, fromto) for g in obj_geoms for t in tip_geoms), default=0.2)
        return n_hand, n_table, max(0.0, tip)

    obs, _ = env.reset(seed=seed)
    z0 = env.start_z
    c = env.constants
    start = contacts_and_tip()
    start_dx = float(np.linalg.norm(d.xipos[env.obj_body] - env.ref_com[1]))  # what step 1 is held against
    done, info, end, qpos = False, {}, "the reference's end", []
    while not done:
        action = env.zero_action() if model is None else model.predict(obs, deterministic=True)[0]
        obs, r, term, trunc, info = env.step(action)
        done = term or trunc
        if "physics_error" in info:
            end = f"physics error: {info['physics_error']}"
            break
        n_hand, n_table, tip = contacts_and_tip()
        rows["dx"].append(info["step_obj_err"])
        rows["rot"].append(info["step_rot_err"])
        rows["reward"].append(r)
        rows["object_term"].append(r - c.lambda2 * float(info["lifted"]))
        rows["lifted"].append(bool(info["lifted"]))
        rows["height"].append(d.xipos[env.obj_body][2] - z0)
        rows["target_height"].append(env.ref_com[env.t][2] - z0)
        rows["hand_contacts"].append(n_hand)
        rows["table_contacts"].append(n_table)
        rows["tip_distance"].append(tip)
        qpos.append(d.qpos.copy())
        wrist_force.append(np.abs(d.actuator_force[wrist]))
        wrist_speed.append(np.abs(d.qvel[wrist_dof]))
        if term and not trunc and env.t < env.length - 1:
            end = f"terminated at step {env.t}: object {info['step_obj_err'] * 1000:.0f} mm from the reference"
    held = env.tracker.distances()[len(rows["dx"]) :]  # the frames no step reached
    env.close()
    arr = {k: np.asarray(v) for k, v in rows.items()}
    success, error = float(info.get("obj_success", 0.0)), float(info.get("obj_err", 0.0))
    return Trace(
        **arr,
        length=env.length - 1,
        success=success,
        error=error,
        end=end,
        start_contacts=start[0],
        start_tip_distance=start[2],
        start_error=start_dx,
        qpos=qpos,
        held_frames=len(held),
        held_hits=int(np.count_nonzero(held <= SUCCESS_THRESH)),
        held_error=float(held.mean()) if len(held) else 0.0,
        wrist_force=np.asarray(wrist_force).reshape(len(wrist_force), len(wrist)),
        wrist_speed=np.asarray(wrist_speed).reshape(len(wrist_speed), len(wrist)),
        wrist_slide=np.array([m.jnt_type[m.actuator_trnid[a, 0]] == mujoco.mjtJoint.mjJNT_SLIDE for a in wrist], dtype=bool),
        wrist_limits=env.bundle.manifest["robot"].get("wrist_limits") or None,
    )


def render_strip(bundle, trace: Trace, path: Path, frames: int = 5, camera: str = "front", size: tuple[int, int] = (320, 240)) -> Path:
    """``frames`` pictures across the episode side by side (the step where the object leaves the
    track among them), each with the reference's position as a green ball, seen along ``camera``'s
    direction, from one viewpoint that keeps the object and its target in view over these frames."""
    from task_compiler.runtime.env import TaskEnv
    from task_compiler.runtime.render import _camera, _renderer, save_png

    env = TaskEnv(bundle)
    model, data, ref = env.model, env.data, env.ref_com
    steps = sorted({int(s) for s in np.linspace(0, trace.steps - 1, frames)} | ({trace.leaves_track()} if trace.leaves_track() is not None else set()))
    r = _renderer(model, *size)
    # a free camera along the named one's direction, following the object and its target
    fwd = -model.cam_mat0[_camera(model, camera)].reshape(3, 3)[:, 2]
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.azimuth, cam.elevation = np.degrees(np.arctan2(fwd[1], fwd[0])), np.degrees(np.arcsin(np.clip(fwd[2], -1, 1)))
    pts = []
    for s in steps:
        data.qpos[:] = trace.qpos[s]
        mujoco.mj_kinematics(model, data)
        pts += [data.xipos[env.obj_body].copy(), ref[s + 1]]
    pts = np.array(pts)
    cam.lookat[:] = (pts.min(axis=0) + pts.max(axis=0)) / 2
    cam.distance = max(0.6, 1.6 * float(np.linalg.norm(pts.max(axis=0) - pts.min(axis=0))) + 0.3)
    # MuJoCo's near plane is znear x the model's extent: 0.58 m in TCDM's scenes (extent 58 m), which
    # cut the object in half at this distance; bring it inside the camera's distance (this env's own model)
    model.vis.map.znear = min(float(model.vis.map.znear), 0.1 * cam.distance / model.stat.extent)
    pics = []
    for s in steps:
        data.qpos[:] = trace.qpos[s]
        mujoco.mj_forward(model, data)
        r.update_scene(data, camera=cam)
        sc = r.scene
        if sc.ngeom < sc.maxgeom:
            mujoco.mjv_initGeom(sc.geoms[sc.ngeom], mujoco.mjtGeom.mjGEOM_SPHERE, np.array([0.012, 0, 0]), ref[s + 1], np.eye(3).ravel(), np.array([0.1, 0.9, 0.2, 0.6], dtype=np.float32))
            sc.ngeom += 1
        pics.append(_label(r.render().copy(), f"step {s + 1}" + (" (leaves the track)" if s == trace.leaves_track() else "")))
    r.close()
    env.close()
    return save_png(np.concatenate(pics, axis=1), Path(path))


def _label(rgb: np.ndarray, text: str) -> np.ndarray:
    try:
        from PIL import Image, ImageDraw
    except ImportError:
        return rgb
    im = Image.fromarray(rgb)
    ImageDraw.Draw(im).text((6, 4), text, fill=(0, 0, 0))
    return np.asarray(im)
