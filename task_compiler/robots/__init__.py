"""Robots: specs and models of hands on a 6-dof wrist."""

from __future__ import annotations

from pathlib import Path

from task_compiler.errors import RobotError
from task_compiler.robots.spec import MANO_FINGERS, ModelSource, RobotSpec

BUILTIN = ("adroit", "dhand", "dmanus")


def get_robot(name: str, model: str | Path | None = None) -> RobotSpec:
    """A built-in robot by name, TCDM's original model (``model`` = its base.xml or folder) for
    dhand/dmanus, or a robot spec file (a path ending in .toml)."""
    if str(name).endswith(".toml") or Path(str(name)).is_file():
        from task_compiler.robots.userspec import load_robot_spec

        return load_robot_spec(name)
    if name not in BUILTIN:
        raise RobotError(f"robot '{name}' unknown", fix=f"known: {', '.join(BUILTIN)}, or a robot spec .toml")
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


__all__ = ["BUILTIN", "MANO_FINGERS", "ModelSource", "RobotSpec", "get_robot"]


def model_hash(robot: RobotSpec) -> str:
    """The robot model's files, hashed (a stage that builds on the model depends on them)."""
    from task_compiler.hashing import sha256_file, sha256_json

    return sha256_json({p.name: sha256_file(p) for p in robot.source.files()})
