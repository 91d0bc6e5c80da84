"""The TCDM-faithful profile: a TCDM task file compiled onto its own robot *is* TCDM's task.

What the bundle then holds, each as TCDM's env has it (``tcdm/envs``):

- the scene of ``tcdm_scene.build`` (TCDM's table, robot model with its actuators, gains and
  control ranges, the object with its 3 slides + 3 hinges, armature, friction loss, margins and
  convex pieces, TCDM's physics options), as ``scene.mjb`` (the compiled model, bit for bit) and
  ``scene.xml`` (readable; MuJoCo's XML writer keeps 6 digits, so it is near but not exact);
- TCDM's gravity compensation (``qfrc_applied = qfrc_bias`` on the robot's dofs, once per control
  step) and dm_control's stepping (``mj_step2``, ``mj_step`` x (n - 1), ``mj_step1``);
- the initial state ``s_0`` as stored, robot and object, position and velocity, for both
  modes (``initialized``; ``motion_planned``: TCDM's env starts from the stored planned state, it
  does not replay the actions; they are kept as ``tcdm_approach_actions``); no IK repair;
- the reference as stored: the object's centre of mass (``object_com``, TCDM's
  ``object_translation``) and orientation (no sign change), the file's ``length`` as the episode
  length, the episode ending (terminated) at the end of the reference;
- the gate's contact and start-pose checks as warnings (TCDM's labels touch their objects).
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np

from task_compiler.quat import rotation as quat_rotation

PROFILE_STAGE_VERSION = 1
SCENE_MJB = "scene.mjb"


def profile_key(spec, root: Path, wrist_arm: str | None = None, wrist_servo: str = "model"):
    """The bundle key of a TCDM-profile compile: the task file and every TCDM model file read (and
    the arm whose wrist limits it takes, where one is asked for)."""
    from task_compiler.cache import StageKey
    from task_compiler.hashing import sha256_file, sha256_json
    from task_compiler.sources import tcdm, tcdm_scene
    from task_compiler.tools import tool_versions

    t = tcdm.load_tcdm_task(spec.path)
    scene = tcdm_scene.build(root, t.robot, t.object_name, t.name.partition("_")[2])
    files = {str(p.relative_to(root)) if p.is_relative_to(root) else str(p): sha256_file(p) for p in scene.files}
    config = {"fidelity": "tcdm", "task_id": str(spec.task_id), "robot": t.robot, "file": spec.sha256, "reward": spec.reward.to_dict()}
    if _start_velocity(spec) != "as-stored":  # TCDM's own start keeps its key
        config["start_velocity"] = _start_velocity(spec)
    if wrist_arm not in (None, "none"):  # TCDM's unlimited wrist keeps its key
        from task_compiler.robots.wrist import wrist_limits

        config["wrist_arm"] = wrist_arm
        config["wrist_limits"] = wrist_limits(wrist_arm).to_dict()  # what the limits are and how they apply, as the compiler profile's key
        if wrist_servo != "model":  # the model's servo keeps its key
            from task_compiler.robots.wrist import wrist_servo as servo_of

            config["wrist_servo"] = servo_of(wrist_arm, wrist_servo).to_dict()
        if spec.retime:
            from task_compiler.bundle import retime

            config["retime"] = retime.key_config()
    key = StageKey("bundle", PROFILE_STAGE_VERSION, config, {"tcdm_models": sha256_json(files)}, tool_versions("task-compiler", "mujoco"))
    task_rel = spec.path.resolve().relative_to(root) if spec.path.resolve().is_relative_to(root) else None
    read = {**files, **({task_rel.as_posix(): spec.sha256} if task_rel else {})}
    return key, t, scene, read


def _start_velocity(spec) -> str:
    return getattr(spec.config, "start_velocity", "as-stored")


def _planned_qvel(spec, t, nv: int) -> np.ndarray:
    """The motion_planned start velocity: the file's (every released file repeats its planned
    positions there, so TCDM's env starts moving at qvel = qpos), or zero for ``rest``."""
    if t.motion_planned_qvel is None or _start_velocity(spec) == "rest":
        return np.zeros(nv)
    return t.motion_planned_qvel


