"""Robots from an MJCF file: the built-in D'Hand and D'Manus, TCDM's originals, and user hands."""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import TYPE_CHECKING

from task_compiler.errors import RobotError

if TYPE_CHECKING:
    import mujoco

ASSETS = Path(__file__).resolve().parent / "assets"


def absolutize_assets(spec: mujoco.MjSpec, base: Path) -> None:
    """Make every mesh and texture file path absolute (relative to the model file's meshdir). A
    texture whose image is absent goes, and its materials lose it: images are visual only, and
    the shipped TCDM data (raw_data/tcdm) leaves them out."""
    meshdir = Path(spec.meshdir) if spec.meshdir else Path()
    texdir = Path(spec.texturedir) if spec.texturedir else Path()
    for mesh in spec.meshes:
        if mesh.file and not Path(mesh.file).is_absolute():
            mesh.file = str((base / meshdir / mesh.file).resolve())
    gone = set()
    for tex in list(spec.textures):
        if tex.file and not Path(tex.file).is_absolute():
            tex.file = str((base / texdir / tex.file).resolve())
        if tex.file and not Path(tex.file).is_file():
            gone.add(tex.name)
            spec.delete(tex)
    for mat in spec.materials:
        if gone & set(mat.textures):
            mat.textures = ["" if t in gone else t for t in mat.textures]
    spec.meshdir = ""
    spec.texturedir = ""


def load_mjcf(path: Path, radians: bool = True, gravcomp_root: str | None = None, actuators: Path | None = None) -> mujoco.MjSpec:
    """MjSpec of a robot file; ``radians`` forces angle units to radians (TCDM's D'Hand omits the
    compiler tag, and TCDM loads it into a radian scene); ``actuators`` adds the actuators of
    a TCDM-style actuators.xml (``add_actuators``); ``gravcomp_root`` gravity-compensates that body and its subtree."""
    import mujoco

    path = Path(path)
    if not path.is_file():
        raise RobotError("robot model not found", where=path, fix="check --robot-model or the spec's model = ...")
    try:
        spec = mujoco.MjSpec.from_file(str(path))
    except ValueError as e:
        raise RobotError(f"robot model does not parse: {str(e).splitlines()[0]}", where=path, fix="open it in MuJoCo's viewer to find the error") from None
    if radians:
        spec.compiler.degree = False
    absolutize_assets(spec, path.parent)
    if actuators is not None:
        add_actuators(spec, actuators)
    if gravcomp_root:
        try:
            root = spec.body(gravcomp_root)
        except Exception:  # noqa: BLE001 - MjSpec raises several types for a missing name
            root = None
        if root is None:
            raise RobotError(f"root body '{gravcomp_root}' not in the model", where=path, fix="set root_body to the body carrying the wrist joints")
        root.gravcomp = 1.0
        for b in root.find_all(mujoco.mjtObj.mjOBJ_BODY):
            b.gravcomp = 1.0
    return spec


#: the keys of an actuators.xml element copied onto the robot's actuator, as TCDM's BaseRobot copies them
ACTUATOR_KEYS = {
    "position": ("name", "class", "joint", "ctrllimited", "ctrlrange", "kp", "forcerange"),
    "general": ("name", "class", "joint", "ctrllimited", "ctrlrange", "biastype", "gainprm", "biasprm", "forcerange"),
}


def add_actuators(spec: mujoco.MjSpec, path: Path) -> None:
    """The actuators of a TCDM-style actuators.xml added to the robot as TCDM's BaseRobot adds them:
    each ``position`` or ``general`` element with the keys it copies (``ACTUATOR_KEYS``), a named
    class taken from the robot's defaults; an unnamed one is called ``A_<joint>``."""
    import mujoco

    root = ET.parse(path).getroot()
    for el in root.iter():
        if el.tag not in ACTUATOR_KEYS:
            continue
        a = {k: el.get(k) for k in ACTUATOR_KEYS[el.tag] if el.get(k) is not None}
        if "joint" not in a:
            raise RobotError(f"actuator '{a.get('name', '?')}' has no joint", where=path, fix='give each <position>/<general> a joint="..."')
        cls = spec.find_default(a["class"]) if "class" in a else None
        if "class" in a and cls is None:
            raise RobotError(f"actuator '{a.get('name')}' names class '{a['class']}' that the robot does not define", where=path, fix="define the class in the robot file or restore actuators.xml")
        kw = {"name": a.get("name", f"A_{a['joint']}"), "target": a["joint"], "trntype": mujoco.mjtTrn.mjTRN_JOINT}
        act = spec.add_actuator(cls, **kw) if cls is not None else spec.add_actuator(**kw)
        if el.tag == "position":
            if "kp" in a or cls is None:
                act.set_to_position(kp=float(a.get("kp", 1.0)))
        else:
            for key in ("gainprm", "biasprm"):
                if key in a:
                    vals = [float(x) for x in re.split(r"\s+", a[key].strip())]
                    getattr(act, key)[: len(vals)] = vals
            if "biastype" in a:
                act.biastype = getattr(mujoco.mjtBias, f"mjBIAS_{a['biastype'].upper()}")
        for key in ("ctrlrange", "forcerange"):
            if key in a:
                setattr(act, key, [float(x) for x in re.split(r"\s+", a[key].strip())])
        if "ctrllimited" in a:
            act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE if a["ctrllimited"] == "true" else mujoco.mjtLimited.mjLIMITED_FALSE
        elif "ctrlrange" in a:
            act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
