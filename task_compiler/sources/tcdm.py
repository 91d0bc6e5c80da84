"""TCDM task files (``<object>_<task>.npz``) and the objects of a TCDM asset tree.

A task file holds object_translation (N, 3), object_orientation (N, 4 wxyz), length,
SIM_SUBSTEPS, DATA_SUBSTEPS and s_0 (a pickled dict: 'initialized' and 'motion_planned',
each {position, velocity}; position = robot qpos then the object's 6 joints: 3 slides and
3 hinges about x, y, z). The pickle is read with a restricted unpickler: numpy arrays and
plain containers only.
"""

from __future__ import annotations

import pickle
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from task_compiler.constants import PREGRASP_MODES
from task_compiler.errors import DataNotFoundError, TaskCompilerError, TaskFileError
from task_compiler.mjutil import strip_textures
from task_compiler.quat import rotation as quat_rotation
from task_compiler.sources import Source
from task_compiler.sources.safe_pickle import UNREADABLE, load_npz
from task_compiler.sources.tcdm_data import ENV_TCDM_ROOT  # the one definition

#: TCDM moves every object's root body to this pose when it builds a task (mj_models/objects.py,
#: ``object_generator``), whatever the object XML says (0.035): the object joints in ``s_0`` are
#: relative to it. The DAPG hammer has its own.
OBJECT_BASE_POSE = {"default": ((0.0, 0.0, 0.2), (1.0, 0.0, 0.0, 0.0)), "dapghammer": ((0.0, -0.2, 0.035), (0.707388, 0.706825, 0.0, 0.0))}
ROBOT_PREFIXES = ("dhand", "dmanus")
#: TCDM's dmanus_sim2real (tcdm/envs/suite/tcdm.py: ``sim2real`` builds it with the YCB cracker box,
#: ``Sim2RealMimicTask.initialize_episode`` randomises it): at every reset the box's contact geom
#: gets its sliding, torsional and rolling friction and then its half-width along x (geom_size[0])
#: drawn from these uniform ranges, in this order, from the task's RandomState, and priority 10
SIM2REAL = {
    "file": "dmanus_sim2real",
    "object": "crackerbox",
    "geom": "crackerbox_contact0",
    "friction": ((0.3, 0.7), (0.0001, 0.005), (0.00001, 0.0002)),
    "half_width": (0.015, 0.033),
    "priority": 10,
}
ROBOT_NQ = {"adroit": 30, "dhand": 24, "dmanus": 16}
TCDM_LICENCE = "MIT (TCDM, facebookresearch); object trajectories from GRAB (non-commercial) / ADROIT / animators"


@dataclass(frozen=True)
class TcdmTask:
    path: Path
    name: str  # e.g. "banana_pass1"
    object_name: str
    robot: str
    object_pos: np.ndarray  # (N, 3) as stored (TCDM tracks the object's COM, xipos)
    object_quat: np.ndarray  # (N, 4) wxyz
    substeps: int
    length: int  # the episode's reference length (TCDM's ``length``; <= frames)
    initialized_qpos: np.ndarray  # s_0's states, as stored: robot + the object's joints
    motion_planned_qpos: np.ndarray
    motion_planned_actions: np.ndarray | None
    initialized_qvel: np.ndarray | None = None  # None where s_0 holds no velocity
    motion_planned_qvel: np.ndarray | None = None

    @property
    def robot_qpos(self) -> np.ndarray:
        return self.initialized_qpos[: ROBOT_NQ[self.robot]]

    @property
    def object_qpos(self) -> np.ndarray:
        return self.initialized_qpos[ROBOT_NQ[self.robot] :]