def _joint_values(quat_base: np.ndarray, pos_base: np.ndarray, com_local: np.ndarray, com: np.ndarray, quat: np.ndarray) -> np.ndarray:
    """The 6 object joints (slides x, y, z; hinges x, y, z in that chain) that put the body's
    centre of mass at ``com`` with orientation ``quat`` (wxyz): (N, 6)."""

    rb = quat_rotation(quat_base)
    r = quat_rotation(quat)
    origin = com - r.apply(com_local)
    slides = rb.inv().apply(origin - pos_base)
    hinges = (rb.inv() * r).as_euler("XYZ")
    return np.concatenate([slides, hinges], axis=1)


def compile_profile(spec, out_root: Path, root: Path | None = None, allow_warnings: bool = True, wrist_arm: str | None = None, wrist_servo: str = "model"):
    """Compile a TCDM task file (a TaskSpec from ``tcdm.task_spec``) in the TCDM profile.
    ``wrist_arm``: TCDM's model with that arm's wrist force, torque and speed limits
    (``robots/wrist.py``), and with ``spec.retime`` TCDM's reference retimed within that arm's
    speed (``bundle/retime.py``); None or "none": TCDM's unlimited wrist. ``wrist_servo`` "arm":
    the wrist servos with that arm's flange stiffness (``robots/wrist.stiffen_wrist``)."""
    from task_compiler.bundle.assemble import CompileResult
    from task_compiler.bundle.store import bundle_home, find_up_to_date, lock, set_latest
    from task_compiler.sources import tcdm_data

    t0 = time.perf_counter()
    tree = tcdm_data.find(root, spec.path)
    root = tree.path
    key, t, scene, read = profile_key(spec, root, wrist_arm, wrist_servo)
    tcdm_data.check_shipped(read, tree)
    home = bundle_home(out_root, str(spec.task_id), t.robot)
    with lock(home):  # one writer per task/robot at a time
        existing = find_up_to_date(home, key.digest)
        if existing is not None:
            set_latest(home, existing.name)
            return CompileResult(existing, "up to date", {"bundle": True}, time.perf_counter() - t0)
        return _write(spec, t, scene, key, home, root, allow_warnings, t0, tcdm_data.provenance(read, tree), wrist_arm, wrist_servo)


