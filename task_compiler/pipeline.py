"""Wire the stages and cache each by content hash (the cache itself: cache.py).

A stage's key is sha256 of (stage name, stage version, config, input hashes, tool
versions). A hit (an intact cache entry) skips the stage function entirely.
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass, field
from functools import lru_cache
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import task_compiler
from task_compiler.bundle import schema as bundle_schema
from task_compiler import objects, sources
from task_compiler.cache import Cache, StageKey  # noqa: F401 - Cache: callers import it from here too
from task_compiler.bundle.store import bundle_home, find_up_to_date, lock, next_version, set_latest
from task_compiler.errors import TaskFileError, ValidationError
from task_compiler.hashing import sha256_file, sha256_json
from task_compiler.robots import RobotSpec, get_robot
from task_compiler.taskspec import TaskSpec, load_task_file
from task_compiler.types import Demonstration, ObjectTrajectory, SourceFile

# Stage implementations (mujoco, trimesh, coacd, scipy) are imported inside the
# functions that run them, so a fully cached compile never pays for their import.

BUNDLE_STAGE_VERSION = 3


def _norm(name: str) -> str:
    return name.lower().replace("-", "_").replace(".", "_")


@lru_cache(maxsize=1)
def _installed() -> dict[str, str]:
    """name -> version from the ``*.dist-info`` folder names on sys.path (fast: no METADATA parsing)."""
    import sys

    found: dict[str, str] = {}
    for entry in sys.path:
        try:
            names = os.listdir(entry or ".")
        except OSError:
            continue
        for n in names:
            if n.endswith(".dist-info") and "-" in n:
                dist, _, ver = n[: -len(".dist-info")].partition("-")
                found.setdefault(_norm(dist), ver)
    return found


def _version(name: str) -> str:
    v = _installed().get(_norm(name))
    if v is not None:
        return v
    from importlib import metadata

    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return "absent"


def tool_versions(*names: str) -> dict[str, str]:
    return {n: _version(n) for n in names}


# ---------------------------------------------------------------- stage keys


def source_key(spec: TaskSpec, obj: StageKey | None = None) -> StageKey:
    """obj: the objects stage's key when already computed (a TCDM source depends on its object model)."""
    if spec.source == "grab":
        g = spec.raw["grab"]
        config = {"source": "grab", "data": spec.sha256, "task_id": str(spec.task_id), "control": spec.control.to_dict(), "max_seconds": g["max_seconds"], "up": g["up"]}
        return StageKey("source", sources.STAGE_VERSIONS["grab"], config, {}, tool_versions("numpy", "scipy", "trimesh", "smplx", "torch"))
    if spec.source == "adroit":
        config = {"source": "adroit", "data": spec.sha256, "task_id": str(spec.task_id), "control": spec.control.to_dict(), **spec.raw["adroit"]}
        config.pop("file")
        return StageKey("source", sources.STAGE_VERSIONS["adroit"], config, {}, tool_versions("numpy", "scipy", "mujoco", "gymnasium-robotics"))
    if spec.source == "tcdm":
        config = {"source": "tcdm", "file": spec.sha256, "task_id": str(spec.task_id), "control": spec.control.to_dict(), "object_model": (obj or objects_key(spec)).inputs.get("model")}
        return StageKey("source", sources.STAGE_VERSIONS["tcdm"], config, {}, tool_versions("numpy", "scipy", "mujoco"))
    config = {
        "source": spec.source,
        "task_id": str(spec.task_id),
        "robot": spec.robot,
        "trajectory": spec.raw.get("trajectory"),
        "pregrasp": spec.raw.get("pregrasp"),
        "control": spec.control.to_dict(),
        "licence": spec.licence,
    }
    return StageKey("source", sources.STAGE_VERSIONS[spec.source] if spec.source in sources.STAGE_VERSIONS else 0, config, {}, tool_versions("numpy", "scipy"))


def objects_key(spec: TaskSpec, src: StageKey | None = None) -> StageKey:
    """src: the source stage's key when already computed (suite objects are placed by the source)."""
    inputs = {}
    if spec.object.shape == "mesh":
        f = Path(spec.object.params["file"])
        inputs["mesh"] = sha256_file(f) if f.is_file() else "missing"
    if spec.object.shape == "mjcf":
        from task_compiler.objects.mjcf_object import model_files

        inputs["model"] = sha256_json({p.name: sha256_file(p) for p in model_files(Path(spec.object.params["xml"]))})
    if spec.object.shape == "suite":  # placed as the chosen demonstration places it (source stage)
        from task_compiler.sources.adroit import suite_xml

        inputs["model"] = sha256_file(suite_xml(spec.object.params["env"]))
        inputs["source"] = (src or source_key(spec)).digest
    return StageKey("objects", objects.STAGE_VERSION, spec.object.to_config(), inputs, tool_versions("numpy", "trimesh", "coacd"))