def load_tcdm_task(path: str | Path) -> TcdmTask:
    path = Path(path)
    if not path.is_file():
        raise TaskFileError("TCDM task file not found", where=path, fix=f"point at <TCDM clone>/trajectories/<object>_<task>.npz (set {ENV_TCDM_ROOT})")
    try:
        arrays = load_npz(path, keys=("object_translation", "object_orientation", "SIM_SUBSTEPS", "length", "s_0"))
    except UNREADABLE:
        raise TaskFileError("not a readable .npz (truncated or corrupt)", where=path, fix="download the task file again") from None
    except pickle.UnpicklingError as e:
        raise TaskFileError(f"a pickle refused by the restricted unpickler ({e})", where=path, fix="TCDM files hold plain numpy arrays (and s_0, a dict of them); this file is not one") from None
    missing = [k for k in ("object_translation", "object_orientation", "s_0") if k not in arrays]
    if missing:
        raise TaskFileError(f"TCDM task file lacks '{missing[0]}'", where=path, fix="is this a TCDM trajectories/*.npz file?")
    s0 = arrays["s_0"]
    if not isinstance(s0, dict):
        raise TaskFileError(
            f"s_0 refused by the restricted unpickler (s_0 holds {type(s0).__name__}, expected a pickled dict)", where=path, fix="TCDM files hold only numpy arrays in s_0; this file is not one"
        )
    name = path.stem
    first, _, rest = name.partition("_")
    robot = first if first in ROBOT_PREFIXES else "adroit"
    obj = rest if robot != "adroit" else first
    if name == SIM2REAL["file"]:
        obj = SIM2REAL["object"]
    pos = _array(arrays["object_translation"], "object_translation", path, width=3)
    quat = _array(arrays["object_orientation"], "object_orientation", path, width=4)
    if len(pos) != len(quat):
        raise TaskFileError(f"object_translation has {len(pos)} frames, object_orientation {len(quat)}", where=path, fix="the two tracks must have one row per frame")
    norms = np.linalg.norm(quat, axis=1)
    if np.any(norms < 1e-6):
        raise TaskFileError(f"object_orientation frame {int(np.argmin(norms))} is a zero quaternion", where=path, fix="every frame needs a unit quaternion (w, x, y, z)")
    n = len(pos)
    length = _scalar(arrays.get("length", n), "length", path)
    if not 2 <= length <= n:
        raise TaskFileError(f"length = {length} outside 2..{n} (the frames stored)", where=path, fix="length is the episode's frame count, at most the frames in object_translation")
    substeps = _scalar(arrays.get("SIM_SUBSTEPS", 10), "SIM_SUBSTEPS", path)
    if substeps < 1:
        raise TaskFileError(f"SIM_SUBSTEPS = {substeps}", where=path, fix="physics steps per control step: a positive integer (TCDM: 10)")
    states, vels = {}, {}
    for mode in PREGRASP_MODES:
        st = s0.get(mode)
        if not isinstance(st, dict) or "position" not in st:
            raise TaskFileError(f"s_0 has no '{mode}' state with a 'position'", where=path, fix="TCDM's s_0 holds {'initialized': {position, velocity}, 'motion_planned': {...}}")
        q = _array(st["position"], f"s_0['{mode}']['position']", path)
        need = ROBOT_NQ[robot] + 6
        if q.ndim != 1 or len(q) < need:
            raise TaskFileError(
                f"s_0['{mode}']['position'] holds {q.size} values; {robot} + the object's 6 joints need at least {need}",
                where=path,
                fix="is the file's name prefix (dhand_, dmanus_, else Adroit) the robot its s_0 was recorded on?",
            )
        states[mode] = q
        vels[mode] = _array(st["velocity"], f"s_0['{mode}']['velocity']", path) if "velocity" in st else None
    mp = s0["motion_planned"]
    actions = _array(mp["actions"], "s_0['motion_planned']['actions']", path) if "actions" in mp else None
    return TcdmTask(
        path=path,
        name=name,
        object_name=obj,
        robot=robot,
        object_pos=pos,
        object_quat=quat,
        substeps=substeps,
        length=length,
        initialized_qpos=states["initialized"],
        motion_planned_qpos=states["motion_planned"],
        motion_planned_actions=actions,
        initialized_qvel=vels["initialized"],
        motion_planned_qvel=vels["motion_planned"],
    )


def _array(value, key: str, path: Path, width: int | None = None) -> np.ndarray:
    """A finite float array (N, width) or 1-D, or a one-line error naming the key."""
    a = np.asarray(value)
    if a.dtype.kind not in "fiub":
        raise TaskFileError(f"'{key}' holds {a.dtype} values, not numbers", where=path, fix="TCDM files hold float arrays")
    a = a.astype(float)
    if width is not None and (a.ndim != 2 or a.shape[1] != width or len(a) < 2):
        raise TaskFileError(f"'{key}' has shape {a.shape}; expected (N, {width}) with N >= 2 frames", where=path, fix="is this a TCDM trajectories/*.npz file?")
    if not np.all(np.isfinite(a)):
        bad = np.argwhere(~np.isfinite(a))[0]
        raise TaskFileError(f"'{key}' holds a non-finite value at {tuple(int(i) for i in bad)}", where=path, fix="the file is damaged: download it again")
    return a