def _write(spec, t, scene, key, home: Path, root: Path, allow_warnings: bool, t0: float, data_provenance: dict, wrist_arm: str | None = None, wrist_servo: str = "model"):
    """The TCDM-profile bundle, written as a new version (under the store's lock)."""
    import mujoco

    from task_compiler.bundle import schema as bundle_schema
    from task_compiler.bundle.assemble import CompileResult, make_gate, manifest_identity
    from task_compiler.bundle.store import next_version, set_latest
    from task_compiler.bundle.writer import write_bundle
    from task_compiler.errors import TaskFileError
    from task_compiler.hashing import sha256_file
    from task_compiler.robots.wrist import limit_wrist, servo_record, stiffen_wrist, wrist_limits
    from task_compiler.robots.wrist import wrist_servo as servo_of
    from task_compiler.sources import tcdm

    sp = scene.spec
    limits = wrist_limits(wrist_arm) if wrist_arm else None
    limit_wrist(sp, scene.robot_joints[:6], limits)
    servo = servo_of(wrist_arm, wrist_servo) if wrist_arm else None
    if servo is not None:  # the arm-stiff servo's damping is implicit only under implicitfast (robots/wrist.py)
        sp.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    stiffen_wrist(sp, scene.robot_joints[:6], servo, spec.path)
    model0 = sp.compile()
    nq_robot = len(scene.robot_joints)
    qpos0 = t.initialized_qpos
    qvel0 = t.initialized_qvel if t.initialized_qvel is not None else np.zeros(model0.nv)
    if len(qpos0) != model0.nq or len(qvel0) != model0.nv:
        raise TaskFileError(
            f"s_0 holds {len(qpos0)} positions and {len(qvel0)} velocities; TCDM's {t.robot} scene has nq {model0.nq}, nv {model0.nv}",
            where=spec.path,
            fix="is this file for this robot? (its name's prefix picks the robot)",
        )
    # fingertip sites (no mass, no contact: the physics is unchanged) for the gate, planner and renderer
    for finger, (body, _) in scene.fingertips.items():
        sp.body(body).add_site(name=f"{scene.robot_prefix}tc_{finger}_tip", size=[0.004, 0, 0], rgba=[1, 0.3, 0.3, 0.0], group=4)
    from task_compiler.bundle.scene import CAMERAS, PREGRASP_KEY, look_at

    for name, pos, target in CAMERAS:
        if name in {c.name for c in sp.cameras}:  # TCDM's table has its own "side" view
            continue
        sp.worldbody.add_camera(name=name, pos=pos, quat=look_at(np.array(pos), np.array(target)), fovy=45)
    model = sp.compile()
    lo, hi = model.actuator_ctrlrange.T
    act_q = np.array([qpos0[model.jnt_qposadr[j]] for j in model.actuator_trnid[:, 0]])
    sp.add_key(name=PREGRASP_KEY, qpos=qpos0.tolist(), qvel=qvel0.tolist(), ctrl=np.clip(act_q, lo, hi).tolist())
    model = sp.compile()

    tracked = model.body(scene.tracked).id
    com_local = model.body_ipos[tracked].copy()

    quat = np.asarray(t.object_quat, dtype=float)
    com = np.asarray(t.object_pos, dtype=float)
    unit = quat / np.linalg.norm(quat, axis=1, keepdims=True)
    origin = com - quat_rotation(unit).apply(com_local)
    n = len(com)
    length = int(t.length)
    control_dt = scene.timestep * t.substeps
    obj_adr = [model.joint(j).qposadr[0] for j in scene.object_joints]
    if len(scene.object_joints) == 6 and scene.tracked == scene.mass_body:
        mb = model.body(scene.mass_body).id
        parent = model.body_parentid[mb]
        assert model.body_parentid[parent] == 0 and not np.any(model.body_pos[parent]), "the object's holder body sits at the world origin"
        joint_q = _joint_values(model.body_quat[mb].copy(), model.body_pos[mb].copy(), com_local, com, unit)
        joint_q[0] = qpos0[obj_adr]
    else:  # hammer-strike: the tracked body is a site-like point on the hammer; its start state is s_0's
        joint_q = np.repeat(qpos0[obj_adr][None], n, axis=0)
    arrays: dict[str, np.ndarray] = {
        "time": np.arange(n) * control_dt,
        "object_pos": origin,
        "object_quat": quat,
        "object_com": com,
        "pregrasp_qpos": qpos0[:nq_robot].copy(),
        "object_joint_qpos": joint_q,
        "start_qpos": qpos0,
        "start_qvel": qvel0,
        "planned_qpos": t.motion_planned_qpos,
        "planned_qvel": _planned_qvel(spec, t, model.nv),
    }
    if t.motion_planned_actions is not None:
        arrays["tcdm_approach_actions"] = t.motion_planned_actions
    retimed = _retime(arrays, limits, control_dt, length) if spec.retime and limits is not None else None
    if retimed is not None:
        n, length = len(arrays["time"]), retimed[1]

    # the bundle's files: the exact compiled model, and the readable scene with its meshes
    import tempfile

    with tempfile.TemporaryDirectory() as tmpd:
        mjb = Path(tmpd) / SCENE_MJB
        mujoco.mj_saveModel(model, str(mjb), None)
        mjb_bytes = mjb.read_bytes()
    files: dict[str, tuple[str, Path]] = {}
    used: set[str] = set()
    for mesh in sp.meshes:
        src = Path(mesh.file)
        rel = f"tcdm/{src.parent.name}/{src.name}"
        k = 1
        while rel in used:  # the same file name in two folders
            rel = f"tcdm/{src.parent.name}_{k}/{src.name}"
            k += 1
        used.add(rel)
        files[mesh.name] = (rel, src)
    from task_compiler.bundle.scene import scene_xml

    xml = scene_xml(sp, files)
    bundle_files: dict[str, Any] = {bundle_schema.SCENE: xml, SCENE_MJB: mjb_bytes}
    for rel, src in files.values():
        bundle_files[f"meshes/{rel}"] = src
    tm = model.body(scene.mass_body).id
    diag, off = _full_inertia(model, tm)
    nu = int(model.nu)
    version = next_version(home)
    notes = (
        [
            f"TCDM profile: TCDM's {t.robot} model, table, object and physics options from the TCDM clone at {root}",
            f"s_0 as stored (no IK repair); episode length {int(t.length)} of {len(com)} frames (the file's length)",
        ]
        + (["motion_planned starts at rest (--tcdm-start-velocity rest): the file's planned velocity, a copy of its positions, set to zero"] if _start_velocity(spec) == "rest" else [])
        + ([retimed[0]] if retimed is not None else [])
        + scene.notes
    )
    manifest = {
        **manifest_identity(spec, version, key.digest, ("mujoco", "numpy", "scipy")),
        "fidelity": "tcdm",
        "stages": {"bundle": {"key": key.digest, "version": key.version}},
        "sources": [{"path": spec.path.name, "sha256": spec.sha256, "licence": tcdm.TCDM_LICENCE, "role": "TCDM task file (object trajectory, s_0)"}]
        + [
            {"path": str(p.relative_to(root)) if p.is_relative_to(root) else p.name, "sha256": sha256_file(p), "licence": "TCDM clone (MIT; meshes Apache-2.0 / MIT)", "role": "TCDM model file"}
            for p in scene.files
            if p.suffix == ".xml"
        ],
        "provenance": {
            "source_kind": "tcdm",
            "pregrasp_source": "Labeled",
            "notes": notes,
            "robot_model": f"TCDM's {t.robot} (base.xml + actuators.xml from the TCDM tree)",
            "tcdm_data": data_provenance,
        },
        "control": {
            "timestep": scene.timestep,
            "substeps": int(t.substeps),
            "control_dt": control_dt,
            "gravity_compensation": {"kind": "qfrc_bias", "dofs": nu},
            "stepping": "dm_control",
            "integrator": "implicitfast" if servo is not None else "euler",
        },
        "episode": {"length": length, "data_substeps": 1, "end": "terminate", **_task_randomization(t, model)},
        "reward": spec.reward.to_dict(),
        "robot": {
            "name": t.robot,
            "joints": scene.robot_joints,
            "wrist_joints": scene.robot_joints[:6],
            **({"wrist_limits": limits.to_dict()} if limits else {}),
            **({"wrist_servo": {**servo.to_dict(), "joints": servo_record(model, scene.robot_joints[:6])}} if servo else {}),
            "actuators": [model.actuator(i).name for i in range(nu)],
            "fingertips": {f: [f"{scene.robot_prefix}tc_{f}_tip", g] for f, (_, g) in scene.fingertips.items()},
            "keypoints": [[b[len(scene.robot_prefix) :], "body", b] for b in scene.bodies],
            "tcdm_bodies": scene.bodies,
            "finger_map": {f: f for f in scene.fingertips},
            "root_body": scene.robot_prefix,
            "nq": nq_robot,
            "nu": nu,
            "mount": "axial",
        },
        "object": {
            "name": t.object_name,
            "shape": "mjcf",
            "kind": "articulated",
            "body": scene.tracked,
            "joint": None,
            "joints": scene.object_joints,
            "roots": scene.object_roots,
            "mass_body": scene.mass_body,
            "mass_properties": {"mass": float(model.body_mass[tm]), "com": model.body_ipos[tm].tolist(), "inertia": diag + off, "volume": None, "density": None},
            "mass_from": "tcdm",
            "mass_source": "TCDM's object XML (density 1250 over its convex pieces, as MuJoCo computes it)",
            "exact_mesh_mass": None,
            "hulls_mass": float(model.body_mass[tm]),
            "visual": None,
            "parts": [],
            "decomposition": {"tool": "as-is", "note": "TCDM's convex pieces"},
            "repair": None,
        },
        "scene": bundle_schema.SCENE,
        "scene_binary": SCENE_MJB,
        "scene_names": {"table_geom": scene.table_geom},
        "reference": bundle_schema.REFERENCE,
        "length": n,
        "validation": {"profile": "tcdm", "resting_tolerance": 0.005},
    }
    if limits is not None:  # the arm's flange acceleration with this hand (schema 13)
        manifest["robot"]["wrist_limits"] = limits.with_acceleration(model, manifest, spec.path).to_dict()
    report_holder: dict[str, Any] = {}
    gate = make_gate(
        manifest,
        arrays,
        spec.path,
        allow_warnings,
        report_holder,
        fix="the TCDM file or clone is damaged; compare with the TCDM repository",
        strict_fix="drop --strict (TCDM's labels touch their objects)",
    )

    dest = write_bundle(home / version, manifest, arrays, bundle_files, check=gate)
    set_latest(home, version)
    rep = report_holder["report"]
    return CompileResult(dest, "written", {"bundle": False}, time.perf_counter() - t0, [w.name for w in rep.warnings], rep.table())


