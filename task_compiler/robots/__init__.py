"""Robots: specs and models of hands on a 6-dof wrist."""

from __future__ import annotations

from task_compiler.errors import RobotError
from task_compiler.robots.spec import MANO_FINGERS, ModelSource, RobotSpec


def get_robot(name: str) -> RobotSpec:
    """The built-in robot called ``name``."""
    from task_compiler.robots import adroit

    robots = {"adroit": adroit.ADROIT}
    if name not in robots:
        raise RobotError(f"robot '{name}' unknown", fix=f"known: {', '.join(sorted(robots))}")
    return robots[name]


__all__ = ["MANO_FINGERS", "ModelSource", "RobotSpec", "get_robot"]
