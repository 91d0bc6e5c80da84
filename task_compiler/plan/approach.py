"""A geometry-free approach planner, in the manner of PGDM: three phases of joint-space targets
(wrist down to the pre-grasp wrist pose, then the thumb, then the other fingers), refined by the
cross-entropy method (CEM) with rollouts of the bundle's own scene and servos.

The search is over a small set of plan parameters (a wrist via-point offset in world space, the
phase boundaries, how far the hand is already shaped on the way down, the thumb joints' order),
from two starts (the hand descending open; the hand coming in along the grasp already shaped),
run in parallel, so a plan costs a few hundred 40-step rollouts. Costs: final joint and fingertip
error to the pre-grasp, hand-object and hand-table contact, object displacement (against what the
object does on its own), action smoothness. The best plan's final targets are then corrected for
the servos' steady-state error (iterative learning over a few rollouts).
"""

from __future__ import annotations

import multiprocessing
import os
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field

import mujoco
import numpy as np

from task_compiler.bundle.index import SceneIndex
from task_compiler.bundle.scene import OBJECT_BODY, PREGRASP_KEY
from task_compiler.mjutil import apply_couplings, dof_adr, is_under, joint_couplings
from task_compiler.quat import angle as quat_angle
from task_compiler.workers import die_with_parent

SLOW_SERVO = 1.0  # [s] servos slower than this do not move during the approach
MAX_LEAD = 0.5  # [s] the largest servo lead applied


@dataclass(frozen=True)
class PlanConfig:
    steps: int = 40  # control steps (TCDM's motion_planned used 40)
    lift: float = 0.30  # start height above the pre-grasp wrist [m], as far as the mount allows
    population: int = 48  # samples per CEM iteration (24 left D'Manus plans to the seed's luck)
    elites: int = 6
    iterations: int = 8
    seed: int = 0
    w_joint: float = 10.0  # final joint error [rad]
    w_contact: float = 50.0  # hand-object penetration [m] summed over steps
    w_table: float = 50.0
    w_object: float = 200.0  # object displacement [m]
    w_smooth: float = 0.05
    w_tip: float = 100.0  # final mapped-fingertip error [m]
    w_touch: float = 0.5  # per physics step with the hand touching the table (verification fails on any)
    corrections: int = 5  # after CEM: passes that shift the final targets by the steady-state error
    max_correction: float = 0.15  # [rad | m] the largest shift of a final target


@dataclass
class Plan:
    start_qpos: np.ndarray  # (nq,) robot joints
    actions: np.ndarray  # (K, nu) actuator targets
    reached_qpos: np.ndarray  # (nq,)
    cost: float
    params: np.ndarray
    history: list[float] = field(default_factory=list)
    correction: np.ndarray | None = None  # (nq,) the final targets' offset from the pre-grasp


@dataclass
class Verification:
    max_joint_error: float  # [rad | m]
    max_tip_error: float  # [m]
    object_shift: float  # [m]
    object_rotation: float  # [deg]
    table_contact: bool
    phase_failed: str | None
    object_own_shift: float = 0.0  # [m] what the object did by itself over the same time (not counted above)
    object_own_rotation: float = 0.0  # [deg]
    note: str = ""  # why a phase failed, where it can be said (a joint held at its limit)

    @property
    def ok(self) -> bool:
        return self.phase_failed is None

    def line(self) -> str:
        status = "ok" if self.ok else f"FAILED in {self.phase_failed}"
        return (
            f"approach {status}: joint error {self.max_joint_error:.3f}, tip error {self.max_tip_error * 1000:.1f} mm, "
            f"object moved {self.object_shift * 1000:.1f} mm / {self.object_rotation:.2f} deg by the hand"
            + (f" (on its own {self.object_own_shift * 1000:.1f} mm / {self.object_own_rotation:.2f} deg)" if self.object_own_shift > 5e-4 or self.object_own_rotation > 0.2 else "")
            + f", table contact {'yes' if self.table_contact else 'no'}"
            + (f"; {self.note}" if self.note else "")
        )