def robot_model_hash(robot: RobotSpec) -> str:
    return sha256_json({p.name: sha256_file(p) for p in robot.source.files()})


def bundle_key(spec: TaskSpec, robot: RobotSpec, src: StageKey, obj: StageKey, rt: StageKey | None = None) -> StageKey:
    config = {"robot": robot.name, "control": spec.control.to_dict(), "reward": spec.reward.to_dict(), "task_id": str(spec.task_id), "description": spec.description}
    inputs = {"source": src.digest, "objects": obj.digest, "robot_model": robot_model_hash(robot)}
    if rt is not None:
        inputs["retarget"] = rt.digest
    tools = tool_versions("task-compiler", "mujoco", "gymnasium-robotics")
    return StageKey("bundle", BUNDLE_STAGE_VERSION, config, inputs, tools)


# ---------------------------------------------------------------- stages


def run_source(spec: TaskSpec, out: Path) -> None:
    import numpy as np

    if spec.source == "animator":
        from task_compiler.sources import animator

        demo = animator.load(spec)
    elif spec.source == "tcdm":
        from task_compiler.sources import tcdm

        demo = tcdm.load(spec)
    elif spec.source == "adroit":
        from task_compiler.sources import adroit

        demo = adroit.load(spec)
    elif spec.source == "grab":
        from task_compiler.sources import grab

        demo = grab.load(spec)
    else:
        raise TaskFileError(f"source '{spec.source}' not supported", where=spec.path, fix="use source = \"animator\" (or compile a TCDM task .npz)")
    tr = demo.trajectory
    extra = {k: v for k, v in (("hand_qpos", demo.hand_qpos), ("object_joint_qpos", demo.object_joint_qpos), ("human_keypoints", demo.human_keypoints), ("contact_targets", demo.contact_targets)) if v is not None}
    np.savez(out / "demo.npz", time=tr.time, position=tr.position, quaternion=tr.quaternion, **extra)
    meta = {
        "task_id": demo.task_id,
        "robot": demo.robot,
        "pregrasp_joints": demo.pregrasp_joints,
        "pregrasp_fingertips": demo.pregrasp_fingertips,
        "sources": [s.to_dict() for s in demo.sources],
        "source_kind": demo.source_kind,
        "notes": list(demo.notes),
        "hand_joints": list(demo.hand_joints),
        "object_joints": list(demo.object_joints),
        "scene_placement": demo.scene_placement,
    }
    (out / "demo.json").write_text(json.dumps(meta, indent=2))


def load_source(folder: Path) -> Demonstration:
    import numpy as np

    meta = json.loads((folder / "demo.json").read_text())
    with np.load(folder / "demo.npz", allow_pickle=False) as z:
        traj = ObjectTrajectory(time=z["time"], position=z["position"], quaternion=z["quaternion"])
        extra = {k: z[k] for k in ("hand_qpos", "object_joint_qpos", "human_keypoints", "contact_targets") if k in z.files}
    return Demonstration(
        task_id=meta["task_id"],
        trajectory=traj,
        robot=meta["robot"],
        pregrasp_joints=meta["pregrasp_joints"],
        pregrasp_fingertips={k: tuple(v) for k, v in meta["pregrasp_fingertips"].items()} if meta.get("pregrasp_fingertips") else None,
        sources=tuple(SourceFile(**s) for s in meta["sources"]),
        source_kind=meta["source_kind"],
        notes=tuple(meta["notes"]),
        hand_joints=tuple(meta.get("hand_joints", ())),
        object_joints=tuple(meta.get("object_joints", ())),
        scene_placement=meta.get("scene_placement"),
        **extra,
    )