def _scalar(value, key: str, path: Path) -> int:
    a = np.asarray(value)
    if a.size != 1 or a.dtype.kind not in "iuf" or not np.isfinite(a).all() or float(a) != int(float(a)):
        raise TaskFileError(f"'{key}' = {value!r} is not an integer", where=path, fix="TCDM stores it as one integer")
    return int(float(a))


def tcdm_root(explicit: str | Path | None = None, task_file: str | Path | None = None) -> Path:
    """The TCDM tree to read (``tcdm_data.find``: the flag, ``TCDM_ROOT``, the task file's clone,
    the shipped copy)."""
    from task_compiler.sources import tcdm_data

    return tcdm_data.find(explicit, task_file).path


def object_xml(root: Path, object_name: str) -> Path:
    p = root / "tcdm" / "envs" / "assets" / "objects" / f"{object_name}.xml"
    if not p.is_file():
        raise DataNotFoundError(f"TCDM object '{object_name}' not found", where=p, fix="check the TCDM clone has its asset submodules")
    return p


def add_static_object(spec, root: Path, object_name: str, object_qpos: np.ndarray, prefix: str = "obj_") -> list[str]:
    """Attach the TCDM object's collision geoms to ``spec`` as a static body at the pose its 6
    joint values give; returns the geom names (to avoid)."""
    import mujoco

    from task_compiler.robots.mjcf import absolutize_assets

    path = object_xml(root, object_name)
    ospec = mujoco.MjSpec.from_file(str(path))
    absolutize_assets(ospec, path.parent)
    pos, quat = OBJECT_BASE_POSE.get(object_name, OBJECT_BASE_POSE["default"])
    ospec.body("object").pos = list(pos)
    ospec.body("object").quat = list(quat)
    model = ospec.compile()
    data = mujoco.MjData(model)
    if len(object_qpos) != model.nq:
        raise TaskCompilerError(f"object qpos has {len(object_qpos)} values, the TCDM object has {model.nq} joints", where=path)
    data.qpos[:] = object_qpos
    mujoco.mj_kinematics(model, data)
    body = ospec.body("object")
    bid = model.body("object").id
    for j in list(body.joints):
        ospec.delete(j)
    for g in list(body.geoms):
        if g.contype == 0 and g.conaffinity == 0 or (g.classname and g.classname.name == "object_visual"):
            ospec.delete(g)
    strip_textures(ospec)
    frame = spec.worldbody.add_frame(pos=data.xpos[bid].tolist(), quat=data.xquat[bid].tolist())
    body.pos = [0, 0, 0]
    body.quat = [1, 0, 0, 0]
    frame.attach_body(body, prefix, "")
    return [g.name for g in spec.geoms if g.name.startswith(prefix)]


# ---------------------------------------------------------------- a TCDM task file as a source


def task_spec(path: str | Path, root: str | Path | None = None, decompose: str = "as-is"):
    """A TaskSpec for a TCDM task file: its object from the asset tree (``decompose`` "as-is":
    the convex pieces TCDM simulated, fast and faithful; "coacd": our decomposition of its visual
    mesh; recorded in the manifest), TCDM's timing, and its labelled pre-grasp."""
    if decompose not in ("as-is", "coacd"):
        raise TaskCompilerError(f"decomposition '{decompose}' unknown", fix="use as-is or coacd")
    from task_compiler.hashing import sha256_file
    from task_compiler.types import ControlSettings, ObjectSpec, RewardParams, TaskId, TaskSpec

    path = Path(path).resolve()
    t = load_tcdm_task(path)
    tree = tcdm_root(root, path)
    xml = object_xml(tree, t.object_name)
    timestep = 0.002 if t.object_name == "hammer" and "strike" in t.name else 0.004
    return TaskSpec(
        path=path,
        sha256=sha256_file(path),
        task_id=TaskId.parse(t.name),
        description=f"TCDM task {t.name} ({t.object_name}, {len(t.object_pos)} frames)",
        robot=t.robot,
        licence=TCDM_LICENCE,
        source="tcdm",
        control=ControlSettings(timestep=timestep, substeps=t.substeps),
        reward=RewardParams(),
        object=ObjectSpec(name=t.object_name, shape="mjcf", params={"xml": str(xml), "body": "object", **({"decompose": "coacd"} if decompose == "coacd" else {})}, mass_from="hulls"),
        config=TcdmConfig(path.name, t.object_name, t.robot),
        pregrasp={"joints": "from s_0"},
    )


