"""Arms a hand is played back on: their URDFs from ``example-robot-data`` (PyPI, BSD-3-Clause),
read by MuJoCo's own URDF import, and the limits and gains of the real arm.

Every number here is the arm maker's or a public model's, with its source beside it:

- kinematics, joint position ranges, velocity and effort limits: the URDF (example-robot-data
  6.0.0, ``panda_description/urdf/panda.urdf``, ``ur_description/urdf/ur5_robot.urdf``);
- Panda acceleration limits: Franka's FCI "Robot and interface specifications" (joint
  acceleration 15, 7.5, 10, 12.5, 15, 20, 20 rad/s^2);
- Panda servo stiffness: libfranka's ``setDefaultBehavior`` (examples_common.cpp) joint impedance
  3000, 3000, 3000, 2500, 2500, 2000, 2000 N m/rad; rotor inertia (armature 0.1 kg m^2) and joint
  damping (1 N m s/rad): MuJoCo Menagerie's ``franka_emika_panda/panda.xml``;
- UR5 servo stiffness (kp 2000 / 500 N m/rad) and armature 0.1: MuJoCo Menagerie's
  ``universal_robots_ur5e/ur5e.xml``; UR publishes no joint acceleration limit for the CB3 UR5
  (its URDF has none), so none is checked (the report gives the peak);
- servo damping (``kv`` None): critical for what each joint carries at the ready posture, the
  hand included (2 sqrt(kp M_ii), ``scene.compose``), as the bundle's arm-stiff wrist servos are
  damped (``robots/wrist.py``), on both arms. Menagerie's UR5e damping (kv 400 / 100 N m s/rad)
  is 2.3-5.4x that with D'Manus on the flange; replayed with it, the UR5 arm-stiff
  dmanus-crackerbox policy keeps 48 % of its floating success, critically damped 96 %
  (docs/playback.md).

The flange is the link a tool mounts on (the Panda's ``panda_link8``, the UR5's ``tool0``); the
Panda's own gripper is removed.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import mujoco
import numpy as np

from task_compiler.errors import RobotError

PACKAGE = "example-robot-data"


@dataclass(frozen=True)
class ArmSpec:
    name: str
    urdf: str  # relative to example-robot-data's robots/ folder
    base: str  # the URDF's root link body
    flange: str
    joints: tuple[str, ...]
    velocity: tuple[float, ...]  # rad/s (URDF)
    effort: tuple[float, ...]  # N m (URDF)
    acceleration: tuple[float, ...] | None  # rad/s^2 (maker), None: not published
    kp: tuple[float, ...]  # position servo stiffness, N m/rad
    kv: tuple[float, ...] | None  # servo damping, N m s/rad; None: critical at the start posture
    armature: float  # rotor inertia, kg m^2
    damping: float  # joint damping, N m s/rad
    ready: tuple[float, ...]  # a posture IK starts from
    #: more start postures the base search tries, each on another branch of the arm's IK (the
    #: UR5's ready posture with joint 5 negated: its other wrist branch, whose wrist links lie
    #: on the other side of the flange; IK does not cross the singularity at joint 5 = 0)
    branches: tuple[tuple[float, ...], ...] = ()
    drop_bodies: tuple[str, ...] = ()  # the arm's own end effector, removed
    licence: str = "BSD-3-Clause (example-robot-data)"
    sources: str = ""


ARMS: dict[str, ArmSpec] = {
    "franka": ArmSpec(
        name="franka",
        urdf="panda_description/urdf/panda.urdf",
        base="panda_link0",
        flange="panda_link8",
        joints=tuple(f"panda_joint{i}" for i in range(1, 8)),
        velocity=(2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61),
        effort=(87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0),
        acceleration=(15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0),
        kp=(3000.0, 3000.0, 3000.0, 2500.0, 2500.0, 2000.0, 2000.0),
        kv=None,
        armature=0.1,
        damping=1.0,
        ready=(0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785),
        drop_bodies=("panda_hand",),
        sources="URDF: example-robot-data 6.0.0; acceleration: Franka FCI specifications; kp: libfranka setDefaultBehavior; armature, damping: MuJoCo Menagerie panda.xml",
    ),
    "ur5": ArmSpec(
        name="ur5",
        urdf="ur_description/urdf/ur5_robot.urdf",
        base="base_link",
        flange="tool0",
        joints=("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint", "wrist_3_joint"),
        velocity=(3.15, 3.15, 3.15, 3.2, 3.2, 3.2),
        effort=(150.0, 150.0, 150.0, 28.0, 28.0, 28.0),
        acceleration=None,
        kp=(2000.0, 2000.0, 2000.0, 500.0, 500.0, 500.0),
        kv=None,
        armature=0.1,
        damping=0.0,
        ready=(0.0, -1.571, 1.571, -1.571, -1.571, 0.0),
        branches=((0.0, -1.571, 1.571, -1.571, 1.571, 0.0),),
        sources="URDF: example-robot-data 6.0.0; kp, armature: MuJoCo Menagerie ur5e.xml; kv: critical for the arm and hand at the ready posture",
    ),
}


def start_postures(arm: ArmSpec) -> tuple[tuple[float, ...], ...]:
    """The postures IK starts from: the ready one, then one per further branch."""
    return (arm.ready, *arm.branches)


def arm_spec(name: str) -> ArmSpec:
    if name not in ARMS:
        raise RobotError(f"arm '{name}' unknown", fix=f"known: {', '.join(ARMS)}")
    return ARMS[name]


def robots_root() -> Path:
    """example-robot-data's robots/ folder, or a one-line error saying how to install it."""
    import importlib.metadata as md

    try:
        dist = md.distribution(PACKAGE)
    except md.PackageNotFoundError:
        raise RobotError("arm models need example-robot-data", fix="pip install -e '.[arms]' (example-robot-data from PyPI)") from None
    root = Path(str(dist.locate_file("cmeel.prefix/share/example-robot-data/robots")))
    if not root.is_dir():
        raise RobotError(f"example-robot-data has no robots folder at {root}", fix="reinstall it: pip install --force-reinstall example-robot-data")
    return root


