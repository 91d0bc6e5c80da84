"""The bundle stage: the stages' outputs assembled into a versioned bundle (scene, reference,
manifest), checked by the validation gate on a temporary folder and renamed into place.

``key`` names what a bundle depends on; ``assemble`` runs under the store's lock and either finds
an up-to-date version or writes the next one. The TCDM profile (bundle/tcdm_profile.py) writes
its own bundles with ``manifest_identity`` and ``make_gate`` from here.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import task_compiler
from task_compiler.bundle import schema as bundle_schema
from task_compiler.bundle.store import find_up_to_date, next_version, set_latest
from task_compiler.cache import Cache, StageKey
from task_compiler.errors import ValidationError
from task_compiler.hashing import sha256_file
from task_compiler.robots import RobotSpec, pregrasp_vector
from task_compiler.robots import model_hash as robot_model_hash
from task_compiler.robots.wrist import WristLimits, servo_record, wrist_limits, wrist_servo
from task_compiler.sources import get_source
from task_compiler.sources import stage as source_stage
from task_compiler.tools import tool_versions
from task_compiler.types import PREGRASP_CLEARANCE, RESTING_TOLERANCE, ObjectTrajectory, StageContext, TaskSpec

STAGE_VERSION = 3


@dataclass
class CompileResult:
    bundle: Path
    status: str  # "written" | "up to date"
    hits: dict[str, bool]
    seconds: float
    warnings: list[str] = field(default_factory=list)
    report_table: str = ""


def key(ctx: StageContext) -> StageKey:
    """The bundle's build key: the task's settings, the stages' keys and the robot model."""
    spec, robot, src, obj, rt = ctx.spec, ctx.robot, ctx.keys["source"], ctx.keys["objects"], ctx.keys.get("retarget")
    config = {"robot": robot.name, "control": spec.control.to_dict(), "reward": spec.reward.to_dict(), "task_id": str(spec.task_id), "description": spec.description}
    limits = wrist_limits(spec.wrist_arm)
    if limits is not None:  # absent for an unlimited wrist, so such a bundle keeps its schema-6 key
        config["wrist_limits"] = limits.to_dict()
    servo = wrist_servo(spec.wrist_arm, spec.wrist_servo)
    if servo is not None:  # absent for the model's servo, so such a bundle keeps its schema-8 key
        config["wrist_servo"] = servo.to_dict()
    if robot.mount != "axial":  # absent for the axial mount, so such a bundle keeps its schema-7 key
        config["mount"] = robot.mount
    if spec.retime:
        from task_compiler.bundle import retime

        config["retime"] = retime.key_config()
    inputs = {"source": src.digest, "objects": obj.digest, "robot_model": robot_model_hash(robot)}
    if rt is not None:
        inputs["retarget"] = rt.digest
    tools = tool_versions("task-compiler", "mujoco", "gymnasium-robotics")
    return StageKey("bundle", STAGE_VERSION, config, inputs, tools)


def pregrasp_source(spec: TaskSpec) -> str:
    """The paper's pre-grasp categories: MoCap (GRAB), Tele-Op (ADROIT), Labeled (keyframes, TCDM's s_0), Learned (GrabNet)."""
    if spec.grabnet is not None:
        return "Learned"
    return get_source(spec.source).pregrasp_kind


@dataclass
class Inputs:
    """What the bundle is made of: the earlier stages' outputs, loaded, and what follows from them
    (the pre-grasp, the trajectory placed for the robot's reach, the object's start, the notes)."""

    demo: Any  # sources.Demonstration
    obj: dict[str, Any]  # objects: object.json
    retargeted: Any  # retarget.stage.Retargeted, or None where the source's label is the robot's own
    pregrasp: Any  # np.ndarray
    trajectory: ObjectTrajectory
    offset: Any  # np.ndarray [m]
    resting_tol: float
    notes: list[str] = field(default_factory=list)

    @property
    def articulated(self) -> bool:
        return self.obj.get("kind") == "articulated"

    def object_start(self) -> Any:
        """The object's start: its joints' first values (articulated) or its first pose."""
        import numpy as np

        if self.articulated:
            from task_compiler.objects.suite import PREFIX

            return {PREFIX + n: float(v) for n, v in zip(self.demo.object_joints, self.demo.object_joint_qpos[0])}
        return np.concatenate([self.trajectory.position[0], self.trajectory.quaternion[0]])


