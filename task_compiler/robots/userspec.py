"""A robot described by a spec file (TOML) pointing at any MJCF hand: no code change needed.

name = "myhand"
model = "myhand.xml"                   # relative to this file; the hand on its 6 wrist joints
root_body = "mount"                    # body carrying the wrist joints (gravity-compensated)
wrist_joints = ["ARTx", "ARTy", "ARTz", "ARRx", "ARRy", "ARRz"]
finger_joints = ["J1", "J2"]           # optional: default every other joint, in model order
hand_scale = 1.2                       # optional: robot / human hand length
radians = true                         # optional: angle unit of the file (default true)

[fingertips]                           # robot finger = [tip site, distal collision geom]
th = ["th_tip", "th_tip_geom"]
ff = ["ff_tip", "ff_tip_geom"]

[finger_map]                           # MANO finger -> robot finger
thumb = "th"
index = "ff"

[[keypoints]]                          # optional: default the wrist body + fingertip sites
name = "wrist"
site = "wrist"                         # or body = "palm"

[actuators]                            # optional: add position servos for joints that lack one
kp = 5.0
"""

from __future__ import annotations

from functools import partial
from pathlib import Path

from task_compiler.errors import RobotError
from task_compiler.robots.mjcf import load_mjcf
from task_compiler.robots.spec import ModelSource, RobotSpec, check_mount, read_spec_toml


def _build(model: Path, root: str, radians: bool, kp: float | None):
    import mujoco

    spec = load_mjcf(model, radians=radians, gravcomp_root=root)
    if kp is not None:
        covered = {a.target for a in spec.actuators}
        for j in spec.joints:
            if j.name and j.name not in covered and j.type in (mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE):
                act = spec.add_actuator(name=f"A_{j.name}", target=j.name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
                act.set_to_position(kp=kp)
                act.ctrlrange = list(j.range)
                act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
    return spec


def load_robot_spec(path: str | Path) -> RobotSpec:
    path = Path(path).resolve()
    raw = read_spec_toml(path, "robot spec", ("name", "model", "wrist_joints", "fingertips", "finger_map"), "task_compiler/robots/userspec.py")
    model = (path.parent / raw["model"]).resolve()
    root = raw.get("root_body", "mount")
    kp = raw.get("actuators", {}).get("kp")
    build = partial(_build, model, root, bool(raw.get("radians", True)), kp)
    try:
        m = build().compile()
    except ValueError as e:
        raise RobotError(f"robot model does not compile: {str(e).splitlines()[0]}", where=model, fix="open it in MuJoCo's viewer to find the error") from None
    joints = [m.joint(i).name for i in range(m.njnt) if m.jnt_type[i] in (2, 3)]
    wrist = tuple(raw["wrist_joints"])
    missing = [j for j in wrist if j not in joints]
    if missing:
        raise RobotError(f"wrist joint '{missing[0]}' not in the model", where=path, fix=f"joints: {', '.join(joints)}")
    fingers = tuple(raw.get("finger_joints", [j for j in joints if j not in wrist]))
    tips = {f: tuple(v) for f, v in raw["fingertips"].items()}
    for f, (site, geom) in tips.items():
        for kind, name in (("site", site), ("geom", geom)):
            try:
                getattr(m, kind)(name)
            except KeyError:
                raise RobotError(f"fingertip {f}: {kind} '{name}' not in the model", where=path, fix=f"name an existing {kind}") from None
    kps = tuple((k["name"], "site" if "site" in k else "body", k.get("site", k.get("body"))) for k in raw.get("keypoints", []))
    if not kps:
        kps = (("wrist", "body", root),) + tuple((f"{f}_tip", "site", site) for f, (site, _) in tips.items())
    return RobotSpec(
        name=str(raw["name"]),
        build=build,
        wrist_joints=wrist,
        finger_joints=fingers,
        fingertips=tips,
        finger_map=dict(raw["finger_map"]),
        keypoints=kps,
        root_body=root,
        hand_scale=raw.get("hand_scale"),
        mount=check_mount(raw.get("mount", "axial"), path),
        source=ModelSource(description=f"user robot spec {path}", licence=str(raw.get("licence", "unknown")), files=lambda: (path, model)),
    )
