"""The DAPG suite: its four environments (scene, object, task metrics), how a file says which it is, and their scenes."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from task_compiler.errors import TaskFileError
from task_compiler.mjutil import collision_geoms, subtree_bodies

#: Physics steps per action in every DAPG environment (gymnasium-robotics adroit_*.py, frame_skip=5).
FRAME_SKIP = 5


@dataclass(frozen=True)
class Suite:
    """One DAPG environment: its scene in gymnasium-robotics and what identifies and restores it.

    state_keys: the initial-state keys besides qpos and qvel (detection and restore).
    object_roots: top-level bodies of the task's objects (their subtrees are "the object").
    tracked: the frame whose pose is the object trajectory: ("site" | "body", name).
    obs_qpos: (observation slice, qpos slice) that should agree (the hand joints).
    success: (measure name, function(model, data) -> value, threshold, "ge" | "le").
    """

    name: str
    xml: str
    state_keys: tuple[str, ...]
    object_roots: tuple[str, ...]
    tracked: tuple[str, str]
    obs_qpos: tuple[slice, slice]
    success: tuple[str, Callable[[Any, Any], float], float, str]

    def restore(self, model, data, state: dict[str, np.ndarray]) -> None:
        """DAPG's ``set_env_state``: the randomised placement into the model, then qpos/qvel."""
        import mujoco

        if self.name == "door":
            model.body_pos[model.body("frame").id] = state["door_body_pos"]
        elif self.name == "hammer":
            model.body_pos[model.body("nail_board").id] = state["board_pos"]
        elif self.name == "relocate":
            model.body_pos[model.body("Object").id] = state["obj_pos"]
            model.site_pos[model.site("target").id] = state["target_pos"]
        elif self.name == "pen":
            model.body_quat[model.body("target").id] = state["desired_orien"]
        mujoco.mj_resetData(model, data)
        data.qpos[:] = state["qpos"]
        data.qvel[:] = state["qvel"]
        mujoco.mj_forward(model, data)

    def placement(self, state: dict[str, np.ndarray]) -> dict[str, list[float]]:
        """The model edits ``restore`` makes, as data (the objects stage rebuilds the scene with them):
        body name (or ``site:<name>``) -> position."""
        keys = {"door": {"frame": "door_body_pos"}, "hammer": {"nail_board": "board_pos"}, "relocate": {"Object": "obj_pos", "site:target": "target_pos"}}.get(self.name, {})
        return {name: [float(x) for x in np.asarray(state[k]).ravel()] for name, k in keys.items()}


def _qpos_of(joint: str):
    return lambda m, d: float(d.qpos[m.joint(joint).qposadr[0]])


def _site_distance(a: str, b: str):
    return lambda m, d: float(np.linalg.norm(d.site_xpos[m.site(a).id] - d.site_xpos[m.site(b).id]))


def _body_site_distance(body: str, site: str):
    return lambda m, d: float(np.linalg.norm(d.xpos[m.body(body).id] - d.site_xpos[m.site(site).id]))


def _pen_alignment(m, d) -> float:
    top, bottom = d.site_xpos[m.site("object_top").id], d.site_xpos[m.site("object_bottom").id]
    ttop, tbot = d.site_xpos[m.site("target_top").id], d.site_xpos[m.site("target_bottom").id]
    a, b = top - bottom, ttop - tbot
    return float(a @ b / (np.linalg.norm(a) * np.linalg.norm(b)))


# Success measures and thresholds: gymnasium-robotics adroit_{door,hammer,relocate,pen}.py (DAPG's).
SUITES: dict[str, Suite] = {
    "door": Suite("door", "adroit_door.xml", ("door_body_pos",), ("frame",), ("site", "S_handle"), (slice(0, 27), slice(1, 28)),
                  ("door hinge angle [rad]", _qpos_of("door_hinge"), 1.35, "ge")),
    "hammer": Suite("hammer", "adroit_hammer.xml", ("board_pos", "target_pos"), ("Object", "nail_board"), ("body", "Object"), (slice(0, 26), slice(0, 26)),
                    ("nail head to goal [m]", _site_distance("S_target", "nail_goal"), 0.01, "le")),
    "relocate": Suite("relocate", "adroit_relocate.xml", ("obj_pos", "target_pos"), ("Object",), ("body", "Object"), (slice(0, 30), slice(0, 30)),
                      ("ball to target [m]", _body_site_distance("Object", "target"), 0.1, "le")),
    "pen": Suite("pen", "adroit_pen.xml", ("desired_orien",), ("Object",), ("body", "Object"), (slice(0, 24), slice(0, 24)),
                 ("pen-target alignment", _pen_alignment, 0.95, "ge")),
}  # fmt: skip


def detect_env(keys, where: str | Path) -> str:
    """The DAPG environment an initial-state dict belongs to, from its keys."""
    keys = set(keys)
    if "door_body_pos" in keys:
        return "door"
    if "board_pos" in keys:
        return "hammer"
    if "desired_orien" in keys:
        return "pen"
    if {"obj_pos", "target_pos"} <= keys:
        return "relocate"
    raise TaskFileError(
        f"unknown ADROIT environment (state keys: {', '.join(sorted(keys)) or 'none'})",
        where=where,
        fix="expected door_body_pos (door), board_pos (hammer), obj_pos+target_pos (relocate) or desired_orien (pen); or pass --adroit-env",
    )


def suite_xml(env: str) -> Path:
    from task_compiler.robots.adroit import assets_dir

    return assets_dir() / SUITES[env].xml


def suite_model(env: str):
    """The DAPG scene with DAPG's actuator sensitivities (gymnasium-robotics adroit_*.py ``__init__``):
    wrist gain 10 / bias -10, finger gain 1 / bias -1; the arm keeps the XML's."""
    import mujoco

    model = mujoco.MjModel.from_xml_path(str(suite_xml(env)))
    a0, a1 = model.actuator("A_WRJ1").id, model.actuator("A_WRJ0").id
    f0, f1 = model.actuator("A_FFJ3").id, model.actuator("A_THJ0").id
    model.actuator_gainprm[a0 : a1 + 1, :3] = [10, 0, 0]
    model.actuator_biasprm[a0 : a1 + 1, :3] = [0, -10, 0]
    model.actuator_gainprm[f0 : f1 + 1, :3] = [1, 0, 0]
    model.actuator_biasprm[f0 : f1 + 1, :3] = [0, -1, 0]
    return model


def subtree_geoms(model, roots) -> list[int]:
    """Collision geoms of the bodies under (and including) each named root."""
    return collision_geoms(model, subtree_bodies(model, *(model.body(r).id for r in roots)))
