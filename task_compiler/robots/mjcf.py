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
    """Make every mesh and texture file path absolute (relative to the model file's meshdir)."""
    meshdir = Path(spec.meshdir) if spec.meshdir else Path()
    texdir = Path(spec.texturedir) if spec.texturedir else Path()
    for mesh in spec.meshes:
        if mesh.file and not Path(mesh.file).is_absolute():
            mesh.file = str((base / meshdir / mesh.file).resolve())
    for tex in spec.textures:
        if tex.file and not Path(tex.file).is_absolute():
            tex.file = str((base / texdir / tex.file).resolve())
    spec.meshdir = ""
    spec.texturedir = ""


def load_mjcf(path: Path, radians: bool = True, gravcomp_root: str | None = None, actuators: Path | None = None) -> mujoco.MjSpec:
    """MjSpec of a robot file; ``radians`` forces angle units to radians (TCDM's D'Hand omits the
    compiler tag, and TCDM loads it into a radian scene); ``actuators`` adds position servos from
    a TCDM-style actuators.xml; ``gravcomp_root`` gravity-compensates that body and its subtree."""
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
        add_position_actuators(spec, actuators)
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


def add_position_actuators(spec: mujoco.MjSpec, path: Path) -> None:
    """Position servos read from a TCDM-style actuators.xml (joint, kp, ctrlrange); classes are
    resolved against the robot's default classes when the element names one."""
    import mujoco

    root = ET.parse(path).getroot()
    for el in root.iter("position"):
        joint = el.get("joint")
        cls = el.get("class")
        kp = float(el.get("kp")) if el.get("kp") else None
        rng = el.get("ctrlrange")
        if cls and (kp is None or rng is None):
            d = spec.find_default(cls)
            if d is not None:
                if kp is None:
                    kp = float(d.actuator.gainprm[0])
                if rng is None and d.actuator.ctrlrange[1] > d.actuator.ctrlrange[0]:
                    rng = f"{d.actuator.ctrlrange[0]} {d.actuator.ctrlrange[1]}"
        act = spec.add_actuator(name=el.get("name") or f"A_{joint}", target=joint, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.set_to_position(kp=kp or 1.0)
        if rng:
            act.ctrlrange = [float(x) for x in re.split(r"\s+", rng.strip())]
            act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
