"""TCDM's own scene, rebuilt from a user's TCDM clone exactly as TCDM's env builds it.

TCDM (``tcdm/envs/suite/tcdm.py``, ``mj_models``) assembles every task with dm_control's
``mjcf``: ``environments/table.xml`` (which includes ``common.xml``: radians, joint armature,
friction loss and margins, geom margins and friction, 20 solver and 20 noslip iterations, a
4 ms timestep), the robot's ``base.xml`` with the position servos of its ``actuators.xml``
(only the keys TCDM copies: name, class, joint, ctrllimited, ctrlrange, kp, forcerange)
attached under a body named ``<robot>/``, and the object's XML with its root body moved to
(0, 0, 0.2), identity (the DAPG hammer: its own pose) attached under ``<object>/``. Every name
takes its model's prefix. Children are read in the root's angle unit (TCDM's D'Hand omits its
compiler tag; dm_control reads it in radians).

MjSpec's attach reproduces that model number for number: every physics field of the compiled
model equals dm_control's (``bench/bench_tcdm_parity.py`` checks them; only the material
order, a visual matter, differs). Nothing of TCDM's is copied into this project: the files are
read from the user's clone (``TCDM_ROOT``).

Textured materials lose their texture files (visual only; a bundle carries meshes, not images).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np

from task_compiler.errors import DataNotFoundError, TaskFileError
from task_compiler.mjutil import is_under, strip_textures
from task_compiler.robots.mjcf import add_actuators
from task_compiler.sources.tcdm import OBJECT_BASE_POSE  # TCDM's object root poses, recorded once

#: The keys TCDM copies from an actuators.xml element (mj_models/robots.py ``BaseRobot``).
#: TCDM's BODIES prefixes -> MANO fingers (robot_config.yaml: ff, mf, rf, lf, th on Adroit; pf, tf on D'Hand).
FINGER_OF = {"th": "thumb", "tf": "thumb", "ff": "index", "mf": "middle", "rf": "ring", "lf": "pinky", "pf": "pinky"}


@dataclass
class TcdmScene:
    """The TCDM scene and the names a bundle records.

    robot_joints: robot joints in qpos order (prefixed); object_joints: the tracked object's.
    bodies: TCDM's keypoint bodies (robot_config.yaml BODIES, prefixed); each has a geom of the same name.
    fingertips: finger -> (tip body, its distal collision geom).
    tracked: the body whose centre of mass TCDM's reward tracks (``<object>/object``).
    files: absolute paths of every file the scene reads (for the build key).
    """

    spec: mujoco.MjSpec
    robot: str
    robot_prefix: str
    robot_joints: list[str]
    object_joints: list[str]
    object_roots: list[str]
    tracked: str
    mass_body: str
    bodies: list[str]
    fingertips: dict[str, tuple[str, str]]
    table_geom: str
    timestep: float
    notes: list[str] = field(default_factory=list)
    files: list[Path] = field(default_factory=list)


def assets(root: Path) -> Path:
    a = Path(root) / "tcdm" / "envs" / "assets"
    if not a.is_dir():
        raise DataNotFoundError("no TCDM asset tree", where=a, fix="set TCDM_ROOT (or --tcdm-root) to a TCDM clone with its submodules")
    return a


def _load(path: Path) -> mujoco.MjSpec:
    if not path.is_file():
        raise DataNotFoundError("TCDM model file not found", where=path, fix="check the TCDM clone has its asset submodules")
    try:
        return mujoco.MjSpec.from_file(str(path))
    except ValueError as e:
        raise TaskFileError(f"TCDM model does not parse: {str(e).splitlines()[0]}", where=path, fix="restore the file from the TCDM repository") from None


def _absolutize(spec: mujoco.MjSpec, xml: Path) -> None:
    """Mesh and texture paths absolute, as the spec's own model file resolves them."""
    from task_compiler.robots.mjcf import absolutize_assets

    absolutize_assets(spec, xml.parent)


def _attach(parent: mujoco.MjSpec, child: mujoco.MjSpec, prefix: str) -> None:
    """dm_control's attach: the child's worldbody under a body named ``prefix``, every name prefixed."""
    child.compiler.degree = parent.compiler.degree  # dm_control reads every child in the root's unit
    holder = parent.worldbody.add_body(name=prefix)
    parent.attach(child, prefix=prefix, frame=holder.add_frame())


def _object(a: Path, name: str) -> tuple[mujoco.MjSpec, Path]:
    xml = a / "objects" / f"{'dapg_hammer' if name == 'dapghammer' else name}.xml"
    spec = _load(xml)
    _absolutize(spec, xml)
    pos, quat = OBJECT_BASE_POSE.get(name, OBJECT_BASE_POSE["default"])
    top = spec.worldbody.first_body()
    top.pos, top.quat = list(pos), list(quat)
    return spec, xml