class ApproachPlanner:
    """Plans on a bundle's scene model (robot joints first in qpos, object free joint)."""

    def __init__(self, model: mujoco.MjModel, robot: dict, pregrasp: np.ndarray, substeps: int, config: PlanConfig = PlanConfig(), obj: dict | None = None):
        """robot, obj: the manifest's ``robot`` and ``object`` tables (obj None: a free ``object`` body)."""
        self.m, self.cfg, self.substeps = model, config, substeps
        self.d = mujoco.MjData(model)
        self.robot = robot
        idx = SceneIndex.of(model, {"robot": robot, "object": {"kind": "free", "body": OBJECT_BODY, **(obj or {})}})
        self.qadr = idx.robot_qpos
        self.couplings = joint_couplings(model)  # URDF mimic joints follow their source
        self.pre = np.asarray(pregrasp, dtype=float)
        self.act_joint = [model.joint(model.actuator_trnid[i, 0]).name for i in range(model.nu)]
        self.act_index = np.array([robot["joints"].index(n) for n in self.act_joint])
        lo, hi = model.actuator_ctrlrange.T
        self.ctrl_lo, self.ctrl_hi = lo, hi
        obj = obj or {}
        self._obj_table = obj
        self.obj = idx.object_body
        self.table = idx.table_geom
        self.hand_geoms = {g for g in range(model.ngeom) if is_under(model, model.geom_bodyid[g], idx.robot_root) and model.geom_contype[g]}
        if idx.articulated:  # the whole object: a door's frame, leaf and latch
            self.obj_geoms = {g for g in range(model.ngeom) if any(is_under(model, model.geom_bodyid[g], r) for r in idx.object_roots) and model.geom_contype[g]}
        else:
            self.obj_geoms = {g for g in range(model.ngeom) if model.geom_bodyid[g] == self.obj}
        names = robot["joints"]
        self.wrist = np.array([names.index(n) for n in robot["wrist_joints"]])
        self.thumb = self._thumb_joints()
        self.fingers = np.array([i for i in range(len(names)) if i not in set(self.wrist) | set(self.thumb)], dtype=int)
        lo_j, hi_j = model.jnt_range[[model.joint(n).id for n in names]].T
        self.open = np.clip(np.zeros(len(names)), lo_j, hi_j)  # fingers straight
        # each servo's time constant (joint damping / kp) [s]; joints slower than SLOW_SERVO (the
        # D'Hand's own wrist: damping 100, kp 5 -> 20 s) hold their pre-grasp value throughout
        kp = np.zeros(len(names))
        kp[self.act_index] = model.actuator_gainprm[:, 0]
        damping = model.dof_damping[dof_adr(model, names)]
        self.tau = np.where(kp > 0, damping / np.maximum(kp, 1e-9), 0.0)
        self.slow = np.nonzero(self.tau > SLOW_SERVO)[0]
        self.thumb = np.setdiff1d(self.thumb, self.slow)
        self.fingers = np.setdiff1d(self.fingers, self.slow)
        self._kind = np.zeros(model.ngeom, dtype=np.int8)  # each geom: 0 other, 1 hand, 2 object, 3 table
        self._kind[list(self.obj_geoms)] = 2
        self._kind[self.table] = 3
        self._kind[list(self.hand_geoms)] = 1
        # one start pose per CEM start (see initial_params): open; open only as far as keeps the
        # hand off the table with the wrist lowered
        self.starts = [self._start_pose(lowered=False), self._start_pose(lowered=True)]
        self.start = self.starts[0]
        self._own: dict = {}
        # offset of the final targets from the pre-grasp: servos under gravity and contact settle
        # short of their targets, so the last targets aim past the pre-grasp by the measured error
        self.goal_offset = np.zeros(len(names))
        self.tip_sites = np.array([model.site(s).id for s, _ in robot["fingertips"].values()], dtype=int)
        d = self.d
        mujoco.mj_resetDataKeyframe(model, d, model.key(PREGRASP_KEY).id)
        mujoco.mj_forward(model, d)
        self.tip_goal = d.site_xpos[self.tip_sites].copy()
        # the way out of the pre-grasp: up, and away from the object (from the object's centre to
        # the hand's root), so the last few centimetres come in along the grasp, not through the object
        root_pos = d.xpos[model.body(robot["root_body"]).id]
        tips_c = self.tip_goal.mean(axis=0) if len(self.tip_sites) else root_pos
        out = tips_c - d.xpos[self.obj]
        out[2] = 0.0
        n = np.linalg.norm(out)
        out = out / n if n > 1e-6 else out
        up = np.array([0.0, 0.0, 1.0])
        self.away = (up + out) / np.linalg.norm(up + out)

    def _thumb_joints(self) -> np.ndarray:
        """The joints that move the thumb's tip and no other fingertip (the robot's finger_map
        names its thumb; any hand with one works): on Adroit THJ4..THJ0, not its wrist WRJ1/WRJ0."""
        m, rc = self.m, self.robot
        thumb = (rc.get("finger_map") or {}).get("thumb")
        if thumb not in rc["fingertips"]:
            return np.zeros(0, dtype=int)
        tip_body = {f: int(m.site_bodyid[m.site(site).id]) for f, (site, _) in rc["fingertips"].items()}
        out = []
        for i, n in enumerate(rc["joints"]):
            b = int(m.jnt_bodyid[m.joint(n).id])
            if n not in rc["wrist_joints"] and is_under(self.m, tip_body[thumb], b) and not any(is_under(self.m, t, b) for f, t in tip_body.items() if f != thumb):
                out.append(i)
        return np.array(out, dtype=int)

    # ------------------------------------------------------------ plan shape

    def _slide_axes(self) -> np.ndarray:
        m = self.m
        root = m.body(self.robot["root_body"]).id
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, m.body_quat[root])
        slides = self.robot["wrist_joints"][:3]
        return rot.reshape(3, 3) @ np.stack([m.jnt_axis[m.joint(n).id] for n in slides], axis=1)

    def _move_wrist(self, q: np.ndarray, world_delta: np.ndarray) -> np.ndarray:
        delta = np.linalg.lstsq(self._slide_axes(), world_delta, rcond=None)[0]
        out = q.copy()
        for k, dv in zip(self.wrist[:3], delta):
            out[k] = np.clip(out[k] + dv, *self._holdable(k))
        return out

    def _holdable(self, k: int) -> tuple[float, float]:
        """The values joint ``k`` can be held at: its range, and within it its servo's control
        range (TCDM's D'Hand and D'Manus wrist servos aim at z -0.3..0.5 on a -0.1..0.7 slide: a
        start above 0.5 would fall to it when the rollout begins)."""
        lo, hi = self.m.jnt_range[self.m.joint(self.robot["joints"][k]).id]
        for a in np.nonzero(self.act_index == k)[0]:
            lo, hi = max(lo, self.ctrl_lo[a]), min(hi, self.ctrl_hi[a])
        return float(lo), float(hi)

    def _start_pose(self, lowered: bool) -> np.ndarray:
        """The pre-grasp wrist lifted (up to ``lift``), thumb then fingers opened as far as keeps
        them clear of the table and the object at the start (a short mount) and, with ``lowered``,
        of the table with the wrist lowered to the pre-grasp (a long thumb that, fully open, reaches
        below the palm and strikes the table on the way down). Slow joints stay at the pre-grasp."""
        lifted = self._move_wrist(self.pre, np.array([0.0, 0.0, self.cfg.lift]))
        check_low = lowered and not self._touches(self.pre, table_only=True)
        q = lifted.copy()
        for idx in (self.thumb, self.fingers):
            for frac in np.linspace(0.0, 1.0, 11):
                shape = self.open[idx] + frac * (self.pre[idx] - self.open[idx])
                up, down = q.copy(), self.pre.copy()
                up[idx] = down[idx] = shape
                if not self._touches(up) and not (check_low and self._touches(down, table_only=True)):
                    break
            q[idx] = shape
        return q

    def _touches(self, q: np.ndarray, table_only: bool = False) -> bool:
        m, d = self.m, self.d
        mujoco.mj_resetDataKeyframe(m, d, m.key(PREGRASP_KEY).id)
        d.qpos[self.qadr] = q
        apply_couplings(m, self.couplings, d.qpos)
        mujoco.mj_forward(m, d)
        for c in d.contact[: d.ncon]:
            g1, g2 = int(c.geom1), int(c.geom2)
            other = g2 if g1 in self.hand_geoms else (g1 if g2 in self.hand_geoms else None)
            if other is not None and c.dist <= 0 and (other == self.table or (other in self.obj_geoms and not table_only)):
                return True
        return False

    def initial_params(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """Means and spreads of the plan parameters, one pair per CEM start: via-point offset (3),
        phase ends (2), finger over-opening (1), the fingers' arrival (1), a pre-shaping of the
        open fingers (1), the via-point's direction (1: up .. along the grasp), the thumb's
        pre-shaping (1), then one start delay per thumb joint (fraction of phase 2): the thumb's
        joints may move one after another (e.g. swing, then flex), which is what keeps it off the
        object. The first start descends with the hand open and closes it at the object; the
        second comes in along the grasp already shaped (a thumb that must reach around a tall
        object cannot swing there from the open pose without sweeping through it)."""
        n = len(self.thumb)
        spread = np.concatenate([[0.03, 0.03, 0.03, 0.1, 0.06, 0.1, 0.05, 0.15, 0.3, 0.15], np.full(n, 0.3)])
        opened = np.concatenate([[0.0, 0.0, 0.0, 0.5, 0.68, 0.1, 0.85, 0.2, 0.5, 0.2], np.zeros(n)])
        shaped = np.concatenate([[0.0, 0.0, 0.0, 0.6, 0.72, 0.0, 0.85, 0.85, 0.8, 0.85], np.zeros(n)])
        return [(opened, spread), (shaped, spread)]

    def nominal(self, params: np.ndarray) -> np.ndarray:
        """Targets (K, nq) from params (see ``initial_params``)."""
        K = self.cfg.steps
        via_off, t1, t2, over = params[:3], np.clip(params[3], 0.3, 0.8), np.clip(params[4], 0.45, 0.9), params[5]
        t3 = float(np.clip(params[6], 0.6, 0.97))  # the fingers arrive; the rest of the plan settles
        preshape = float(np.clip(params[7], 0.0, 1.0))  # how far the open fingers are already shaped towards the pre-grasp
        side = float(np.clip(params[8], 0.0, 1.0))  # 0: the last centimetres straight down, 1: along the grasp
        thumb_shape = float(np.clip(params[9], 0.0, 1.0))  # the same for the thumb
        delays = np.clip(params[10 : 10 + len(self.thumb)], 0.0, 0.8)
        t2 = max(t2, t1 + 0.05)
        t3 = max(t3, t2 + 0.05)
        k1, k2, k3 = int(round(t1 * K)), int(round(t2 * K)), int(round(t3 * K))
        goal = self.pre + self.goal_offset
        way = (1 - side) * np.array([0.0, 0.0, 1.0]) + side * self.away
        above = self._move_wrist(self.pre, way / np.linalg.norm(way) * 0.06 + via_off)  # a via-point backed off from the pre-grasp
        targets = np.zeros((K, len(self.pre)))
        opened = self.start.copy()
        f = self.fingers
        opened[f] = self.start[f] + preshape * (self.pre[f] - self.start[f]) - over
        th = self.thumb
        opened[th] = self.start[th] + thumb_shape * (self.pre[th] - self.start[th])
        mid = 0.6
        for k in range(K):
            if k < k1:  # phase 1: wrist descends (through the via-point); the pre-shape eases in
                s = (k + 1) / k1
                q = self.start + min(1.0, s / mid) * (opened - self.start)
                ease = np.clip((min(1.0, s / mid) - delays) / np.maximum(1e-6, 1.0 - delays), 0.0, 1.0)
                q[th] = self.start[th] + ease * (opened[th] - self.start[th])  # the thumb's joints in the same order as in phase 2
                if s < mid:
                    q[self.wrist] = self.start[self.wrist] + (above[self.wrist] - self.start[self.wrist]) * (s / mid)
                else:
                    q[self.wrist] = above[self.wrist] + (goal[self.wrist] - above[self.wrist]) * ((s - mid) / (1 - mid))
            else:
                q = opened.copy()
                q[self.wrist] = goal[self.wrist]
                s2 = min(1.0, (k + 1 - k1) / max(1, k2 - k1))
                s2j = np.clip((s2 - delays) / np.maximum(1e-6, 1.0 - delays), 0.0, 1.0)
                q[self.thumb] = opened[self.thumb] + (goal[self.thumb] - opened[self.thumb]) * s2j
                if k >= k2:
                    s3 = min(1.0, (k + 1 - k2) / max(1, k3 - k2))
                    q[self.fingers] = opened[self.fingers] + (goal[self.fingers] - opened[self.fingers]) * s3
            targets[k] = q
        return targets

    def actions(self, targets: np.ndarray) -> np.ndarray:
        """Servo targets with a lead of each joint's time constant (u = r + tau dr/dt, the inverse
        of a first-order servo): a finger with tau 0.2 s follows its ramp instead of lagging it."""
        dt = self.m.opt.timestep * self.substeps
        rate = np.diff(np.vstack([self.start[None], targets]), axis=0) / dt
        lead = targets + np.minimum(self.tau, MAX_LEAD) * rate
        return np.clip(lead[:, self.act_index], self.ctrl_lo, self.ctrl_hi)

    # ------------------------------------------------------------ simulation

    def reset(self) -> None:
        m, d = self.m, self.d
        mujoco.mj_resetDataKeyframe(m, d, m.key(PREGRASP_KEY).id)
        d.qpos[self.qadr] = self.start
        apply_couplings(m, self.couplings, d.qpos)
        d.qvel[:] = 0
        d.ctrl[:] = np.clip(self.start[self.act_index], self.ctrl_lo, self.ctrl_hi)
        mujoco.mj_forward(m, d)

    def rollout(self, actions: np.ndarray, passive_reference: bool = True) -> tuple[float, dict]:
        """Simulate ``actions`` from the start; the object's displacement is measured against what it
        does on its own over the same time (``passive_reference``), or against its start."""
        m, d = self.m, self.d
        own = self._on_its_own(len(actions)) if passive_reference else None  # before this rollout: it uses the same data
        self.reset()
        p0, q0 = d.xpos[self.obj].copy(), d.xquat[self.obj].copy()
        own = own or (p0, q0)
        pen_obj = pen_table = 0.0
        table_touch = False
        touch_steps = 0
        kind = self._kind
        for a in actions:
            d.ctrl[:] = a
            for _ in range(self.substeps):
                mujoco.mj_step(m, d)
                if not d.ncon:
                    continue
                pair = kind[d.contact.geom[: d.ncon]]  # (ncon, 2) kinds: 1 hand, 2 object, 3 table
                hand = (pair == 1).any(axis=1)
                if not hand.any():
                    continue  # no hand contact: every term below adds 0
                other = pair.max(axis=1)  # with a hand geom on one side, the other side's kind
                dist = d.contact.dist[: d.ncon]
                on_obj = hand & (other == 2)
                on_table = hand & (other == 3)
                pen_obj += float(np.sum(np.maximum(0.0, -dist[on_obj]))) + 1e-4 * int(on_obj.sum())
                pen_table += float(np.sum(np.maximum(0.0, -dist[on_table]))) + 1e-4 * int(on_table.sum())  # near contacts cost a little too
                touching = int(np.count_nonzero(dist[on_table] <= 0))
                if touching:
                    table_touch = True
                    touch_steps += touching
        q = d.qpos[self.qadr].copy()
        p1, q1 = d.xpos[self.obj].copy(), d.xquat[self.obj].copy()
        shift = float(np.linalg.norm(p1 - own[0]))
        rot = float(np.degrees(quat_angle(q1, own[1])))
        own_shift = float(np.linalg.norm(own[0] - p0)) if passive_reference else 0.0
        own_rot = float(np.degrees(quat_angle(own[1], q0))) if passive_reference else 0.0
        jerr = float(np.max(np.abs(q - self.pre)))
        tip = float(np.max(np.linalg.norm(d.site_xpos[self.tip_sites] - self.tip_goal, axis=1))) if len(self.tip_sites) else 0.0
        smooth = float(np.sum(np.diff(actions, axis=0) ** 2))
        c = self.cfg
        cost = c.w_joint * jerr + c.w_tip * tip + c.w_contact * pen_obj + c.w_table * pen_table + c.w_touch * touch_steps + c.w_object * shift + c.w_smooth * smooth
        return cost, {
            "joint_error": jerr,
            "tip_error": tip,
            "pen_obj": pen_obj,
            "pen_table": pen_table,
            "table_touch": table_touch,
            "shift": shift,
            "rot": rot,
            "own_shift": own_shift,
            "own_rot": own_rot,
            "q": q,
        }

    def _on_its_own(self, steps: int) -> tuple[np.ndarray, np.ndarray]:
        """The object's pose after ``steps`` with the hand held at the start (far above): what the
        object does by itself (a cup whose start pose is not quite at rest settles by a few degrees;
        that is not the hand disturbing it). Cached per length and start."""
        key = (steps, self.start.tobytes())
        if key not in self._own:
            hold = np.tile(np.clip(self.start[self.act_index], self.ctrl_lo, self.ctrl_hi), (steps, 1))
            self.rollout(hold, passive_reference=False)
            self._own[key] = (self.d.xpos[self.obj].copy(), self.d.xquat[self.obj].copy())
        return self._own[key]

    def plan(self, workers: int | None = None) -> Plan:
        """CEM from each start (``initial_params``), the cheapest result corrected; deterministic
        for config.seed whatever ``workers`` is (each start has its own random stream). Starts run
        in ``workers`` processes (default: one per start, as many as there are cores)."""
        starts = self.initial_params()
        if workers is None:
            workers = min(len(starts), os.cpu_count() or 1)
        if workers > 1 and not multiprocessing.current_process().daemon:
            ctx = multiprocessing.get_context("fork")
            args = [(self.m, self.robot, self.pre, self.substeps, self.cfg, self._obj_table, i) for i in range(len(starts))]
            with ProcessPoolExecutor(min(workers, len(starts)), mp_context=ctx, initializer=die_with_parent, initargs=(os.getpid(),)) as pool:
                results = list(pool.map(_cem_start, args))
        else:
            results = [self.cem(i) for i in range(len(starts))]
        which = min(range(len(results)), key=lambda i: results[i][1])  # the first of equals
        best, best_cost, _ = results[which]
        self.start = self.starts[which]
        history = [c for r in results for c in r[2]]
        best_offset = self._correct(best, best_cost)
        self.goal_offset = best_offset
        acts = self.actions(self.nominal(best))
        cost, info = self.rollout(acts)
        return Plan(self.start.copy(), acts, info["q"], cost, best, history, best_offset.copy())

    def cem(self, start: int) -> tuple[np.ndarray, float, list[float]]:
        """CEM from one of ``initial_params``: (best params, their cost, best cost per iteration)."""
        c = self.cfg
        rng = np.random.default_rng([c.seed, start])
        mean, std = self.initial_params()[start]
        self.start = self.starts[start]
        best, best_cost, history = mean.copy(), np.inf, []
        for _ in range(c.iterations):
            samples = mean + std * rng.standard_normal((c.population, len(mean)))
            samples[0] = mean
            costs = np.array([self.rollout(self.actions(self.nominal(p)))[0] for p in samples])
            order = np.argsort(costs)
            if costs[order[0]] < best_cost:
                best, best_cost = samples[order[0]].copy(), float(costs[order[0]])
            elite = samples[order[: c.elites]]
            mean, std = elite.mean(axis=0), np.maximum(elite.std(axis=0), 1e-3)
            history.append(best_cost)
        return best, best_cost, history

    def _correct(self, params: np.ndarray, cost: float) -> np.ndarray:
        """Iterative learning of the final targets: each pass moves a joint's final target by the
        error it settled with (clipped to ``max_correction``); a joint whose error grew (a finger
        pressed into the table, a servo at its limit) goes back and halves its step. The cheapest
        offset is kept."""
        c = self.cfg
        n = len(self.pre)
        moving = np.zeros(n, dtype=bool)
        moving[np.setdiff1d(np.arange(n), self.slow)] = True
        offset, gain = np.zeros(n), np.ones(n)
        best, best_cost = offset.copy(), cost
        _, info = self.rollout(self.actions(self.nominal(params)))
        err = info["q"] - self.pre
        for _ in range(c.corrections):
            trial = np.where(moving, np.clip(offset - gain * err, -c.max_correction, c.max_correction), 0.0)
            self.goal_offset = trial
            cost, info = self.rollout(self.actions(self.nominal(params)))
            if cost < best_cost:
                best, best_cost = trial.copy(), cost
            new = info["q"] - self.pre
            grew = np.abs(new) > np.abs(err)
            gain = np.where(grew, 0.5 * gain, gain)
            offset = np.where(grew, offset, trial)
            err = np.where(grew, err, new)
        self.goal_offset = np.zeros(n)
        return best

    def verify(self, start: np.ndarray, actions: np.ndarray, tip_sites: list[str], joint_tol=0.05, tip_tol=0.005, shift_tol=0.005, rot_tol=2.0) -> Verification:
        """Replay stored actions from the stored start; which phase failed, if any."""
        saved = self.start
        self.start = np.asarray(start, dtype=float)
        _, info = self.rollout(np.asarray(actions))
        self.start = saved
        m, d = self.m, self.d
        tips_now = np.array([d.site(s).xpos.copy() for s in tip_sites])
        root = m.body(self.robot["root_body"]).id
        root_now = d.xpos[root].copy()
        mujoco.mj_resetDataKeyframe(m, d, m.key(PREGRASP_KEY).id)
        mujoco.mj_forward(m, d)
        tips_goal = np.array([d.site(s).xpos.copy() for s in tip_sites])
        tip_err = float(np.max(np.linalg.norm(tips_now - tips_goal, axis=1)))
        root_err = float(np.linalg.norm(root_now - d.xpos[root]))  # the hand as a whole
        q = info["q"]
        wrist_err = float(np.max(np.abs(q[self.wrist] - self.pre[self.wrist])))
        thumb_err = float(np.max(np.abs(q[self.thumb] - self.pre[self.thumb]))) if len(self.thumb) else 0.0
        finger_err = float(np.max(np.abs(q[self.fingers] - self.pre[self.fingers]))) if len(self.fingers) else 0.0
        phase = None
        if info["shift"] > shift_tol or info["rot"] > rot_tol or info["table_touch"]:
            phase = "the approach (object disturbed or table touched)"
        elif wrist_err > joint_tol or root_err > 0.6 * tip_tol:
            phase = "phase 1 (wrist)"
        elif thumb_err > joint_tol:
            phase = "phase 2 (thumb)"
        elif finger_err > joint_tol or tip_err > tip_tol:
            phase = "phase 3 (fingers)"
        note = self._at_limit(q) if phase is not None and phase.startswith("phase") else ""
        return Verification(max(wrist_err, thumb_err, finger_err), tip_err, info["shift"], info["rot"], info["table_touch"], phase, info["own_shift"], info["own_rot"], note)

    def _at_limit(self, q: np.ndarray) -> str:
        """Joints whose pre-grasp sits at the end of their control range and that settle short of
        it, away from the limit (gravity on a slide at its top): no target can aim past them."""
        out = []
        for a, j in enumerate(self.act_index):
            err = q[j] - self.pre[j]
            lo, hi = self.ctrl_lo[a], self.ctrl_hi[a]
            if abs(err) > 2e-3 and ((hi - self.pre[j] < 0.01 and err < 0) or (self.pre[j] - lo < 0.01 and err > 0)):
                limit = hi if err < 0 else lo
                out.append(f"{self.robot['joints'][j]} settles {abs(err):.4f} short of its pre-grasp {self.pre[j]:.4f}, which is at its control limit {limit:.4f}")
        return "; ".join(out) + ("; no target within the control range can make up for it (a pre-grasp further from the joint's limit can)" if out else "")


def _cem_start(args) -> tuple[np.ndarray, float, list[float]]:
    """One CEM start in a worker process (the model arrives pickled)."""
    model, robot, pre, substeps, cfg, obj, start = args
    return ApproachPlanner(model, robot, pre, substeps, cfg, obj=obj).cem(start)