def load_inputs(ctx: StageContext) -> Inputs:
    """The stages' outputs read back through each stage's ``load``; the resting check; the
    pre-grasp (the retarget stage's, else the source's label for this robot) and the placement."""
    import numpy as np
    import trimesh

    from task_compiler.objects import stage as objects_stage
    from task_compiler.retarget import stage as retarget_stage
    from task_compiler.sources import animator

    spec, robot, obj_dir, rt_dir = ctx.spec, ctx.robot, ctx.dirs["objects"], ctx.dirs.get("retarget")
    demo = source_stage.load(ctx.dirs["source"])
    obj = objects_stage.load(obj_dir)
    resting_tol = RESTING_TOLERANCE.get(demo.source_kind, RESTING_TOLERANCE["animator"])
    if obj.get("kind") != "articulated":  # an articulated object hangs on its joints: the gate checks its start state instead
        # resting is judged on the collision parts (what touches the table), as the gate does
        hull_vertices = np.concatenate([trimesh.load(obj_dir / p["file"], force="mesh", process=False).vertices for p in obj["parts"]])
        animator.check_resting(demo.trajectory, hull_vertices, spec.path, tol=resting_tol)
    notes = list(demo.notes)
    if spec.source == "tcdm":
        notes.append(
            "compiler profile: our robot model, table and physics; the pre-grasp repaired by IK" + (f" (the TCDM profile needs the file's own robot, {spec.robot})" if robot.name != spec.robot else "")
        )
    rt = retarget_stage.load(rt_dir) if rt_dir is not None else None
    if rt is not None:
        pre = rt.pregrasp_qpos
        notes.append(f"pre-grasp solved by IK from {rt.report['from']}: {rt.report['line']}")
        if spec.pregrasp_clearance != PREGRASP_CLEARANCE:
            notes.append(f"pre-grasp clearance {spec.pregrasp_clearance * 1000:g} mm (the default {PREGRASP_CLEARANCE * 1000:g} mm)")
    else:
        robot_model = robot.build().compile()
        ranges = {n: tuple(map(float, robot_model.joint(n).range)) for n in robot.joints}
        clipped: list = [] if demo.source_kind != "animator" else None
        pre = pregrasp_vector(robot, demo.pregrasp_joints, ranges, spec.path, clip=clipped)
        if clipped:
            notes.append("pre-grasp clipped into joint ranges: " + ", ".join(f"{n} {v:.3f} -> {c:.3f}" for n, v, c in clipped))
    offset = rt.offset if rt is not None else np.zeros(3)
    if np.any(offset):
        tr = ObjectTrajectory(time=demo.trajectory.time, position=demo.trajectory.position + offset, quaternion=demo.trajectory.quaternion)
        notes.append(f"task placed for {robot.name}'s reach: moved by ({offset[0]:+.3f}, {offset[1]:+.3f}, {offset[2]:+.3f}) m (object, trajectory and the source hand together)")
    else:
        tr = demo.trajectory
    return Inputs(demo, obj, rt, pre, tr, offset, resting_tol, notes)