def pregrasp_vector(robot: RobotSpec, joints: dict[str, float] | None, model_ranges: dict[str, tuple[float, float]], where: Path, clip: list | None = None):
    """Joint values by name -> (nq,) array in robot.joints order; unnamed joints take the rest pose.

    clip: None refuses values outside a joint's range; a list clips them and records
    (joint, value, clipped) in it (recorded data such as TCDM's exceeds soft limits)."""
    import numpy as np

    joints = dict(joints or {})
    unknown = sorted(set(joints) - set(robot.joints))
    if unknown:
        raise TaskFileError(
            f"pre-grasp names joint '{unknown[0]}' which robot '{robot.name}' does not have",
            where=where,
            fix=f"known joints: {', '.join(robot.joints)}",
        )
    q = np.zeros(robot.nq)
    for i, name in enumerate(robot.joints):
        lo, hi = model_ranges[name]
        v = joints.get(name, robot.rest_pose.get(name, float(np.clip(0.0, lo, hi))))
        if not (lo - 1e-9 <= v <= hi + 1e-9):
            if clip is None:
                raise TaskFileError(f"pre-grasp {name} = {v} outside its range [{lo}, {hi}]", where=where, fix=f"set {name} within [{lo}, {hi}]")
            clip.append((name, v, float(np.clip(v, lo, hi))))
            v = float(np.clip(v, lo, hi))
        q[i] = v
    return q


# ---------------------------------------------------------------- compile


@dataclass
class CompileResult:
    bundle: Path
    status: str  # "written" | "up to date"
    hits: dict[str, bool]
    seconds: float
    warnings: list[str] = field(default_factory=list)
    report_table: str = ""


RETARGET_STAGE_VERSION = 7
PREGRASP_CLEARANCE = 0.005  # [m] hand-object clearance of a transferred pre-grasp
#: How far the object's lowest point may be from the table top at t = 0 [m], per source: authored
#: keyframes must rest (2 mm); recorded tracks carry mocap noise (TCDM's frame 0 is up to ~3 mm off).
RESTING_TOLERANCE = {"animator": 0.002, "tcdm": 0.005, "grab": 0.005}


def retarget_key(spec: TaskSpec, robot: RobotSpec, src: StageKey, obj: StageKey) -> StageKey | None:
    """The pre-grasp IK stage: fingertip targets (any robot); a joint label for another robot
    (transfer); a recorded label on its own robot (repair: recorded pre-grasps touch their object
    or break the hand's tendon couplings, e.g. most of TCDM's; the refine keeps them near)."""
    pre = spec.raw.get("pregrasp") or {}
    gn = spec.raw.get("grabnet")
    by_tips = "fingertips" in pre
    recorded = spec.source == "tcdm"  # TCDM's labels need repair; tele-op states are physical
    if "keypoints" in pre or gn:  # a human hand (GRAB, GrabNet): every robot is solved by IK
        mode = "keypoints"
    elif not pre or (not by_tips and robot.name == spec.robot and not recorded):
        return None
    else:
        mode = "fingertips" if by_tips else ("repair" if robot.name == spec.robot else "transfer")
    config = {"mode": mode, "to": robot.name, "clearance": PREGRASP_CLEARANCE}
    inputs = {"source": src.digest, "objects": obj.digest, "to_model": robot_model_hash(robot)}
    if gn:
        config.update(grasps=gn["grasps_sha256"], grasp_index=gn.get("index"), mano=gn["mano_sha256"])
    if mode in ("repair", "transfer"):
        config["from"] = spec.robot
        inputs["from_model"] = robot_model_hash(get_robot(spec.robot))
    return StageKey("retarget", RETARGET_STAGE_VERSION, config, inputs, tool_versions("mujoco", "mink", "daqp", "scipy"))


def stage_keys(spec: TaskSpec, robot: RobotSpec) -> dict[str, StageKey]:
    # each key once: suite objects follow the source, a TCDM source follows its object model
    if spec.object.shape == "suite":
        src = source_key(spec)
        obj = objects_key(spec, src)
    else:
        obj = objects_key(spec)
        src = source_key(spec, obj)
    keys = {"source": src, "objects": obj}
    rt = retarget_key(spec, robot, src, obj)
    if rt is not None:
        keys["retarget"] = rt
    keys["bundle"] = bundle_key(spec, robot, src, obj, rt)
    return keys


#: margin kept inside a robot's reachable box when an articulated task is placed for it [m]
REACH_MARGIN = 0.03


def task_offset(robot: RobotSpec, demo: Demonstration, obj: dict[str, Any], qpos=None):
    """Where an articulated object's task is placed for ``robot`` [m]: (0, 0, 0) on the robot it
    was recorded with (the DAPG door on Adroit, whose mount is the suite's); for another hand the
    whole task (object, trajectory, the source hand's keypoints) is translated by the least that
    brings the trajectory inside that hand's reachable box (the gate's, fingers at ``qpos``),
    minus REACH_MARGIN."""
    import mujoco
    import numpy as np

    from task_compiler.bundle.validate import reachable_box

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


