"""Pre-grasp transfer: a hand pose near an object, not touching it, from target fingertip keypoints.

Stage 1 is the keypoint IK (mink) with the table avoided; stage 2 refines with a least-squares
penalty on every hand-object, hand-table and finger-finger distance below the clearance and on
tendon-limit violations, which, unlike a velocity-level collision limit, can leave a
penetrating start.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from scipy.optimize import least_squares

from task_compiler.retarget.ik import RetargetConfig, Retargeter, fk_keypoints, table_gap
from task_compiler.robots.spec import RobotSpec
from task_compiler.types import PREGRASP_CLEARANCE
from task_compiler.world import TABLE_GEOM

PENALTY = 30.0  # weight of a clearance violation [1/m] relative to fingertip error [1/m]
STIFFER = (10.0, 100.0)  # the penalty continuation: PENALTY and NEAR times these, where no start meets the conditions
NEAR = 10.0  # weight of a mapped fingertip farther than ``near`` from the object [1/m]
SPHERE_SLACK = 1e-4  # [m] bounding spheres this much nearer than they are: rounding never prunes a pair in reach


@dataclass
class PregraspResult:
    qpos: np.ndarray  # (nq,)
    tip_residual: np.ndarray  # (F,) distance of each mapped tip site to its target [m]
    tip_gap: dict[str, float]  # finger -> tip collision geom to object surface [m]
    min_clearance: float  # smallest hand-object distance [m] (negative: penetration)
    table_clearance: float
    fingers: tuple[str, ...]

    def violation(self, near: float = 0.015, clearance: float = PREGRASP_CLEARANCE) -> float:
        """How far the pre-grasp conditions are unmet (0: met): fingertips farther than ``near`` from
        the object, closer than ``clearance`` to it or into the table (1 mm slack) [weighted m]."""
        over = sum(max(0.0, g - near) for g in self.tip_gap.values())
        pen = max(0.0, clearance - self.min_clearance - 0.001) + max(0.0, -self.table_clearance - 0.001)
        return 10.0 * over + 30.0 * pen

    def score(self, near: float = 0.015, clearance: float = PREGRASP_CLEARANCE) -> float:
        """Lower is better: violations of the pre-grasp conditions first, then tip residual."""
        return self.violation(near, clearance) + float(self.tip_residual.mean())

    def line(self) -> str:
        gaps = ", ".join(f"{k} {v * 1000:.1f}" for k, v in self.tip_gap.items())
        return f"fingertip gaps to the object [mm]: {gaps}; closest hand-object {self.min_clearance * 1000:.1f} mm; tip residual max {self.tip_residual.max() * 1000:.1f} mm"


def solve_pregrasp(
    rt: Retargeter,
    keypoints: np.ndarray,
    names: tuple[str, ...],
    object_geoms: list[str],
    q0: np.ndarray | None = None,
    clearance: float = PREGRASP_CLEARANCE,
    near: float = 0.015,
    max_nfev: int = 1000,
    refine_only: bool = False,
    stiff: float = 1.0,
) -> PregraspResult:
    """clearance: least hand-object (and hand-table, finger-finger) distance [m]; near: the
    farthest a mapped fingertip should be from the object [m] (a pre-grasp is near, not touching).
    refine_only: start the refine at ``q0`` itself, without the collision-avoiding IK first (for
    a start inside the object, from which that IK's limits cannot be met). stiff: PENALTY and NEAR
    (the pre-grasp conditions) times this, against the fingertip error (the continuation raises it)."""
    first = rt.pregrasp(keypoints, names, q0=q0, restarts=3) if not refine_only else None
    scaled = rt.prepare(np.asarray(keypoints, dtype=float), names)  # (again after pregrasp: no iterations)
    m, d = rt.model, rt.data
    qadr = rt.qadr
    lo, hi = m.jnt_range[[m.joint(n).id for n in rt.robot.joints]].T
    targets = rt.tip_targets(scaled)
    sites = rt.tip_sites
    obj = [m.geom(g).id for g in object_geoms]
    table = [m.geom(TABLE_GEOM).id] if rt.cfg.table else []
    hand = rt.hand_geoms
    pairs = [(h, o) for h in hand for o in obj] + [(int(a), int(b)) for a, b in zip(m.pair_geom1, m.pair_geom2)]
    on_table = [(h, t) for h in hand for t in table]  # the table by its top face (table_gap: continuous)
    limited = np.nonzero(m.tendon_limited)[0]
    t_lo, t_hi = m.tendon_range[limited].T if len(limited) else (np.zeros(0), np.zeros(0))
    ft = np.zeros(6)
    q_start = first.qpos[0] if first is not None else np.asarray(q0, dtype=float)
    # every fingertip the gate will check should end near the object, targeted or not
    near_fingers = list(dict.fromkeys(list(rt.tip_fingers) + list(rt.robot.finger_map.values())))
    tip_geoms = [m.geom(rt.robot.fingertips[f][1]).id for f in near_fingers]

    # Exact shortcuts (the residual is the same to the bit): a pair whose bounding spheres lie
    # farther apart than the clearance adds a term of 0, so only the pairs within it are measured;
    # a fingertip's nearest object geom is searched in order of those spheres' separation
    rbound = m.geom_rbound
    pair_a = np.array([a for a, _ in pairs], dtype=int)
    pair_b = np.array([b for _, b in pairs], dtype=int)
    pair_reach = rbound[pair_a] + rbound[pair_b] + SPHERE_SLACK
    pair_open = (rbound[pair_a] <= 0) | (rbound[pair_b] <= 0)  # planes and the like: no sphere bounds them
    table_h = np.array([h for h, _ in on_table], dtype=int)
    table_reach = rbound[table_h] + SPHERE_SLACK
    table_open = rbound[table_h] <= 0
    obj_ids = np.array(obj, dtype=int)
    tip_ids = np.array(tip_geoms, dtype=int)
    tip_reach = rbound[tip_ids][:, None] + rbound[obj_ids][None, :] + SPHERE_SLACK

    def within(dist: float) -> np.ndarray:
        diff = d.geom_xpos[pair_a] - d.geom_xpos[pair_b]
        apart = np.sqrt(np.einsum("ij,ij->i", diff, diff)) - pair_reach
        return np.nonzero(pair_open | (apart <= dist))[0]

    def above_table(dist: float) -> np.ndarray:
        if not len(table_h):
            return table_h
        top = d.geom_xpos[table[0]][2] + m.geom_size[table[0]][2]
        low = d.geom_xpos[table_h, 2] - table_reach - top
        return np.nonzero(table_open | (low <= dist))[0]

    def nearest(distmax: float) -> list[float]:
        """Each fingertip geom's least distance to the object's geoms (as the min over all of them)."""
        if len(obj_ids) == 1:
            return [mujoco.mj_geomDistance(m, d, int(g), int(obj_ids[0]), distmax, ft) for g in tip_ids]
        diff = d.geom_xpos[tip_ids][:, None, :] - d.geom_xpos[obj_ids][None, :, :]
        apart = np.sqrt(np.einsum("ijk,ijk->ij", diff, diff)) - tip_reach
        apart[:, rbound[obj_ids] <= 0] = -np.inf
        out = []
        for g, row in zip(tip_ids, apart):
            best = np.inf
            for k in np.argsort(row, kind="stable"):
                if row[k] >= best:
                    break  # this geom and the rest are no nearer than the nearest found
                best = min(best, mujoco.mj_geomDistance(m, d, int(g), int(obj_ids[k]), distmax, ft))
            out.append(best)
        return out

    def residual(q):
        d.qpos[qadr] = q
        rt.apply_couplings(d.qpos)  # mimic joints follow their source
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        mujoco.mj_tendon(m, d)
        tips = np.array([getattr(d, kind)(el).xpos for el, kind in sites])
        r = (tips - targets).ravel()
        pen = [0.0] * (len(pairs) + len(on_table))
        for i in within(clearance):  # the others are farther apart: their terms are 0
            a, b = pairs[i]
            pen[i] = stiff * PENALTY * max(0.0, clearance - mujoco.mj_geomDistance(m, d, a, b, 0.05, ft))
        for i in above_table(clearance):
            h, t = on_table[i]
            pen[len(pairs) + i] = stiff * PENALTY * max(0.0, clearance - table_gap(m, d, h, t))
        gap = [stiff * NEAR * max(0.0, g - near) for g in nearest(0.2)]
        length = d.ten_length[limited]
        ten = 100.0 * (np.maximum(0, t_lo - length) + np.maximum(0, length - t_hi))
        return np.concatenate([r, pen, gap, ten, 1e-3 * (q - q_start)])

    sol = least_squares(residual, np.clip(q_start, lo, hi), bounds=(lo, hi), diff_step=1e-4, max_nfev=max_nfev)
    residual(sol.x)
    mujoco.mj_forward(m, d)
    tips = np.array([getattr(d, kind)(el).xpos for el, kind in sites])
    gaps = {}
    for finger in near_fingers:
        g = m.geom(rt.robot.fingertips[finger][1]).id
        gaps[finger] = float(min(mujoco.mj_geomDistance(m, d, g, o, 0.1, ft) for o in obj))
    min_obj = float(min(mujoco.mj_geomDistance(m, d, h, o, 0.1, ft) for h in hand for o in obj))
    min_tab = float(min((table_gap(m, d, h, t) for h, t in on_table), default=np.inf))
    return PregraspResult(sol.x.copy(), np.linalg.norm(tips - targets, axis=1), gaps, min_obj, min_tab, tuple(rt.tip_fingers))


def static_object(parts: list, pos: np.ndarray, quat: np.ndarray):
    """Callback adding convex part meshes (files, object frame) as a static body at (pos, quat wxyz);
    returns (callback, geom names)."""
    names = [f"object_hull_{i:03d}" for i in range(len(parts))]

    def add(spec):
        body = spec.worldbody.add_body(name="object", pos=list(map(float, pos)), quat=list(map(float, quat)))
        for name, f in zip(names, parts):
            spec.add_mesh(name=name, file=str(f), scale=[1, 1, 1])
            body.add_geom(name=name, type=mujoco.mjtGeom.mjGEOM_MESH, meshname=name, contype=1, conaffinity=1)

    return add, names


def transfer_pregrasp(source: RobotSpec, source_qpos: np.ndarray, target: RobotSpec, obstacles, object_geoms: list[str], clearance: float = PREGRASP_CLEARANCE, offset=None) -> PregraspResult:
    """Source robot pre-grasp -> its keypoints (FK) -> the target robot's pre-grasp near the same object.

    No hand-size scaling (the object is the same size for both hands); the wrist keypoint is
    weighted low so the target's wrist moves to let its fingertips reach. ``offset`` [m] moves
    the keypoints with a task placed elsewhere for the target robot."""
    kp, names = fk_keypoints(source, source_qpos)
    if offset is not None:
        kp = kp + np.asarray(offset, dtype=float)
    cfg = RetargetConfig(scale=1.0, tolerance=1e-3, max_iters=200, clearance=0.0)
    # fingers the source hand lacks (D'Manus has no middle finger) are left free
    rt = Retargeter(target, source=source, config=cfg, obstacles=obstacles, avoid=tuple(object_geoms), require_all_tips=False)
    q0 = rt.rest.copy()
    wrist = {n: v for n, v in zip(source.joints, source_qpos) if n in target.wrist_joints}
    for i, n in enumerate(target.joints):
        if n in wrist:
            lo, hi = rt.model.joint(n).range
            q0[i] = np.clip(wrist[n], lo, hi)
    return best_of_starts(rt, kp[0], names, object_geoms, q0, clearance, free=lambda: Retargeter(target, source=source, config=cfg, require_all_tips=False))


def transfer_trajectory(
    source: RobotSpec,
    source_qpos: np.ndarray,
    target: RobotSpec,
    fps: float,
    q0: np.ndarray | None = None,
    config: RetargetConfig = RetargetConfig(),
    offset=None,
    require_all_tips: bool = True,
    progress: bool = False,
):
    """A source robot's joint trajectory (N, nq) -> its keypoints (FK, moved by ``offset`` [m]) ->
    the target robot's trajectory by keypoint IK, warm-started at ``q0`` (e.g. its pre-grasp)."""
    from task_compiler.retarget.keypoints import KeypointTrajectory

    kp, names = fk_keypoints(source, source_qpos)
    if offset is not None:
        kp = kp + np.asarray(offset, dtype=float)
    rt = Retargeter(target, source=source, config=config, require_all_tips=require_all_tips)
    return rt.trajectory(KeypointTrajectory(kp, names, fps), q0=q0, progress=progress)


def best_of_starts(rt: Retargeter, kp: np.ndarray, names: tuple[str, ...], object_geoms: list[str], q0: np.ndarray, clearance: float, free=None) -> PregraspResult:
    """A few starts: as given, the fingertip targets pushed outwards from their centre (room for
    thicker fingertips), the hand lifted 3 cm; the best by the pre-grasp conditions wins. If none
    meets them and ``free`` (a callable building the same IK without the object) is given, one more: the pose that
    reaches the targets ignoring the object, refined out of it (a hand that starts inside the
    object, where the collision-avoiding IK backs away from the targets). If still none meets
    them, each result is refined again with the conditions' terms STIFFER (the first to meet them
    ends it)."""
    score = lambda r: r.score(clearance=clearance)  # noqa: E731
    centre = kp.mean(axis=0)
    starts = [(0.0, 0.0), (0.01, 0.0), (0.02, 0.0), (0.0, 0.03), (0.02, 0.03)]  # (push [m], lift [m])
    tried: list[tuple[np.ndarray, PregraspResult]] = []  # (the keypoints it aimed at, result)
    for push, lift in starts:
        k = kp + push * (kp - centre) / (np.linalg.norm(kp - centre, axis=1, keepdims=True) + 1e-9)
        qs = _lifted(rt, q0, lift) if lift else q0
        tried.append((k, solve_pregrasp(rt, k, names, object_geoms, q0=qs, clearance=clearance)))
        if score(tried[-1][1]) < 0.05:
            return tried[-1][1]
    if free is not None:
        q_free = free().pregrasp(kp, names, q0=q0, restarts=3).qpos[0]
        tried.append((kp, solve_pregrasp(rt, kp, names, object_geoms, q0=q_free, clearance=clearance, refine_only=True)))
    best = min((r for _, r in tried), key=score)
    if best.violation(clearance=clearance) == 0.0:
        return best
    # no start meets the conditions: fingertip targets the hand cannot reach (another hand's
    # pre-grasp) outweigh the clearance and nearness terms. Continue each start's result with
    # those terms stiffer (a penalty method's continuation), until one meets them; the best by
    # the same score wins.
    for k, r in sorted(tried, key=lambda kr: score(kr[1])):
        for w in STIFFER:
            r = solve_pregrasp(rt, k, names, object_geoms, q0=r.qpos, clearance=clearance, refine_only=True, stiff=w)
            best = min(best, r, key=score)
            if best.violation(clearance=clearance) == 0.0:
                return best
    return best


def _lifted(rt: Retargeter, q0: np.ndarray, lift: float) -> np.ndarray:
    """q0 with the wrist slides moved so the hand rises ``lift`` metres in world z. The slides come
    first in the root body, so their axes are fixed in the root's frame (its body_quat)."""
    m = rt.model
    root = m.body(rt.robot.root_body).id
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, m.body_quat[root])
    slides = rt.robot.wrist_joints[:3]
    axes = rot.reshape(3, 3) @ np.stack([m.jnt_axis[m.joint(n).id] for n in slides], axis=1)
    delta = np.linalg.lstsq(axes, np.array([0.0, 0.0, lift]), rcond=None)[0]
    q = q0.copy()
    for n, dv in zip(slides, delta):
        k = rt.robot.joints.index(n)
        q[k] = np.clip(q[k] + dv, *m.joint(n).range)
    return q


def pregrasp_from_fingertips(robot: RobotSpec, targets: dict[str, np.ndarray], obstacles, object_geoms: list[str], clearance: float = PREGRASP_CLEARANCE) -> PregraspResult:
    """A pre-grasp from fingertip targets given by MANO finger (world frame); the robot's
    mapped fingers reach for them, the others stay free."""
    names = tuple(f"{f}_tip" for f in targets if f in robot.finger_map)
    if not names:
        from task_compiler.errors import TaskCompilerError

        raise TaskCompilerError(f"no fingertip target is for a finger {robot.name} has", fix=f"give targets for {', '.join(robot.finger_map)}")
    kp = np.array([targets[n[:-4]] for n in names])
    cfg = RetargetConfig(scale=1.0, wrist_weight=1.0, other_weight=0.0, tolerance=1e-3, max_iters=200)  # fingertip targets and the wrist: nothing else
    rt = Retargeter(robot, source=None, config=cfg, obstacles=obstacles, avoid=tuple(object_geoms))
    return best_of_starts(rt, kp, names, object_geoms, rt.rest.copy(), clearance)