def build_arrays(inp: Inputs, robot: RobotSpec, spec_retime: tuple[WristLimits, float] | None = None) -> dict[str, Any]:
    """reference.npz: the object's track, the pre-grasp, and what the source adds (the object's
    joints, the hand's motion, human keypoints, contact targets); a note for a retargeted hand.
    ``spec_retime`` (the wrist's limits, the control step): the reference retimed for that arm."""

    tr = inp.trajectory
    arrays = {"time": tr.time, "object_pos": tr.position, "object_quat": tr.quaternion, "pregrasp_qpos": inp.pregrasp}
    arrays.update(_per_frame(inp, robot))
    if spec_retime is not None:
        _retime(inp, arrays, *spec_retime)
    return arrays


#: the reference's per-frame arrays a retiming samples anew (object_quat by slerp, time rebuilt)
PER_FRAME = ("object_pos", "object_joint_qpos", "hand_qpos", "human_keypoints", "contact_targets")


def _retime(inp: Inputs, arrays: dict[str, Any], limits: WristLimits, dt: float) -> None:
    """Every per-frame array sampled along the reference's retimed frames (``bundle/retime.py``),
    ``inp.trajectory`` replaced, a note added; nothing changes for a track within the limits."""
    from task_compiler.bundle import retime

    tr = inp.trajectory
    plan = retime.plan(tr.position, tr.quaternion, dt, *limits.rates())
    if not plan.changed:
        inp.notes.append(f"reference within {limits.arm}'s speed: not retimed")
        return
    retime.resample(arrays, plan, PER_FRAME, dt)
    inp.trajectory = ObjectTrajectory(time=arrays["time"], position=arrays["object_pos"], quaternion=arrays["object_quat"])
    inp.notes.append(f"{plan.note()} ({limits.arm})")


def _per_frame(inp: Inputs, robot: RobotSpec) -> dict[str, Any]:
    """What the source adds per frame: the object's joints, the hand's motion, human keypoints,
    contact targets (a note for a retargeted hand)."""
    import numpy as np

    demo, rt = inp.demo, inp.retargeted
    arrays: dict[str, Any] = {}
    if inp.articulated:
        arrays["object_joint_qpos"] = np.asarray(demo.object_joint_qpos, dtype=float)
    if demo.hand_qpos is not None and demo.robot == robot.name:
        arrays["hand_qpos"] = demo.hand_qpos_in(robot.joints)
    elif rt is not None and rt.hand_qpos is not None:
        arrays["hand_qpos"] = rt.hand_qpos
        hr = rt.report["hand_trajectory"]
        inp.notes.append(f"hand trajectory retargeted from {demo.robot} by keypoint IK: fingertip residual median {hr['median_m'] * 1000:.1f} mm")
    if demo.human_keypoints is not None:
        arrays["human_keypoints"] = demo.human_keypoints
    if demo.contact_targets is not None:  # by MANO finger -> the robot's fingertips (manifest order)
        from task_compiler.robots.spec import MANO_FINGERS

        by_robot = {v: k for k, v in robot.finger_map.items()}
        arrays["contact_targets"] = np.stack([demo.contact_targets[:, MANO_FINGERS.index(by_robot[f])] for f in robot.fingertips], axis=1)
    return arrays


