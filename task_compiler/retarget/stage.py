"""The retarget stage: the pre-grasp (and, where the source has one, the hand's motion) solved by
IK for the target robot, cached as pregrasp_qpos.npy + report.json (+ hand_qpos.npy).

One function per way a pre-grasp arrives (``key`` records which):

- ``from_grabnet``: GrabNet's predicted MANO hands (Learned), the best by the pre-grasp score;
- ``from_mocap``: the recorded MANO hand at the pre-grasp frame (GRAB's MoCap);
- ``from_fingertips``: fingertip targets authored in the object's frame;
- ``from_label``: a robot's joint label, transferred onto another robot, or repaired on its own
  (the same transfer with the robot as its own source: recorded labels touch their object or
  break the hand's tendon couplings, e.g. most of TCDM's).

A MoCap hand's whole motion is retargeted too (hand_qpos.npy, DeepMimic's reference).
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from task_compiler.cache import StageKey
from task_compiler.errors import TaskFileError
from task_compiler.quat import rotation as quat_rotation
from task_compiler.robots import RobotSpec, get_robot
from task_compiler.robots import model_hash as robot_model_hash
from task_compiler.robots import pregrasp_vector as robot_pregrasp_vector
from task_compiler.sources import get_source
from task_compiler.sources import stage as source_stage
from task_compiler.tools import tool_versions
from task_compiler.types import PREGRASP_CLEARANCE, Demonstration, GrabNetConfig, StageContext, TaskSpec

if TYPE_CHECKING:
    import numpy as np

    from task_compiler.retarget.pregrasp import PregraspResult
    from task_compiler.sources.grabnet import Pregrasp

# 8: mimic joints coupled in the IK and the refine; human keypoints: wrist and joints weighted low,
# trajectory frames end on a stall; 9: a transfer failing from every start refines out of the object-free solution
STAGE_VERSION = 10
#: margin kept inside a robot's reachable box when an articulated task is placed for it [m]
REACH_MARGIN = 0.03
#: what each ``from_*`` returns: the solved pre-grasp, where it came from (a line), report extras
Solved = tuple["PregraspResult", str, dict[str, Any]]


def key(ctx: StageContext) -> StageKey | None:
    """The pre-grasp IK stage's key, or None where the pre-grasp needs no IK (a physical label on its own robot)."""
    spec, robot, src, obj = ctx.spec, ctx.robot, ctx.keys["source"], ctx.keys["objects"]
    pre = spec.pregrasp or {}
    gn = spec.grabnet
    by_tips = "fingertips" in pre
    recorded = get_source(spec.source).label_needs_repair  # TCDM's labels need repair; tele-op states are physical
    if "keypoints" in pre or gn:  # a human hand (GRAB, GrabNet): every robot is solved by IK
        mode = "keypoints"
    elif not pre or (not by_tips and robot.name == spec.robot and not recorded):
        return None
    else:
        mode = "fingertips" if by_tips else ("repair" if robot.name == spec.robot else "transfer")
    config = {"mode": mode, "to": robot.name, "clearance": spec.pregrasp_clearance}
    inputs = {"source": src.digest, "objects": obj.digest, "to_model": robot_model_hash(robot)}
    if gn:
        config.update(grasps=gn.grasps_sha256, grasp_index=gn.index, mano=gn.mano_sha256)
    if mode in ("repair", "transfer"):
        config["from"] = spec.robot
        inputs["from_model"] = robot_model_hash(get_robot(spec.robot))
    return StageKey("retarget", STAGE_VERSION, config, inputs, tool_versions("mujoco", "mink", "daqp", "scipy"))


@dataclass
class _Obstacles:
    """The object as the IK sees it: MjSpec geoms to add, their names, and an articulated object's start joints."""

    add: Callable[..., Any]
    names: tuple[str, ...]
    start: dict[str, float] | None = None