#: the TCDM profile's per-frame reference arrays a retiming samples anew (object_quat by slerp, time rebuilt)
PER_FRAME = ("object_pos", "object_com", "object_joint_qpos")


def _retime(arrays: dict[str, np.ndarray], limits, dt: float, length: int) -> tuple[str, int] | None:
    """TCDM's reference retimed within the arm's speed along its centre-of-mass track (what the
    reward follows; ``bundle/retime.py``), in place; returns the note and the new episode length
    (the new frames up to the file's last scored one), or None for a track within the limits."""
    from task_compiler.bundle import retime

    plan = retime.plan(arrays["object_com"], arrays["object_quat"], dt, *limits.rates())
    if not plan.changed:
        return None
    retime.resample(arrays, plan, PER_FRAME, dt)
    new_length = int(np.searchsorted(plan.index, length - 1 + 1e-9, side="right"))
    return f"TCDM's {plan.note()} ({limits.arm}); episode length {length} -> {new_length}", new_length


def _full_inertia(model, b: int) -> tuple[list[float], list[float]]:
    """(ixx, iyy, izz), (ixy, ixz, iyz) of a body's inertia about its COM in the body frame."""
    import mujoco

    r = np.zeros(9)
    mujoco.mju_quat2Mat(r, model.body_iquat[b])
    r = r.reshape(3, 3)
    full = r @ np.diag(model.body_inertia[b]) @ r.T
    return [float(full[0, 0]), float(full[1, 1]), float(full[2, 2])], [float(full[0, 1]), float(full[0, 2]), float(full[1, 2])]


def _task_randomization(t, model) -> dict:
    """TCDM's per-reset draws where the task has them (dmanus_sim2real): ``randomization`` for
    the manifest's episode (the runtime draws them as TCDM does), else nothing."""
    from task_compiler.errors import BundleError
    from task_compiler.sources import tcdm

    r = tcdm.SIM2REAL
    if t.name != r["file"]:
        return {}
    geoms = [model.geom(g).name for g in range(model.ngeom) if model.geom(g).name.split("/")[-1] == r["geom"]]
    if len(geoms) != 1:
        raise BundleError(f"dmanus_sim2real: {len(geoms)} geoms named {r['geom']} in the scene", fix="the TCDM crackerbox model changed: update sources/tcdm.SIM2REAL")
    return {
        "randomization": {
            "kind": "tcdm_sim2real",
            "geom": geoms[0],
            "friction": [list(x) for x in r["friction"]],
            "half_width": list(r["half_width"]),
            "priority": r["priority"],
            "source": "TCDM tcdm/envs/suite/tcdm.py Sim2RealMimicTask.initialize_episode",
        }
    }