def run_transfer(spec: TaskSpec, robot: RobotSpec, src_dir: Path, obj_dir: Path, out: Path) -> None:
    """Transfer the labelled pre-grasp onto ``robot`` (FK -> keypoint IK -> clearance refine)."""
    import numpy as np
    from scipy.spatial.transform import Rotation

    from task_compiler.objects import suite
    from task_compiler.retarget.pregrasp import pregrasp_from_fingertips, static_object, transfer_pregrasp, transfer_trajectory

    demo = load_source(src_dir)
    obj = json.loads((obj_dir / objects.OBJECT_JSON).read_text())
    tr = demo.trajectory
    if obj.get("kind") == "articulated":
        start = dict(zip(demo.object_joints, map(float, demo.object_joint_qpos[0])))
        add = suite.frozen_obstacle(obj_dir / obj["fragment"], start)
        names = suite.geom_names(obj_dir / obj["fragment"])
    else:
        add, names = static_object([obj_dir / p["file"] for p in obj["parts"]], tr.position[0], tr.quaternion[0])
    pre_cfg = spec.raw.get("grabnet") or {}
    report_extra: dict[str, Any] = {}
    if pre_cfg or demo.human_keypoints is not None:
        from task_compiler.retarget.ik import RetargetConfig, Retargeter
        from task_compiler.retarget.keypoints import MANO_KEYPOINTS, KeypointTrajectory
        from task_compiler.retarget.pregrasp import best_of_starts

        rt = Retargeter(robot, source=None, config=RetargetConfig(other_weight=0.05, tolerance=1e-3, max_iters=200), obstacles=add, avoid=tuple(names), require_all_tips=False)
        if pre_cfg:  # Learned: GrabNet's predictions, ranked by the pre-grasp score
            candidates = grabnet_candidates(pre_cfg, obj, obj_dir, tr.position[0], tr.quaternion[0])
            ranked = []
            for i, cand in candidates:
                r = best_of_starts(rt, cand.keypoints, MANO_KEYPOINTS, names, rt.rest.copy(), PREGRASP_CLEARANCE)
                ranked.append((r.score(clearance=PREGRASP_CLEARANCE), i, r, cand))
            ranked.sort(key=lambda x: x[0])
            _, best_i, res, cand = ranked[0]
            origin = f"GrabNet prediction {best_i} of {len(candidates)} (opened {cand.opened:.0%}, backed off {cand.backoff * 1000:.0f} mm)"
            report_extra["grabnet_ranking"] = [{"index": i, "score": sc, "line": r.line()} for sc, i, r, _ in ranked]
        else:
            res = best_of_starts(rt, demo.human_keypoints[0], MANO_KEYPOINTS, names, rt.rest.copy(), PREGRASP_CLEARANCE)
            origin = "the MoCap hand (MANO keypoints at the pre-grasp frame)"
        if demo.human_keypoints is not None:
            hand = Retargeter(robot, source=None).trajectory(KeypointTrajectory(demo.human_keypoints, MANO_KEYPOINTS, 1.0 / spec.control.control_dt), q0=res.qpos)
            np.save(out / "hand_qpos.npy", hand.qpos)
            report_extra["hand_trajectory"] = hand.report()
    elif demo.pregrasp_fingertips:
        q0 = tr.quaternion[0]
        rot = Rotation.from_quat([q0[1], q0[2], q0[3], q0[0]])
        targets = {f: tr.position[0] + rot.apply(np.asarray(v)) for f, v in demo.pregrasp_fingertips.items()}
        res = pregrasp_from_fingertips(robot, targets, add, names, clearance=PREGRASP_CLEARANCE)
        origin = "fingertip targets"
    else:
        source = get_robot(demo.robot)
        m = source.build().compile()
        if demo.source_kind == "animator":
            q = pregrasp_vector(source, demo.pregrasp_joints, {n: tuple(map(float, m.joint(n).range)) for n in source.joints}, spec.path)
        else:  # recorded states may exceed soft joint limits: their keypoints are what the hand did
            q = np.array([float(demo.pregrasp_joints.get(n, 0.0)) for n in source.joints])
        res = transfer_pregrasp(source, q, robot, add, names, clearance=PREGRASP_CLEARANCE)
        offset = task_offset(robot, demo, obj, res.qpos)
        if np.any(offset):  # out of this hand's reach where it was recorded: place the task for it and solve again
            add = suite.frozen_obstacle(obj_dir / obj["fragment"], start, offset)
            res = transfer_pregrasp(source, q, robot, add, names, clearance=PREGRASP_CLEARANCE, offset=offset)
            report_extra["offset"] = [float(x) for x in offset]
        origin = f"the {source.name} label" + (" (repaired: clearance, tendon limits)" if source.name == robot.name else "")
    np.save(out / "pregrasp_qpos.npy", res.qpos)
    report = {"from": origin, "to": robot.name, "tip_gap_m": res.tip_gap, "min_clearance_m": res.min_clearance, "tip_residual_m": res.tip_residual.tolist(), "line": res.line()}
    report.update(report_extra)
    if demo.hand_qpos is not None and demo.robot != robot.name and demo.human_keypoints is None:  # the demonstrated hand motion (DeepMimic's reference)
        from task_compiler.retarget.ik import RetargetConfig

        source = get_robot(demo.robot)
        traj = transfer_trajectory(source, demo.hand_qpos_in(source.joints), robot, 1.0 / spec.control.control_dt, q0=res.qpos,
                                   config=RetargetConfig(scale=1.0, wrist_weight=0.05, other_weight=0.01), offset=report_extra.get("offset"), require_all_tips=False)
        np.save(out / "hand_qpos.npy", traj.qpos)
        report["hand_trajectory"] = traj.report()
    (out / "report.json").write_text(json.dumps(report, indent=2))


