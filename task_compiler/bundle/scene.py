"""Assemble the task scene (table, robot on its wrist, object) with MjSpec, and write it.

The scene is one self-contained MJCF: every mesh it names lives under ``meshes/``
inside the bundle, and unused materials and textures are pruned.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from task_compiler.errors import BundleError
from task_compiler.mjutil import apply_couplings, joint_couplings
from task_compiler.robots.spec import RobotSpec
from task_compiler.robots.wrist import WristLimits, WristServo, limit_wrist, stiffen_wrist
from task_compiler.types import ControlSettings
from task_compiler.world import OBJECT_BODY, OBJECT_JOINT, PREGRASP_KEY, TABLE_GEOM, TABLE_HALF  # noqa: F401 - the scene's names; their home is world.py

#: The scene's cameras (name, position, target) [m], looking at the object's start: "front" faces the hand
CAMERAS = (
    ("front", [0.0, 0.7, 0.45], [0.0, -0.05, 0.12]),
    ("side", [0.75, -0.15, 0.35], [0.0, -0.1, 0.12]),
    ("top", [0.0, -0.05, 0.95], [0.0, 0.0, 0.05]),
    ("skew", [-0.55, 0.55, 0.55], [0.0, -0.05, 0.12]),
)


#: why the compiler profile integrates with implicitfast (each compiled manifest says it)
INTEGRATOR_NOTE = (
    "integrator implicitfast, not Euler: under smooth random actions (bench/bench_stress.py) a free object knocked into a fast spin "
    "(1000 rad/s) diverged through Euler's explicit Coriolis term (bad qacc on hammer-use1, stanfordbunny-inspect1, dhand-elephant "
    "within 10k steps, and on TCDM's thin flute, 60 g with 2.2e-6 kg m^2 about its axis, in 1 of 24 gate stress runs); none with "
    "implicitfast in 200k steps on any compiled bundle. TCDM's object armature (0.001) also cured the flute but is 4.7x the test "
    "sphere's rotational inertia and changed the planner's results: not used"
)


def _add_environment(spec: mujoco.MjSpec, control: ControlSettings, focus: np.ndarray | None = None) -> None:
    """Table, floor, lights and cameras; the cameras look at the origin, or at ``focus``
    (an articulated object's start, e.g. a door handle 0.4 m up)."""
    spec.option.timestep = control.timestep
    # implicitfast, not Euler: see INTEGRATOR_NOTE (recorded in each manifest's provenance notes)
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.visual.global_.offwidth = 1280
    spec.visual.global_.offheight = 960
    spec.add_texture(name="tc_grid", type=mujoco.mjtTexture.mjTEXTURE_2D, builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER, rgb1=[0.32, 0.34, 0.36], rgb2=[0.26, 0.28, 0.30], width=256, height=256)
    spec.add_texture(name="tc_sky", type=mujoco.mjtTexture.mjTEXTURE_SKYBOX, builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT, rgb1=[0.55, 0.65, 0.75], rgb2=[0.1, 0.1, 0.12], width=256, height=256)
    floor_mat = spec.add_material(name="tc_floor", texrepeat=[8, 8], reflectance=0.05)
    floor_mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "tc_grid"
    spec.add_material(name="tc_table", rgba=[0.62, 0.55, 0.47, 1.0], specular=0.2)
    spec.add_material(name="tc_leg", rgba=[0.3, 0.3, 0.32, 1.0])
    wb = spec.worldbody
    wb.add_light(name="key", pos=[0.6, -0.8, 2.0], dir=[-0.3, 0.4, -1.0], diffuse=[0.7, 0.7, 0.7], castshadow=True)
    wb.add_light(name="fill", pos=[-0.8, 0.6, 1.6], dir=[0.4, -0.3, -1.0], diffuse=[0.35, 0.35, 0.38], castshadow=False)
    wb.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[3, 3, 0.1], pos=[0, 0, -1.0], material="tc_floor")
    table = wb.add_body(name="table")
    table.add_geom(name=TABLE_GEOM, type=mujoco.mjtGeom.mjGEOM_BOX, size=list(TABLE_HALF), pos=[0, 0, -TABLE_HALF[2]], material="tc_table")
    for sx in (-1, 1):
        for sy in (-1, 1):
            table.add_geom(type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[0.03, 0.4875], pos=[0.4 * sx, 0.4 * sy, -0.5375], contype=0, conaffinity=0, material="tc_leg")
    # cameras look at the object's start (the origin); "front" faces the hand
    shift = np.zeros(3) if focus is None else np.array([focus[0], focus[1], max(0.0, focus[2] - 0.12)])
    for name, pos, target in CAMERAS:
        pos, target = np.array(pos), np.array(target)
        if focus is not None:  # a fixed object (a door) stands beyond the hand: look from the hand's side
            pos[1], target[1] = -pos[1], -target[1]
        pos, target = pos + shift, target + shift
        wb.add_camera(name=name, pos=pos.tolist(), quat=look_at(pos, target), fovy=45)


def look_at(pos: np.ndarray, target: np.ndarray, up: np.ndarray = np.array([0.0, 0.0, 1.0])) -> list[float]:
    """Camera quaternion (wxyz) looking from pos at target: camera -z forward, +y up."""
    z = pos - target
    z = z / np.linalg.norm(z)
    if abs(np.dot(z, up)) > 0.999:
        up = np.array([0.0, 1.0, 0.0])
    x = np.cross(up, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.stack([x, y, z], axis=1).ravel())
    return quat.tolist()