def _obstacles(demo: Demonstration, obj: dict[str, Any], obj_dir: Path) -> _Obstacles:
    from task_compiler.objects import suite
    from task_compiler.retarget.pregrasp import static_object

    tr = demo.trajectory
    if obj.get("kind") == "articulated":
        start = dict(zip(demo.object_joints, map(float, demo.object_joint_qpos[0])))
        return _Obstacles(suite.frozen_obstacle(obj_dir / obj["fragment"], start), tuple(suite.geom_names(obj_dir / obj["fragment"])), start)
    add, names = static_object([obj_dir / p["file"] for p in obj["parts"]], tr.position[0], tr.quaternion[0])
    return _Obstacles(add, tuple(names))


@dataclass(frozen=True)
class Retargeted:
    """The stage's output: the pre-grasp, the solve's report (its source, residuals, the task's
    placement ``offset``, the hand trajectory's figures) and the hand's retargeted motion."""

    pregrasp_qpos: np.ndarray
    report: dict[str, Any]
    hand_qpos: np.ndarray | None = None

    @property
    def offset(self) -> np.ndarray:
        """Where the task was moved for the robot's reach [m] (zero when it was not)."""
        import numpy as np

        return np.asarray(self.report.get("offset", np.zeros(3)), dtype=float)


def load(folder: Path) -> Retargeted:
    """The stage's output as ``run`` wrote it."""
    import numpy as np

    hand = folder / "hand_qpos.npy"
    return Retargeted(
        np.load(folder / "pregrasp_qpos.npy", allow_pickle=False),
        json.loads((folder / "report.json").read_text()),
        np.load(hand, allow_pickle=False) if hand.is_file() else None,
    )


def run(ctx: StageContext, out: Path) -> None:
    """Solve the pre-grasp for ``ctx.robot`` the way its source gives it, and write it into ``out``."""
    import numpy as np

    from task_compiler.objects import stage as objects_stage

    spec, robot, obj_dir = ctx.spec, ctx.robot, ctx.dirs["objects"]
    demo = source_stage.load(ctx.dirs["source"])
    obj = objects_stage.load(obj_dir)
    ob = _obstacles(demo, obj, obj_dir)
    if spec.grabnet is not None:
        res, origin, extra = from_grabnet(robot, demo, obj, obj_dir, ob, spec.grabnet, spec.pregrasp_clearance)
    elif demo.human_keypoints is not None:
        res, origin, extra = from_mocap(robot, demo, ob, spec.pregrasp_clearance)
    elif demo.pregrasp_fingertips:
        res, origin, extra = from_fingertips(robot, demo, ob, spec.pregrasp_clearance)
    else:
        res, origin, extra = from_label(spec, robot, demo, obj, obj_dir, ob)
    if demo.human_keypoints is not None:  # the MoCap hand's whole motion (DeepMimic's reference)
        from task_compiler.retarget.ik import Retargeter
        from task_compiler.retarget.keypoints import KeypointTrajectory
        from task_compiler.robots.spec import MANO_KEYPOINTS

        hand = Retargeter(robot, source=None).trajectory(KeypointTrajectory(demo.human_keypoints, MANO_KEYPOINTS, 1.0 / spec.control.control_dt), q0=res.qpos)
        np.save(out / "hand_qpos.npy", hand.qpos)
        extra["hand_trajectory"] = hand.report()
    np.save(out / "pregrasp_qpos.npy", res.qpos)
    report = {"from": origin, "to": robot.name, "tip_gap_m": res.tip_gap, "min_clearance_m": res.min_clearance, "tip_residual_m": res.tip_residual.tolist(), "line": res.line()}
    report.update(extra)
    if demo.hand_qpos is not None and demo.robot != robot.name and demo.human_keypoints is None:  # the demonstrated hand motion (DeepMimic's reference)
        from task_compiler.retarget.ik import RetargetConfig
        from task_compiler.retarget.pregrasp import transfer_trajectory

        source = get_robot(demo.robot)
        traj = transfer_trajectory(
            source,
            demo.hand_qpos_in(source.joints),
            robot,
            1.0 / spec.control.control_dt,
            q0=res.qpos,
            config=RetargetConfig(scale=1.0),
            offset=extra.get("offset"),
            require_all_tips=False,
        )
        np.save(out / "hand_qpos.npy", traj.qpos)
        report["hand_trajectory"] = traj.report()
    (out / "report.json").write_text(json.dumps(report, indent=2))