def pregrasp_source(spec: TaskSpec) -> str:
    """The paper's pre-grasp categories: MoCap (GRAB), Tele-Op (ADROIT), Labeled (keyframes, TCDM's s_0), Learned (GrabNet)."""
    if spec.raw.get("grabnet"):
        return "Learned"
    return {"grab": "MoCap", "adroit": "Tele-Op"}.get(spec.source, "Labeled")


def grabnet_candidates(pre_cfg: dict[str, Any], obj: dict[str, Any], obj_dir: Path, pos, quat):
    """GrabNet pre-grasps (index, Pregrasp) with keypoints moved to the object's start pose."""
    import dataclasses

    import numpy as np
    import trimesh
    from scipy.spatial.transform import Rotation

    from task_compiler.sources import grabnet

    if obj.get("kind") == "articulated" or not obj.get("visual"):
        raise TaskFileError("GrabNet pre-grasps need a free object with a mesh", fix="drop --grasp for this task")
    mesh = trimesh.load(obj_dir / obj["visual"], force="mesh", process=False)
    grasps = grabnet.read_grasps(pre_cfg["grasps"])
    rot = Rotation.from_quat([quat[1], quat[2], quat[3], quat[0]])
    out = []
    for i, p in grabnet.pregrasps(grasps, pre_cfg["mano"], mesh, PREGRASP_CLEARANCE, pre_cfg.get("index")):
        out.append((i, dataclasses.replace(p, keypoints=rot.apply(p.keypoints) + np.asarray(pos))))
    return out


def compile_task(
    task_file: Path | TaskSpec,
    robot_name: str | None,
    out_root: Path,
    cache: Cache,
    allow_warnings: bool = True,
    tcdm_root: Path | None = None,
    fidelity: str | None = None,
) -> CompileResult:
    """Compile one task (a TOML file, a TCDM task .npz, or a TaskSpec, e.g. ADROIT's) onto one
    robot; returns where the bundle is and what was cached.

    fidelity: for a TCDM task file, "tcdm" (the default on the file's own robot: TCDM's models,
    physics and s_0, see ``sources/tcdm_profile.py``) or "compiler" (our models, repaired
    pre-grasp; the only choice onto another robot)."""
    t0 = time.perf_counter()
    spec = load_spec(task_file, tcdm_root)
    fidelity = resolve_fidelity(spec, robot_name, fidelity)
    if fidelity == "tcdm":
        from task_compiler.sources import tcdm_profile

        return tcdm_profile.compile_profile(spec, out_root, tcdm_root, allow_warnings=allow_warnings)
    robot = get_robot(robot_name or spec.robot)
    keys = stage_keys(spec, robot)
    hits: dict[str, bool] = {}

    src_dir, hits["source"] = cache.run(keys["source"], lambda out: run_source(spec, out))

    def run_objects(out: Path) -> None:
        from dataclasses import replace

        from task_compiler.objects.build import build_object

        obj_spec = spec.object
        if obj_spec.shape == "suite":
            placement = json.loads((src_dir / "demo.json").read_text()).get("scene_placement") or {}
            obj_spec = replace(obj_spec, params={**obj_spec.params, "placement": placement})
        build_object(obj_spec, out)

    obj_dir, hits["objects"] = cache.run(keys["objects"], run_objects)
    rt_dir = None
    if "retarget" in keys:
        rt_dir, hits["retarget"] = cache.run(keys["retarget"], lambda out: run_transfer(spec, robot, src_dir, obj_dir, out))

    home = bundle_home(out_root, str(spec.task_id), robot.name)
    with lock(home):  # one writer per task/robot at a time: a concurrent compile finds this one's bundle
        return _assemble(spec, robot, keys, hits, src_dir, obj_dir, rt_dir, home, cache, allow_warnings, t0)


