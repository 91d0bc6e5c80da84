"""Named index tables of a bundle's scene, read once from its model and manifest: what the env,
the gate and the planner look up (robot joints, the object, the table, the pre-grasp key)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

from task_compiler.bundle.schema import object_kind
from task_compiler.mjutil import collision_geoms, dof_adr, qpos_adr, subtree_bodies
from task_compiler.world import OBJECT_BODY, PREGRASP_KEY, TABLE_GEOM


@dataclass(frozen=True)
class SceneIndex:
    """robot_qpos / robot_dof: qpos and dof addresses of the manifest's ``robot.joints``, in order;
    robot_root: the hand's root body; object_body: the tracked body (its centre of mass is what the
    reward follows); mass_body: the body whose mass and friction randomisation scales (an
    articulated object's moving part); object_roots: the bodies the object is made of (an
    articulated object's subtrees; a free object: its body alone); table_geom: the table top (the
    manifest's ``scene_names`` where the scene names it otherwise); pregrasp_key: the keyframe
    holding the pre-grasp (None where the scene has none)."""

    robot_qpos: np.ndarray
    robot_dof: np.ndarray
    robot_root: int
    object_body: int
    mass_body: int
    object_roots: tuple[int, ...]
    articulated: bool
    table_geom: int
    pregrasp_key: int | None

    @staticmethod
    def of(model: mujoco.MjModel, manifest: dict[str, Any]) -> SceneIndex:
        rc, obj = manifest["robot"], manifest["object"]
        articulated = object_kind(manifest) == "articulated"
        body = model.body(obj.get("body") or OBJECT_BODY).id
        roots = tuple(model.body(r).id for r in obj["roots"]) if articulated else (body,)
        key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, PREGRASP_KEY)
        return SceneIndex(
            robot_qpos=qpos_adr(model, rc["joints"]),
            robot_dof=dof_adr(model, rc["joints"]),
            robot_root=model.body(rc["root_body"]).id,
            object_body=body,
            mass_body=model.body(obj.get("mass_body") or obj.get("body") or OBJECT_BODY).id,
            object_roots=roots,
            articulated=articulated,
            table_geom=model.geom((manifest.get("scene_names") or {}).get("table_geom", TABLE_GEOM)).id,
            pregrasp_key=key if key >= 0 else None,
        )

    def hand_geoms(self, model: mujoco.MjModel) -> set[int]:
        """The hand's colliding geoms (contype or conaffinity)."""
        return set(collision_geoms(model, subtree_bodies(model, self.robot_root)))

    def object_geoms(self, model: mujoco.MjModel) -> list[int]:
        """The object's colliding geoms: an articulated object's whole subtrees, a free object's body."""
        bodies = subtree_bodies(model, *self.object_roots) if self.articulated else {self.object_body}
        return collision_geoms(model, bodies)