def _add_object(spec: mujoco.MjSpec, obj: dict[str, Any], folder: Path) -> dict[str, tuple[str, Path]]:
    """Object body with a free joint, explicit inertial, a visual mesh and convex collision parts."""
    files: dict[str, tuple[str, Path]] = {}
    mp = obj["mass_properties"]
    body = spec.worldbody.add_body(name=OBJECT_BODY, pos=[0, 0, 0])
    body.add_freejoint(name=OBJECT_JOINT)
    body.explicitinertial = True
    body.mass = float(mp["mass"])
    body.ipos = mp["com"]
    body.fullinertia = mp["inertia"]
    rel = f"object/{obj['visual']}"
    spec.add_mesh(name="object_visual", file=str(folder / obj["visual"]), scale=[1, 1, 1])
    files["object_visual"] = (rel, folder / obj["visual"])
    body.add_geom(name="object_visual", type=mujoco.mjtGeom.mjGEOM_MESH, meshname="object_visual", contype=0, conaffinity=0, group=1, rgba=obj["rgba"], mass=0)
    for i, part in enumerate(obj["parts"]):
        mname = f"object_hull_{i:03d}"
        spec.add_mesh(name=mname, file=str(folder / part["file"]), scale=[1, 1, 1])
        files[mname] = (f"object/{part['file']}", folder / part["file"])
        body.add_geom(name=mname, type=mujoco.mjtGeom.mjGEOM_MESH, meshname=mname, group=3, condim=4, friction=obj["friction"], rgba=[0.2, 0.8, 0.2, 0.4], mass=0)
    return files


def _prune_unused(spec: mujoco.MjSpec) -> None:
    """Delete materials no geom or site uses, then textures no material uses."""
    m = spec.compile()
    used = {m.mat(int(i)).name for i in np.concatenate([m.geom_matid, m.site_matid]) if i >= 0}
    for mat in list(spec.materials):
        if mat.name not in used:
            spec.delete(mat)
    m = spec.compile()
    used_tex = {m.tex(int(t)).name for t in m.mat_texid.ravel() if t >= 0}
    for tex in list(spec.textures):
        if tex.name not in used_tex and tex.type != mujoco.mjtTexture.mjTEXTURE_SKYBOX:
            spec.delete(tex)


def build_scene(
    robot: RobotSpec,
    obj: dict[str, Any],
    object_folder: Path,
    control: ControlSettings,
    pregrasp_qpos: np.ndarray,
    object_start: np.ndarray | dict[str, float],
    focus: np.ndarray | None = None,
    offset: np.ndarray | None = None,
    wrist: WristLimits | None = None,
    wrist_servo: WristServo | None = None,
) -> tuple[mujoco.MjSpec, dict[str, tuple[str, Path]]]:
    """The whole task scene; returns the spec (absolute mesh paths) and mesh name -> (bundle path, source).

    object_start: a free object's pose (x, y, z, qw, qx, qy, qz), or an articulated object's
    joint values by scene joint name; offset: where an articulated object is placed for this robot [m];
    wrist: the wrist servos' force and torque limits (None: as the robot model has them);
    wrist_servo: their stiffness as that arm's flange's (None: the model's)."""
    spec = robot.build()
    limit_wrist(spec, robot.wrist_joints, wrist)
    spec.modelname = f"task-compiler:{robot.name}"
    mesh_root = Path(spec.meshdir)
    files: dict[str, tuple[str, Path]] = {}
    for mesh in spec.meshes:
        src = Path(mesh.file) if Path(mesh.file).is_absolute() else mesh_root / mesh.file
        files[mesh.name] = (f"robot/{src.name}", src)
        mesh.file = str(src)
    tex_root = Path(spec.texturedir)
    for tex in spec.textures:
        if tex.file:
            tex.file = str(Path(tex.file) if Path(tex.file).is_absolute() else tex_root / tex.file)
    spec.meshdir = ""
    spec.texturedir = ""
    _add_environment(spec, control, focus)
    stiffen_wrist(spec, robot.wrist_joints, wrist_servo)  # at the scene's timestep and integrator
    if obj.get("kind") == "articulated":
        from task_compiler.objects.suite import attach

        attach(spec, object_folder / obj["fragment"], offset=offset)
    else:
        files.update(_add_object(spec, obj, object_folder))
    _prune_unused(spec)
    for tex in spec.textures:
        if tex.file:
            raise BundleError(f"texture '{tex.name}' needs file {tex.file}; bundles carry no texture files yet")
    model = spec.compile()
    qpos = model.qpos0.copy()
    for name, v in zip(robot.joints, pregrasp_qpos):
        qpos[model.joint(name).qposadr[0]] = v
    apply_couplings(model, joint_couplings(model), qpos)  # mimic joints where their source puts them
    if isinstance(object_start, dict):
        for name, v in object_start.items():
            qpos[model.joint(name).qposadr[0]] = v
    else:
        adr = model.joint(OBJECT_JOINT).qposadr[0]
        qpos[adr : adr + 7] = object_start
    spec.add_key(name=PREGRASP_KEY, qpos=qpos.tolist(), ctrl=np.asarray(pregrasp_qpos).tolist())
    return spec, files


def scene_xml(spec: mujoco.MjSpec, files: dict[str, tuple[str, Path]]) -> str:
    """MJCF text with mesh paths relative to the bundle's ``meshes/`` folder."""
    spec.compile()
    root = ET.fromstring(spec.to_xml())
    compiler = root.find("compiler")
    if compiler is None:
        compiler = ET.Element("compiler")
        root.insert(0, compiler)
    compiler.set("meshdir", "meshes")
    compiler.attrib.pop("texturedir", None)
    for mesh in root.find("asset").iter("mesh"):
        name = mesh.get("name")
        if name not in files:
            raise BundleError(f"mesh '{name}' has no file recorded for the bundle")
        mesh.set("file", files[name][0])
    ET.indent(root, space="  ")
    return ET.tostring(root, encoding="unicode") + "\n"