def _assemble(spec, robot, keys, hits, src_dir, obj_dir, rt_dir, home, cache, allow_warnings, t0) -> CompileResult:
    """The bundle stage (under the store's lock): up to date, or a new version written and validated."""
    existing = find_up_to_date(home, keys["bundle"].digest)
    if existing is not None:
        hits["bundle"] = True
        cache.record_run(str(spec.task_id), robot.name, keys)
        set_latest(home, existing.name)
        return CompileResult(existing, "up to date", hits, time.perf_counter() - t0)
    hits["bundle"] = False

    import numpy as np
    import trimesh

    from task_compiler.bundle.writer import write_bundle

    from task_compiler.bundle.scene import build_scene, scene_xml
    from task_compiler.sources import animator

    demo = load_source(src_dir)
    obj = json.loads((obj_dir / objects.OBJECT_JSON).read_text())
    articulated = obj.get("kind") == "articulated"
    resting_tol = RESTING_TOLERANCE.get(demo.source_kind, RESTING_TOLERANCE["animator"])
    if not articulated:  # an articulated object hangs on its joints: the gate checks its start state instead
        # resting is judged on the collision parts (what touches the table), as the gate does
        hull_vertices = np.concatenate([trimesh.load(obj_dir / p["file"], force="mesh", process=False).vertices for p in obj["parts"]])
        animator.check_resting(demo.trajectory, hull_vertices, spec.path, tol=resting_tol)
    robot_model = robot.build().compile()
    ranges = {n: tuple(map(float, robot_model.joint(n).range)) for n in robot.joints}
    notes = list(demo.notes)
    if spec.source == "tcdm":
        notes.append("compiler profile: our robot model, table and physics; the pre-grasp repaired by IK" + (f" (the TCDM profile needs the file's own robot, {spec.robot})" if robot.name != spec.robot else ""))
    retarget_figures: dict[str, float] = {}
    if rt_dir is not None:
        pre = np.load(rt_dir / "pregrasp_qpos.npy", allow_pickle=False)
        rt_report = json.loads((rt_dir / "report.json").read_text())
        retarget_figures["pregrasp_tip_residual_max"] = float(max(rt_report["tip_residual_m"]))
        if "hand_trajectory" in rt_report:
            retarget_figures["hand_trajectory_median"] = float(rt_report["hand_trajectory"]["median_m"])
        notes.append(f"pre-grasp solved by IK from {rt_report['from']}: {rt_report['line']}")
    else:
        clipped: list = [] if demo.source_kind != "animator" else None
        pre = pregrasp_vector(robot, demo.pregrasp_joints, ranges, spec.path, clip=clipped)
        if clipped:
            notes.append("pre-grasp clipped into joint ranges: " + ", ".join(f"{n} {v:.3f} -> {c:.3f}" for n, v, c in clipped))
    offset = np.asarray(rt_report["offset"]) if rt_dir is not None and "offset" in rt_report else np.zeros(3)
    if np.any(offset):
        tr = ObjectTrajectory(time=demo.trajectory.time, position=demo.trajectory.position + offset, quaternion=demo.trajectory.quaternion)
        notes.append(f"task placed for {robot.name}'s reach: moved by ({offset[0]:+.3f}, {offset[1]:+.3f}, {offset[2]:+.3f}) m (object, trajectory and the source hand together)")
    else:
        tr = demo.trajectory
    if articulated:
        from task_compiler.objects.suite import PREFIX

        object_start = {PREFIX + n: float(v) for n, v in zip(demo.object_joints, demo.object_joint_qpos[0])}
    else:
        object_start = np.concatenate([tr.position[0], tr.quaternion[0]])
    scene_spec, files = build_scene(robot, obj, obj_dir, spec.control, pre, object_start, focus=tr.position[0] if articulated else None, offset=offset)
    model = scene_spec.compile()
    xml = scene_xml(scene_spec, files)
    bundle_files: dict[str, Any] = {bundle_schema.SCENE: xml}
    for rel, src in files.values():
        bundle_files[f"meshes/{rel}"] = Path(src)

    version = next_version(home)
    manifest = {
        **manifest_identity(spec, version, keys["bundle"].digest, ("mujoco", "numpy", "scipy", "trimesh", "coacd", "gymnasium-robotics")),
        "stages": {name: {"key": k.digest, "version": k.version} for name, k in keys.items()},
        "sources": [s.to_dict() for s in demo.sources]
        + [{"path": p.name, "sha256": sha256_file(p), "licence": robot.source.licence, "role": "robot model"} for p in robot.source.files()],
        "provenance": {"source_kind": demo.source_kind, "pregrasp_source": pregrasp_source(spec), "notes": notes, "robot_model": robot.source.description},
        "control": {**spec.control.to_dict(), "integrator": "implicitfast"},
        "reward": spec.reward.to_dict(),
        "robot": {
            "name": robot.name,
            "joints": list(robot.joints),
            "wrist_joints": list(robot.wrist_joints),
            "actuators": [model.actuator(i).name for i in range(model.nu)],
            "fingertips": {k: list(v) for k, v in robot.fingertips.items()},
            "keypoints": [list(k) for k in robot.keypoints],
            "finger_map": dict(robot.finger_map),
            "root_body": robot.root_body,
            "nq": robot.nq,
            "nu": int(model.nu),
        },
        "object": {
            "name": obj["name"],
            "shape": obj["shape"],
            "kind": "articulated" if articulated else "free",
            "body": obj["body"] if articulated else "object",
            "joint": None if articulated else "object_root",
            **({"joints": obj["joints"], "roots": obj["roots"], "mass_body": obj["mass_body"]} if articulated else {}),
            "mass_properties": obj["mass_properties"],
            "mass_from": obj["mass_from"],
            "mass_source": obj["mass_source"],
            "exact_mesh_mass": obj["exact_mesh_mass"],
            "hulls_mass": obj["hulls_mass"],
            "visual": f"meshes/object/{obj['visual']}" if obj["visual"] else None,
            "parts": [{"file": f"meshes/object/{p['file']}", "volume": p["volume"]} for p in obj["parts"]],
            "decomposition": None if articulated else obj.get("decomposition") or {"tool": "coacd", "threshold": obj["threshold"]},
            "repair": obj["repair"],
        },
        "scene": bundle_schema.SCENE,
        "reference": bundle_schema.REFERENCE,
        "length": len(tr),
        "validation": {"resting_tolerance": resting_tol, **({"retarget": retarget_figures} if retarget_figures else {})},
    }
    arrays = {
        "time": tr.time,
        "object_pos": tr.position,
        "object_quat": tr.quaternion,
        "pregrasp_qpos": pre,
    }
    if articulated:
        arrays["object_joint_qpos"] = np.asarray(demo.object_joint_qpos, dtype=float)
    if demo.hand_qpos is not None and demo.robot == robot.name:
        arrays["hand_qpos"] = demo.hand_qpos_in(robot.joints)
    elif rt_dir is not None and (rt_dir / "hand_qpos.npy").is_file():
        arrays["hand_qpos"] = np.load(rt_dir / "hand_qpos.npy", allow_pickle=False)
        hr = rt_report["hand_trajectory"]
        notes.append(f"hand trajectory retargeted from {demo.robot} by keypoint IK: fingertip residual median {hr['median_m'] * 1000:.1f} mm")
    if demo.human_keypoints is not None:
        arrays["human_keypoints"] = demo.human_keypoints
    if demo.contact_targets is not None:  # by MANO finger -> the robot's fingertips (manifest order)
        from task_compiler.robots.spec import MANO_FINGERS

        by_robot = {v: k for k, v in robot.finger_map.items()}
        arrays["contact_targets"] = np.stack([demo.contact_targets[:, MANO_FINGERS.index(by_robot[f])] for f in robot.fingertips], axis=1)
    report_holder: dict[str, Any] = {}
    gate = make_gate(manifest, arrays, spec.path, allow_warnings, report_holder,
                     fix="fix the task file (run task-compiler validate on a bundle for the full table)", strict_fix="fix it or drop --strict")

    dest = write_bundle(home / version, manifest, arrays, bundle_files, check=gate)
    set_latest(home, version)
    cache.record_run(str(spec.task_id), robot.name, keys)
    rep = report_holder["report"]
    return CompileResult(dest, "written", hits, time.perf_counter() - t0, [w.name for w in rep.warnings], rep.table())


