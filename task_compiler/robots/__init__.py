"""Robots: specs and models of hands on a 6-dof wrist."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from task_compiler.errors import RobotError
from task_compiler.robots.spec import MANO_FINGERS, ModelSource, RobotSpec

BUILTIN = ("adroit", "dhand", "dmanus")
#: built-in hands from the user's URDFs (robots/urdf.py, HANDS_ROOT)
URDF_HANDS = ("allegro", "leap", "inspire")


def get_robot(name: str, model: str | Path | None = None, hand_spec: str | Path | None = None) -> RobotSpec:
    """A built-in robot by name, TCDM's original model (``model`` = its base.xml or folder) for
    dhand/dmanus, a URDF hand (``allegro``, ``leap``, ``inspire`` on HANDS_ROOT; ``urdf:PATH`` with
    ``hand_spec``), or a spec file (a .toml: an MJCF robot, or a URDF hand where it names ``urdf``)."""
    from task_compiler.robots import urdf

    name = str(name)
    if name.startswith("urdf:"):
        if hand_spec is None:
            raise RobotError(f"robot '{name}' needs a hand spec", fix="pass --hand-spec SPEC.toml (fingertip links, finger map; robots/urdf.py)")
        return urdf.urdf_robot(urdf.read_hand_spec(hand_spec, urdf=name[len("urdf:") :]))
    if name in URDF_HANDS:
        return urdf.builtin(name)
    if name.endswith(".toml") or Path(name).is_file():
        import tomllib

        try:
            is_urdf = "urdf" in tomllib.loads(Path(name).read_text())
        except (OSError, tomllib.TOMLDecodeError):
            is_urdf = False
        if is_urdf:
            return urdf.urdf_robot(urdf.read_hand_spec(name))
        from task_compiler.robots.userspec import load_robot_spec

        return load_robot_spec(name)
    if name not in BUILTIN:
        raise RobotError(f"robot '{name}' unknown", fix=f"known: {', '.join(BUILTIN + URDF_HANDS)}, urdf:PATH with --hand-spec, or a robot spec .toml")
    if model is not None:
        if name == "adroit":
            raise RobotError("--robot-model is for dhand and dmanus (TCDM's originals)", fix="drop --robot-model for adroit: it is built from gymnasium-robotics")
        from task_compiler.robots.robel import original

        return original(name, model)
    if name == "adroit":
        from task_compiler.robots.adroit import ADROIT

        return ADROIT
    from task_compiler.robots import robel

    return {"dhand": robel.DHAND, "dmanus": robel.DMANUS}[name]


__all__ = ["BUILTIN", "MANO_FINGERS", "URDF_HANDS", "ModelSource", "RobotSpec", "get_robot"]


def model_hash(robot: RobotSpec) -> str:
    """The robot model's files, hashed (a stage that builds on the model depends on them)."""
    from task_compiler.hashing import sha256_file, sha256_json

    return sha256_json({p.name: sha256_file(p) for p in robot.source.files()})


def pregrasp_vector(robot: RobotSpec, joints: dict[str, float] | None, model_ranges: dict[str, tuple[float, float]], where: Path, clip: list | None = None) -> np.ndarray:
    """Joint values by name -> (nq,) array in robot.joints order; unnamed joints take the rest pose.

    clip: None refuses values outside a joint's range; a list clips them and records
    (joint, value, clipped) in it (recorded data such as TCDM's exceeds soft limits)."""
    from task_compiler.errors import TaskFileError

    joints = dict(joints or {})
    unknown = sorted(set(joints) - set(robot.joints))
    if unknown:
        raise TaskFileError(
            f"pre-grasp names joint '{unknown[0]}' which robot '{robot.name}' does not have",
            where=where,
            fix=f"known joints: {', '.join(robot.joints)}",
        )
    q = np.zeros(robot.nq)
    for i, name in enumerate(robot.joints):
        lo, hi = model_ranges[name]
        v = joints.get(name, robot.rest_pose.get(name, float(np.clip(0.0, lo, hi))))
        if not (lo - 1e-9 <= v <= hi + 1e-9):
            if clip is None:
                raise TaskFileError(f"pre-grasp {name} = {v} outside its range [{lo}, {hi}]", where=where, fix=f"set {name} within [{lo}, {hi}]")
            clip.append((name, v, float(np.clip(v, lo, hi))))
            v = float(np.clip(v, lo, hi))
        q[i] = v
    return q