def _keypoint_ik(robot: RobotSpec, ob: _Obstacles):
    """The IK both human-hand ways solve with (MANO keypoints onto ``robot``, around the object)."""
    from task_compiler.retarget.ik import RetargetConfig, Retargeter

    return Retargeter(robot, source=None, config=RetargetConfig(wrist_weight=1.0, other_weight=0.05, tolerance=1e-3, max_iters=200), obstacles=ob.add, avoid=ob.names, require_all_tips=False)


def from_grabnet(robot: RobotSpec, demo: Demonstration, obj: dict[str, Any], obj_dir: Path, ob: _Obstacles, grabnet: GrabNetConfig, clearance: float) -> Solved:
    """Learned: GrabNet's predicted MANO hands, each solved onto the robot, the best by the pre-grasp score."""
    from task_compiler.retarget.pregrasp import best_of_starts
    from task_compiler.robots.spec import MANO_KEYPOINTS

    tr, rt = demo.trajectory, _keypoint_ik(robot, ob)
    candidates = grabnet_candidates(grabnet, obj, obj_dir, tr.position[0], tr.quaternion[0], clearance)
    ranked = []
    for i, cand in candidates:
        r = best_of_starts(rt, cand.keypoints, MANO_KEYPOINTS, ob.names, rt.rest.copy(), clearance)
        ranked.append((r.score(clearance=clearance), i, r, cand))
    ranked.sort(key=lambda x: x[0])
    _, best_i, res, cand = ranked[0]
    origin = f"GrabNet prediction {best_i} of {len(candidates)} (opened {cand.opened:.0%}, backed off {cand.backoff * 1000:.0f} mm)"
    return res, origin, {"grabnet_ranking": [{"index": i, "score": sc, "line": r.line()} for sc, i, r, _ in ranked]}


def from_mocap(robot: RobotSpec, demo: Demonstration, ob: _Obstacles, clearance: float) -> Solved:
    """MoCap: the recorded MANO hand at the pre-grasp frame, solved onto the robot."""
    from task_compiler.retarget.pregrasp import best_of_starts
    from task_compiler.robots.spec import MANO_KEYPOINTS

    rt = _keypoint_ik(robot, ob)
    res = best_of_starts(rt, demo.human_keypoints[0], MANO_KEYPOINTS, ob.names, rt.rest.copy(), clearance)
    return res, "the MoCap hand (MANO keypoints at the pre-grasp frame)", {}


def from_fingertips(robot: RobotSpec, demo: Demonstration, ob: _Obstacles, clearance: float) -> Solved:
    """Fingertip targets in the object's frame -> the robot's pre-grasp."""
    import numpy as np

    from task_compiler.retarget.pregrasp import pregrasp_from_fingertips

    tr = demo.trajectory
    q0 = tr.quaternion[0]
    rot = quat_rotation(q0)
    targets = {f: tr.position[0] + rot.apply(np.asarray(v)) for f, v in demo.pregrasp_fingertips.items()}
    return pregrasp_from_fingertips(robot, targets, ob.add, ob.names, clearance=clearance), "fingertip targets", {}