def manifest_identity(spec: TaskSpec, version: str, build_key: str, tools: tuple[str, ...]) -> dict[str, Any]:
    """The manifest's first keys: what the bundle is, when and by what it was made."""
    return {
        "task_id": str(spec.task_id),
        "version": version,
        "description": spec.description,
        "created": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "compiler": {"name": "task-compiler", "version": task_compiler.__version__},
        "tools": tool_versions(*tools),
        "build_key": build_key,
    }


def make_gate(manifest: dict[str, Any], arrays: dict[str, Any], where: Path, allow_warnings: bool, holder: dict[str, Any], fix: str, strict_fix: str):
    """The writer's check: the validation gate on the temporary bundle folder; a hard failure (or a
    warning with --strict) raises one line naming the check; the report lands in ``holder``."""
    from task_compiler.bundle.validate import validate

    def gate(tmp: Path) -> dict[str, str]:
        rep = validate(tmp, {**manifest, "scene": bundle_schema.SCENE}, arrays)
        holder["report"] = rep
        if not rep.ok:
            f = rep.failures[0]
            raise ValidationError(f"validation failed: {f.name} ({f.value}; limit {f.limit}{'; ' + f.message if f.message else ''})", where=where, fix=fix)
        if rep.warnings and not allow_warnings:
            w = rep.warnings[0]
            raise ValidationError(f"validation warning in strict mode: {w.name} ({w.value}; limit {w.limit})", where=where, fix=strict_fix)
        if rep.warnings:  # recorded with the bundle (the TCDM profile keeps what TCDM's labels break)
            manifest.setdefault("validation", {})["warnings"] = [f"{w.name}: {w.value}" for w in rep.warnings]
        return {bundle_schema.VALIDATION: rep.to_json()}

    return gate