@lru_cache(maxsize=8)
def _urdf_text(name: str) -> str:
    spec = arm_spec(name)
    path = robots_root() / spec.urdf
    text = path.read_text()
    text = text.replace(f"package://{PACKAGE}/robots/", f"{robots_root()}/")
    # MuJoCo's URDF extension: collision meshes (STL; the visual ones are COLLADA, which MuJoCo
    # does not read) drawn as well, fixed links kept as bodies so the flange exists
    ext = '<mujoco><compiler discardvisual="true" fusestatic="false" strippath="false" balanceinertia="true"/></mujoco>'
    start = text.index("<robot")
    end = text.index(">", start) + 1
    return text[:end] + ext + text[end:]


def arm_mjspec(name: str) -> mujoco.MjSpec:
    """The arm as an MjSpec: its links from the URDF, its own end effector removed, the joints
    given the real arm's rotor inertia and damping. No actuators (the composed scene adds them)."""
    spec = arm_spec(name)
    s = mujoco.MjSpec.from_string(_urdf_text(name))
    for b in spec.drop_bodies:
        s.delete(s.body(b))
    for j in spec.joints:
        jt = s.joint(j)
        if jt is None:
            raise RobotError(f"arm '{name}': joint {j} not in {spec.urdf}", fix="update ArmSpec.joints to the URDF's joint names")
        jt.armature = spec.armature
        jt.damping = [spec.damping, 0.0, 0.0]  # MuJoCo 4: linear, then higher-order terms
    if s.body(spec.flange) is None:
        raise RobotError(f"arm '{name}': flange link {spec.flange} not in {spec.urdf}", fix="update ArmSpec.flange")
    return s


def joint_ranges(model: mujoco.MjModel, names: list[str]) -> np.ndarray:
    """(n, 2) position ranges of the named joints (rad)."""
    return np.array([model.jnt_range[model.joint(n).id] for n in names], dtype=float)