def from_label(spec: TaskSpec, robot: RobotSpec, demo: Demonstration, obj: dict[str, Any], obj_dir: Path, ob: _Obstacles) -> Solved:
    """A robot's joint label -> ``robot`` (FK -> keypoint IK -> clearance refine); an articulated
    task out of the target hand's reach is placed for it (``task_offset``) and solved again."""
    import numpy as np

    from task_compiler.objects import suite
    from task_compiler.retarget.pregrasp import transfer_pregrasp

    source = get_robot(demo.robot)
    m = source.build().compile()
    if demo.source_kind == "animator":
        q = robot_pregrasp_vector(source, demo.pregrasp_joints, {n: tuple(map(float, m.joint(n).range)) for n in source.joints}, spec.path)
    else:  # recorded states may exceed soft joint limits: their keypoints are what the hand did
        q = np.array([float(demo.pregrasp_joints.get(n, 0.0)) for n in source.joints])
    res = transfer_pregrasp(source, q, robot, ob.add, ob.names, clearance=spec.pregrasp_clearance)
    extra: dict[str, Any] = {}
    offset = task_offset(robot, demo, obj, res.qpos)
    if np.any(offset):  # out of this hand's reach where it was recorded: place the task for it and solve again
        add = suite.frozen_obstacle(obj_dir / obj["fragment"], ob.start, offset)
        res = transfer_pregrasp(source, q, robot, add, ob.names, clearance=spec.pregrasp_clearance, offset=offset)
        extra["offset"] = [float(x) for x in offset]
    origin = f"the {source.name} label" + (" (repaired: clearance, tendon limits)" if source.name == robot.name else "")
    return res, origin, extra


def task_offset(robot: RobotSpec, demo: Demonstration, obj: dict[str, Any], qpos: np.ndarray | None = None) -> np.ndarray:
    """Where an articulated object's task is placed for ``robot`` [m]: (0, 0, 0) on the robot it
    was recorded with (the DAPG door on Adroit, whose mount is the suite's); for another hand the
    whole task (object, trajectory, the source hand's keypoints) is translated by the least that
    brings the trajectory inside that hand's reachable box (the gate's, fingers at ``qpos``),
    minus REACH_MARGIN."""
    import mujoco
    import numpy as np

    from task_compiler.world import reachable_box

    if obj.get("kind") != "articulated" or robot.name == demo.robot:
        return np.zeros(3)
    model = robot.build().compile()
    rc = {"wrist_joints": list(robot.wrist_joints), "fingertips": {k: list(v) for k, v in robot.fingertips.items()}}
    lo, hi = reachable_box(model, mujoco.MjData(model), rc, None, None if qpos is None else dict(zip(robot.joints, map(float, qpos))))
    lo, hi = lo + REACH_MARGIN, hi - REACH_MARGIN
    p = demo.trajectory.position
    pmin, pmax = p.min(axis=0), p.max(axis=0)
    shift = np.zeros(3)
    for k in range(3):
        if pmax[k] - pmin[k] > hi[k] - lo[k]:  # cannot fit: centre it
            shift[k] = (lo[k] + hi[k]) / 2 - (pmin[k] + pmax[k]) / 2
        elif pmin[k] < lo[k]:
            shift[k] = lo[k] - pmin[k]
        elif pmax[k] > hi[k]:
            shift[k] = hi[k] - pmax[k]
    return shift


def grabnet_candidates(pre_cfg: GrabNetConfig, obj: dict[str, Any], obj_dir: Path, pos: np.ndarray, quat: np.ndarray, clearance: float = PREGRASP_CLEARANCE) -> list[tuple[int, Pregrasp]]:
    """GrabNet pre-grasps (index, Pregrasp) with keypoints moved to the object's start pose, each
    backed off to ``clearance``."""
    import dataclasses

    import numpy as np
    import trimesh

    from task_compiler.sources import grabnet

    if obj.get("kind") == "articulated" or not obj.get("visual"):
        raise TaskFileError("GrabNet pre-grasps need a free object with a mesh", fix="drop --grasp for this task")
    mesh = trimesh.load(obj_dir / obj["visual"], force="mesh", process=False)
    grasps = grabnet.read_grasps(pre_cfg.grasps)
    rot = quat_rotation(quat)
    out = []
    for i, p in grabnet.pregrasps(grasps, pre_cfg.mano, mesh, clearance, pre_cfg.index):
        out.append((i, dataclasses.replace(p, keypoints=rot.apply(p.keypoints) + np.asarray(pos))))
    return out