def resolve_fidelity(spec: TaskSpec, robot_name: str | None, fidelity: str | None) -> str:
    """The profile a compile uses: "tcdm" for a TCDM task file on its own robot unless asked
    otherwise; "compiler" for everything else."""
    from task_compiler.bundle.schema import FIDELITIES

    if fidelity is not None and fidelity not in FIDELITIES:
        raise TaskFileError(f"fidelity '{fidelity}' unknown", fix=f"known: {', '.join(FIDELITIES)}")
    own = robot_name is None or robot_name == spec.robot
    if spec.source != "tcdm":
        if fidelity == "tcdm":
            raise TaskFileError("--fidelity tcdm is for TCDM task files", where=spec.path, fix="drop --fidelity, or compile a TCDM trajectories/*.npz")
        return "compiler"
    if fidelity == "tcdm" and not own:
        raise TaskFileError(f"the TCDM profile uses TCDM's own {spec.robot} model; this file cannot be compiled onto {robot_name} in it", where=spec.path,
                            fix="use --fidelity compiler to transfer the task onto another robot")
    return fidelity or ("tcdm" if own else "compiler")


# ---------------------------------------------------------------- status


@dataclass
class StageStatus:
    stage: str
    fresh: bool
    reasons: list[str]


def load_spec(task_file: Path | TaskSpec, tcdm_root: Path | None = None, tcdm_decompose: str = "as-is", allow_outside: bool = False) -> TaskSpec:
    """A task file (TOML) or a TCDM task file (.npz; its object's convex pieces "as-is" or "coacd");
    a TaskSpec (an ADROIT or GRAB task built by its source) as it is."""
    if isinstance(task_file, TaskSpec):
        return task_file
    if Path(task_file).suffix == ".npz":
        from task_compiler.sources import tcdm

        return tcdm.task_spec(task_file, tcdm_root, decompose=tcdm_decompose)
    return load_task_file(task_file, allow_outside=allow_outside)


def status(task_file: Path | TaskSpec, robot_name: str | None, out_root: Path, cache: Cache, tcdm_root: Path | None = None) -> list[StageStatus]:
    """Which stages would run on the next compile, and why."""
    spec = load_spec(task_file, tcdm_root)
    robot = get_robot(robot_name or spec.robot)
    keys = stage_keys(spec, robot)
    last = cache.last_run(str(spec.task_id), robot.name) or {}
    out = []
    for name, key in keys.items():
        if name == "bundle":
            fresh = find_up_to_date(bundle_home(out_root, str(spec.task_id), robot.name), key.digest) is not None
        else:
            fresh = cache.has(key)
        reasons: list[str] = []
        damaged = None if name == "bundle" or not cache.path(key).exists() else Cache.check(cache.path(key))
        if damaged:
            reasons = [f"cache entry damaged ({damaged}): rebuilt on the next compile"]
        elif not fresh:
            if name in last:
                reasons = key.diff(last[name]) or ["output missing from the cache"]
            else:
                reasons = ["never compiled"]
        out.append(StageStatus(name, fresh, reasons))
    return out
