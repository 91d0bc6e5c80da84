"""Model facts asked in many places, answered once: body subtrees, collision geoms, joint addresses.

Subtrees come from mink's utilities (``mink.utils.get_subtree_body_ids``), imported where asked
(the env's step never needs them).
"""

from __future__ import annotations

from collections.abc import Iterable

import mujoco
import numpy as np


def qpos_adr(model: mujoco.MjModel, joints: Iterable[str]) -> np.ndarray:
    """qpos addresses of the named (1-dof) joints, in order."""
    return np.array([model.joint(n).qposadr[0] for n in joints], dtype=int)


def dof_adr(model: mujoco.MjModel, joints: Iterable[str]) -> np.ndarray:
    """dof addresses of the named (1-dof) joints, in order."""
    return np.array([model.joint(n).dofadr[0] for n in joints], dtype=int)


def is_under(model: mujoco.MjModel, body: int, root: int) -> bool:
    """``body`` is ``root`` or one of its descendants (everything is under the world, 0)."""
    if root == 0:
        return True
    while body > 0:
        if body == root:
            return True
        body = int(model.body_parentid[body])
    return False


def subtree_bodies(model: mujoco.MjModel, *roots: int) -> set[int]:
    """The bodies under (and including) each root."""
    from mink.utils import get_subtree_body_ids

    return {b for r in roots for b in get_subtree_body_ids(model, r)}


def collision_geoms(model: mujoco.MjModel, bodies: Iterable[int]) -> list[int]:
    """The geoms of ``bodies`` that collide (contype or conaffinity set), in id order."""
    s = set(bodies)
    return [g for g in range(model.ngeom) if model.geom_bodyid[g] in s and (model.geom_contype[g] or model.geom_conaffinity[g])]