def load(spec):
    """The Demonstration of a TCDM task file. TCDM stores the object's centre of mass (xipos);
    bundles store its body frame origin: origin = com - R(q) @ com_in_body."""
    import mujoco

    from task_compiler.robots import get_robot
    from task_compiler.types import Demonstration, ObjectTrajectory, SourceFile

    t = load_tcdm_task(spec.path)
    xml = Path(spec.object.params["xml"])
    ospec = mujoco.MjSpec.from_file(str(xml))
    from task_compiler.robots.mjcf import absolutize_assets

    absolutize_assets(ospec, xml.parent)
    strip_textures(ospec)
    model = ospec.compile()
    com_local = model.body_ipos[model.body("object").id].copy()
    # the file's quaternions keep their sign (TCDM's goal observations show them as stored); the
    # episode is the file's ``length`` frames (TCDM's; duck_lift stores 38 frames for 21)
    n = min(t.length, len(t.object_pos))
    quat = t.object_quat[:n] / np.linalg.norm(t.object_quat[:n], axis=1, keepdims=True)
    rot = quat_rotation(quat)
    origin = t.object_pos[:n] - rot.apply(com_local)
    robot = get_robot(t.robot)
    joints = dict(zip(robot.joints, map(float, t.robot_qpos)))
    return Demonstration(
        task_id=str(spec.task_id),
        trajectory=ObjectTrajectory(time=np.arange(n) * spec.control.control_dt, position=origin, quaternion=quat),
        robot=t.robot,
        pregrasp_joints=joints,
        sources=(SourceFile(path=spec.path.name, sha256=spec.sha256, licence=TCDM_LICENCE, role="TCDM task file (object trajectory, s_0 pre-grasp)"),),
        source_kind="tcdm",
        notes=(f"TCDM {t.name}: {n} frames (the file's length; {len(t.object_pos)} stored); object origin from TCDM's COM track (offset {np.linalg.norm(com_local) * 1000:.1f} mm)",),
    )


# ---------------------------------------------------------------- checks against the original


def trajectory_error(bundle, task_file: str | Path, root: str | Path | None = None) -> tuple[float, float]:
    """(max position error [m], max |1 - |q_bundle . q_file||) of a compiled bundle against its
    TCDM task file (the bundle's body-origin track converted back to TCDM's COM track; for an
    articulated object, hammer-strike's nail-board scene, the tracked point's own track)."""
    import mujoco

    t = load_tcdm_task(task_file)
    q = np.asarray(bundle.arrays["object_quat"])
    n = len(q)  # the bundle holds the file's ``length`` frames
    fq = t.object_quat[:n]
    dots = np.abs(np.sum(q * fq / np.linalg.norm(fq, axis=1, keepdims=True), axis=1))
    if bundle.manifest["object"].get("kind") == "articulated":
        return float(np.max(np.abs(np.asarray(bundle.arrays["object_com"]) - t.object_pos[:n]))), float(np.max(np.abs(1.0 - dots)))
    xml = object_xml(tcdm_root(root, task_file), t.object_name)
    from task_compiler.robots.mjcf import absolutize_assets

    ospec = mujoco.MjSpec.from_file(str(xml))
    absolutize_assets(ospec, xml.parent)
    com_local = _com_local(ospec)
    com = bundle.arrays["object_pos"] + quat_rotation(q).apply(com_local)
    return float(np.max(np.abs(com - t.object_pos[:n]))), float(np.max(np.abs(1.0 - dots)))


def _com_local(ospec) -> np.ndarray:
    model = ospec.compile()
    return model.body_ipos[model.body("object").id].copy()


@dataclass(frozen=True)
class TcdmConfig:
    """A TCDM task file as a source: its name, object and robot (the rest is read from the file)."""

    file: str
    object: str
    robot: str
    #: the TCDM profile's motion_planned start velocity (``constants.TCDM_START_VELOCITIES``)
    start_velocity: str = "as-stored"


def _key_config(spec, obj) -> dict:
    return {"file": spec.sha256, "object_model": obj.inputs.get("model")}


SOURCE = Source("tcdm", 2, ("numpy", "scipy", "mujoco"), load, _key_config, follows_objects=True, label_needs_repair=True)
