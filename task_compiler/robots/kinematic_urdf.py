"""A robot's kinematics as URDF, written from the MuJoCo model mink solves on: the tree pink and
placo (both over pinocchio) read, so the three IK backends see one set of kinematics.

For a URDF hand this is the user's URDF as MuJoCo imported it (its links, joints, limits and
mimic couplings) plus our 6-dof wrist and mount; for an MJCF robot (Adroit, the ROBEL hands) it is
the MJCF's tree. Only kinematics is written (no inertias, no geometry): every MuJoCo body becomes
a link; a body's joints become a chain of joints through massless links, in MuJoCo's order and
about its anchors (a hinge at anchor p turns about p: joint origin p, the next one p' - p, then
-p back onto the body frame); every keypoint (site, body or geom) becomes a fixed link
``kp/<name>`` at the element's pose. Joint equalities (URDF mimic joints, made equalities by
MuJoCo's import) come back as ``<mimic>`` and are listed in ``couplings``; the IK backends hold
them as hard constraints.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np

from task_compiler.errors import RobotError
from task_compiler.robots.spec import RobotSpec

KEYPOINT_PREFIX = "kp/"


@dataclass(frozen=True)
class KinematicUrdf:
    text: str
    joints: tuple[str, ...]  # the robot's joints (robot.joints order), as URDF joints
    frames: dict[str, str]  # keypoint name -> URDF link holding it
    #: (joint, source joint, multiplier, offset): joint = multiplier * source + offset
    couplings: tuple[tuple[str, str, float, float], ...]
    limits: dict[str, tuple[float, float]]  # every moving joint's range


def _fmt(v) -> str:
    return " ".join(f"{float(x):.17g}" for x in v)


def _origin(parent: ET.Element, pos, quat=None) -> None:
    from scipy.spatial.transform import Rotation

    rpy = (0.0, 0.0, 0.0) if quat is None else Rotation.from_quat(np.asarray(quat, float)[[1, 2, 3, 0]]).as_euler("xyz")  # URDF rpy: fixed axes x, y, z
    ET.SubElement(parent, "origin", xyz=_fmt(pos), rpy=_fmt(rpy))


def kinematic_urdf(robot: RobotSpec) -> KinematicUrdf:
    """The kinematic URDF of ``robot.build()`` (see the module docstring)."""
    import mujoco

    m = robot.build().compile()
    names = {b: (m.body(b).name or f"body_{b}") for b in range(m.nbody)}
    names[0] = "world"
    root = ET.Element("robot", name=robot.name)
    ET.SubElement(root, "link", name="world")
    limits: dict[str, tuple[float, float]] = {}

    def joint(name: str, kind: str, parent: str, child: str, pos, quat=None, axis=None, rng=None) -> ET.Element:
        j = ET.SubElement(root, "joint", name=name, type=kind)
        _origin(j, pos, quat)
        ET.SubElement(j, "parent", link=parent)
        ET.SubElement(j, "child", link=child)
        if axis is not None:
            ET.SubElement(j, "axis", xyz=_fmt(axis))
        if rng is not None:
            ET.SubElement(j, "limit", lower=f"{rng[0]:.17g}", upper=f"{rng[1]:.17g}", effort="1", velocity="1e3")
            limits[name] = (float(rng[0]), float(rng[1]))
        return j

    jnames = {j: (m.joint(j).name or f"joint_{j}") for j in range(m.njnt)}
    for b in range(1, m.nbody):
        parent = names[int(m.body_parentid[b])]
        pos, quat = m.body_pos[b], m.body_quat[b]
        last_anchor = np.zeros(3)
        for k in range(int(m.body_jntnum[b])):
            j = int(m.body_jntadr[b]) + k
            kind = int(m.jnt_type[j])
            if kind not in (mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE):
                raise RobotError(f"robot '{robot.name}' has a {mujoco.mjtJoint(kind).name} joint '{jnames[j]}'", fix="pink and placo take hinges and slides only: use --ik mink")
            if m.qpos0[m.jnt_qposadr[j]] != 0.0:
                raise RobotError(f"robot '{robot.name}' joint '{jnames[j]}' has a reference position (ref) of {m.qpos0[m.jnt_qposadr[j]]}", fix="use --ik mink, or drop the joint's ref")
            anchor = m.jnt_pos[j]
            rng = m.jnt_range[j] if m.jnt_limited[j] else (-1e9, 1e9)
            link = f"{names[b]}::{jnames[j]}"
            ET.SubElement(root, "link", name=link)
            # the first joint sits at the body's pose then its anchor; each next one moves from the last anchor to its own
            if k == 0:
                joint(jnames[j], "revolute" if kind == mujoco.mjtJoint.mjJNT_HINGE else "prismatic", parent, link, pos + _rot(quat, anchor), quat, m.jnt_axis[j], rng)
            else:
                joint(jnames[j], "revolute" if kind == mujoco.mjtJoint.mjJNT_HINGE else "prismatic", parent, link, anchor - last_anchor, None, m.jnt_axis[j], rng)
            parent, last_anchor = link, anchor
        ET.SubElement(root, "link", name=names[b])
        if m.body_jntnum[b]:
            joint(f"{names[b]}::frame", "fixed", parent, names[b], -last_anchor)
        else:
            joint(f"{names[b]}::frame", "fixed", parent, names[b], pos, quat)

    frames = {}
    for name, kind, element in robot.keypoints:
        link = KEYPOINT_PREFIX + name
        ET.SubElement(root, "link", name=link)
        if kind == "body":
            body, pos, quat = m.body(element).id, np.zeros(3), None
        elif kind == "site":
            s = m.site(element)
            body, pos, quat = int(s.bodyid[0]), s.pos, s.quat
        else:
            g = m.geom(element)
            body, pos, quat = int(g.bodyid[0]), g.pos, g.quat
        joint(f"{link}::frame", "fixed", names[body], link, pos, quat)
        frames[name] = link

    from task_compiler.mjutil import joint_couplings

    try:
        couplings = tuple((jnames[a], jnames[b], mult, off) for a, b, mult, off in joint_couplings(m))
    except ValueError as e:
        raise RobotError(f"robot '{robot.name}': {e}", fix="use --ik mink (pink and placo take linear mimic couplings)") from None
    for a, b, mult, off in couplings:
        ET.SubElement(root.find(f"joint[@name='{a}']"), "mimic", joint=b, multiplier=f"{mult:.17g}", offset=f"{off:.17g}")
    missing = [n for n in robot.joints if n not in limits]
    if missing:
        raise RobotError(f"robot '{robot.name}' joint '{missing[0]}' is not a hinge or slide of its model", fix="check the robot spec's joint names")
    return KinematicUrdf(ET.tostring(root, encoding="unicode"), robot.joints, frames, couplings, limits)


def _rot(quat, v) -> np.ndarray:
    import mujoco

    out = np.zeros(3)
    mujoco.mju_rotVecQuat(out, np.asarray(v, float), np.asarray(quat, float))
    return out