def build_manifest(ctx: StageContext, version: str, inp: Inputs, model: Any) -> dict[str, Any]:
    """manifest.json: identity, stage keys, sources, provenance, control, reward, the robot's and
    the object's tables, and the validation settings."""
    from task_compiler.bundle.scene import INTEGRATOR_NOTE

    spec, robot, keys = ctx.spec, ctx.robot, ctx.keys
    demo, obj, articulated = inp.demo, inp.obj, inp.articulated
    retarget_figures: dict[str, float] = {}
    if inp.retargeted is not None:
        rep = inp.retargeted.report
        retarget_figures["pregrasp_tip_residual_max"] = float(max(rep["tip_residual_m"]))
        if "hand_trajectory" in rep:
            retarget_figures["hand_trajectory_median"] = float(rep["hand_trajectory"]["median_m"])
    return {
        **manifest_identity(spec, version, keys["bundle"].digest, ("mujoco", "numpy", "scipy", "trimesh", "coacd", "gymnasium-robotics")),
        "stages": {name: {"key": k.digest, "version": k.version} for name, k in keys.items()},
        "sources": [s.to_dict() for s in demo.sources] + [{"path": p.name, "sha256": sha256_file(p), "licence": robot.source.licence, "role": "robot model"} for p in robot.source.files()],
        "provenance": {"source_kind": demo.source_kind, "pregrasp_source": pregrasp_source(spec), "notes": [*inp.notes, INTEGRATOR_NOTE], "robot_model": robot.source.description},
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
            "wrist_limits": None if (limits := wrist_limits(spec.wrist_arm)) is None else limits.to_dict(),
            **({"wrist_servo": {**servo.to_dict(), "joints": servo_record(model, robot.wrist_joints)}} if (servo := wrist_servo(spec.wrist_arm, spec.wrist_servo)) else {}),
            "mount": robot.mount,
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
        "length": len(inp.trajectory),
        "validation": {"resting_tolerance": inp.resting_tol, **({"retarget": retarget_figures} if retarget_figures else {})},
    }


def assemble(ctx: StageContext, home: Path, cache: Cache, allow_warnings: bool, t0: float) -> CompileResult:
    """The bundle stage (under the store's lock): up to date, or a new version written and validated:
    the inputs loaded, the scene built, the arrays and the manifest made, the gate run on the
    temporary folder, the folder renamed into place."""
    spec, robot, keys, hits = ctx.spec, ctx.robot, ctx.keys, ctx.hits
    existing = find_up_to_date(home, keys["bundle"].digest)
    if existing is not None:
        hits["bundle"] = True
        cache.record_run(str(spec.task_id), robot.name, keys)
        set_latest(home, existing.name)
        return CompileResult(existing, "up to date", hits, time.perf_counter() - t0)
    hits["bundle"] = False

    from task_compiler.bundle.scene import build_scene, scene_xml
    from task_compiler.bundle.writer import write_bundle

    inp = load_inputs(ctx)
    tr = inp.trajectory
    scene_spec, files = build_scene(
        robot,
        inp.obj,
        ctx.dirs["objects"],
        spec.control,
        inp.pregrasp,
        inp.object_start(),
        focus=tr.position[0] if inp.articulated else None,
        offset=inp.offset,
        wrist=wrist_limits(spec.wrist_arm),
        wrist_servo=wrist_servo(spec.wrist_arm, spec.wrist_servo),
    )
    model = scene_spec.compile()
    bundle_files: dict[str, Any] = {bundle_schema.SCENE: scene_xml(scene_spec, files)}
    for rel, src in files.values():
        bundle_files[f"meshes/{rel}"] = Path(src)
    retimed = (wrist_limits(spec.wrist_arm), spec.control.control_dt) if spec.retime else None
    arrays = build_arrays(inp, robot, retimed)  # before the manifest: it may add a note (and retime the reference)
    version = next_version(home)
    manifest = build_manifest(ctx, version, inp, model)
    if (limits := wrist_limits(spec.wrist_arm)) is not None:  # the arm's flange acceleration with this hand (schema 13)
        manifest["robot"]["wrist_limits"] = limits.with_acceleration(model, manifest, spec.path).to_dict()
    report_holder: dict[str, Any] = {}
    gate = make_gate(
        manifest, arrays, spec.path, allow_warnings, report_holder, fix="fix the task file (run task-compiler validate on a bundle for the full table)", strict_fix="fix it or drop --strict"
    )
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
        "created": datetime.now(UTC).isoformat(timespec="seconds"),
        "compiler": {"name": "task-compiler", "version": task_compiler.__version__},
        "tools": tool_versions(*tools),
        "build_key": build_key,
    }


def make_gate(manifest: dict[str, Any], arrays: dict[str, Any], where: Path, allow_warnings: bool, holder: dict[str, Any], fix: str, strict_fix: str) -> Callable[[Path], dict[str, str]]:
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