def _robot_config(a: Path, robot: str) -> tuple[list[str], list[int]]:
    """BODIES and FINGERTIP_INDICES of robot_config.yaml (read with a plain parser: flat lists)."""
    path = a / "robot_config.yaml"
    if not path.is_file():
        raise DataNotFoundError("TCDM robot_config.yaml not found", where=path, fix="check the TCDM clone")
    import yaml

    cfg = yaml.safe_load(path.read_text()).get(robot)
    if not cfg or "BODIES" not in cfg:
        raise TaskFileError(f"robot '{robot}' has no BODIES", where=path, fix="restore robot_config.yaml from the TCDM repository")
    return list(cfg["BODIES"]), list(cfg.get("FINGERTIP_INDICES", []))


def model_files(spec: mujoco.MjSpec, xmls: list[Path]) -> list[Path]:
    files = list(xmls)
    files += [Path(m.file) for m in spec.meshes if m.file]
    return sorted(set(files))


def build(root: Path, robot: str, object_name: str, task_name: str) -> TcdmScene:
    """TCDM's scene for ``<object>_<task>`` on ``robot`` (``tcdm.py`` ``_obj_mimic_task_factory``,
    and its ``hammer-strike``: the DAPG hammer and the nail, 2 ms, the nail board placed)."""
    a = assets(root)
    env_xml = a / "environments" / "table.xml"
    parent = _load(env_xml)
    _absolutize(parent, env_xml)
    parent.modelname = f"task-compiler:tcdm:{robot}"
    base_xml, act_xml = a / "robots" / robot / "base.xml", a / "robots" / robot / "actuators.xml"
    rspec = _load(base_xml)
    _absolutize(rspec, base_xml)
    if not act_xml.is_file():
        raise DataNotFoundError("TCDM robot actuators not found", where=act_xml, fix="check the TCDM clone")
    add_actuators(rspec, act_xml)
    prefix = f"{robot}/"
    _attach(parent, rspec, prefix)
    xmls = [env_xml, a / "common.xml", base_xml, act_xml]
    notes = []
    hammer_strike = object_name == "hammer" and task_name == "strike"
    objects = ["dapghammer", "nail"] if hammer_strike else [object_name]
    roots = []
    for name in objects:
        ospec, xml = _object(a, name)
        xmls.append(xml)
        model_name = ospec.modelname or name
        _attach(parent, ospec, f"{model_name}/")
        roots.append(f"{model_name}/")
    if hammer_strike:  # tcdm.py strike(): timestep and the nail board's pose
        parent.option.timestep = 0.002
        nail = parent.body("nail/object")
        nail.pos, nail.quat = [0.05, 0.0, 0.23002825], [0.584, 0.583, -0.399, -0.399]
        notes.append("hammer-strike: TCDM sets the nail board's pose on the compiled model; here it is set before compiling (derived quantities such as invweight0 follow it)")
        tracked, mass_body = "dapghammer/mid_point", "dapghammer/object"
    else:
        tracked = mass_body = f"{roots[0]}object"
    strip_textures(parent)
    model = parent.compile()
    nr = model.body(prefix).id
    robot_bodies = {b for b in range(model.nbody) if is_under(model, b, nr)}
    robot_joints = [model.joint(j).name for j in range(model.njnt) if model.jnt_bodyid[j] in robot_bodies]
    object_joints = [model.joint(j).name for j in range(model.njnt) if is_under(model, model.jnt_bodyid[j], model.body(roots[0]).id)]
    bodies, tips = _robot_config(a, robot)
    bodies = [prefix + b for b in bodies]
    fingertips = {}
    d = mujoco.MjData(model)
    mujoco.mj_kinematics(model, d)
    for i in tips:
        body = model.body(bodies[i])
        parent_body = model.body_parentid[body.id]
        cands = [g for g in range(model.ngeom) if model.geom_bodyid[g] == parent_body and model.geom(g).name and (model.geom_contype[g] or model.geom_conaffinity[g])]
        if not cands:
            raise TaskFileError(f"TCDM fingertip body '{body.name}' has no named collision geom in its parent", where=base_xml, fix="restore the robot model from the TCDM repository")
        g = min(cands, key=lambda g: float(np.linalg.norm(d.geom_xpos[g] - d.xpos[body.id])))
        short = body.name[len(prefix) :]
        fingertips[FINGER_OF.get(short[:2], short[:2])] = (body.name, model.geom(g).name)
    return TcdmScene(
        spec=parent,
        robot=robot,
        robot_prefix=prefix,
        robot_joints=robot_joints,
        object_joints=object_joints,
        object_roots=roots,
        tracked=tracked,
        mass_body=mass_body,
        bodies=bodies,
        fingertips=fingertips,
        table_geom="table_contact",
        timestep=float(parent.option.timestep),
        notes=notes,
        files=model_files(parent, xmls),
    )
