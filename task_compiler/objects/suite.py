"""Articulated objects taken from the DAPG suite's scenes (door with hinge and latch, hammer and
nail board, ball): an MJCF fragment with the object bodies and their own joints.

The fragment is the suite's scene (gymnasium-robotics ``envs/assets/adroit_hand/adroit_<env>.xml``,
Apache-2.0) with the hand, table, mocap, lights, cameras, actuators, sensors and tendons removed,
the episode's placement applied (what DAPG's ``set_env_state`` writes into the model), textures
dropped, and, for the door, a massless ``object`` body at the handle site (as TCDM's door.xml).
World frame = the task frame (table top at z = 0, the same forearm mount as our Adroit).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from task_compiler.errors import MeshError
from task_compiler.mjutil import strip_textures
from task_compiler.objects import OBJECT_JSON
from task_compiler.types import ObjectSpec

FRAGMENT = "fragment.xml"
#: Names of the fragment's elements in a scene (the hand's assets share some, e.g. MatFoil).
PREFIX = "dapg_"
#: The tracked body per environment (the door handle, as TCDM's door.xml; the suite's "Object").
TRACKED_BODY = {"door": "object", "hammer": "Object", "relocate": "Object", "pen": "Object"}  # before PREFIX


def _strip(spec, env: str) -> None:
    import mujoco

    from task_compiler.sources.adroit import SUITES

    keep = set(SUITES[env].object_roots) | ({"target"} if env == "pen" else set())
    for body in list(spec.worldbody.bodies):
        if body.name not in keep:
            spec.delete(body)
    for kind in (mujoco.mjtObj.mjOBJ_GEOM, mujoco.mjtObj.mjOBJ_SITE, mujoco.mjtObj.mjOBJ_LIGHT, mujoco.mjtObj.mjOBJ_CAMERA):
        for el in list(spec.worldbody.find_all(kind)):
            if el.parent.name == "world" and not (env == "relocate" and el.name == "target"):  # the ball's target stays
                spec.delete(el)
    for group in (spec.actuators, spec.sensors, spec.tendons, spec.equalities):
        for el in list(group):
            spec.delete(el)
    strip_textures(spec)


def _prune_meshes(spec) -> None:
    import mujoco

    used = {g.meshname for g in spec.worldbody.find_all(mujoco.mjtObj.mjOBJ_GEOM) if g.meshname}
    for mesh in list(spec.meshes):
        if mesh.name not in used:
            spec.delete(mesh)
    spec.meshdir = ""
    m = spec.compile()
    used_mat = {m.mat(int(i)).name for i in np.concatenate([m.geom_matid, m.site_matid]) if i >= 0}
    for mat in list(spec.materials):
        if mat.name not in used_mat:
            spec.delete(mat)


def _neutral_settings(spec) -> None:
    """The scene's own solver settings and no user data: the fragment brings only bodies."""
    import mujoco

    spec.option.iterations, spec.option.noslip_iterations = 100, 0
    spec.njmax, spec.nconmax = -1, -1
    for attr in ("nuser_body", "nuser_jnt", "nuser_geom", "nuser_site", "nuser_cam", "nuser_tendon", "nuser_actuator", "nuser_sensor"):
        setattr(spec, attr, -1)
    for kind in (mujoco.mjtObj.mjOBJ_BODY, mujoco.mjtObj.mjOBJ_JOINT, mujoco.mjtObj.mjOBJ_GEOM, mujoco.mjtObj.mjOBJ_SITE):
        for el in spec.worldbody.find_all(kind):
            el.userdata = []


def fragment_spec(env: str, placement: dict[str, list[float]]):
    """The MjSpec of the suite's objects for ``env`` with the episode's placement."""
    import mujoco

    from task_compiler.sources.adroit import suite_xml

    spec = mujoco.MjSpec.from_file(str(suite_xml(env)))
    _strip(spec, env)
    for name, pos in placement.items():
        if name.startswith("site:"):
            spec.site(name[5:]).pos = list(pos)
        else:
            spec.body(name).pos = list(pos)
    if env == "door":
        latch = spec.body("latch")
        site = spec.site("S_handle")
        latch.add_body(name="object", pos=list(site.pos))
    _prune_meshes(spec)
    _neutral_settings(spec)
    spec.modelname = f"dapg-{env}-objects"
    for i, g in enumerate(spec.worldbody.find_all(mujoco.mjtObj.mjOBJ_GEOM)):
        if not g.name:
            g.name = f"{env}_geom_{i:02d}"
    return spec


def _geom_volume(model, g: int) -> float:
    import mujoco

    t, s = model.geom_type[g], model.geom_size[g]
    if t == mujoco.mjtGeom.mjGEOM_SPHERE:
        return 4 / 3 * math.pi * s[0] ** 3
    if t == mujoco.mjtGeom.mjGEOM_BOX:
        return 8 * s[0] * s[1] * s[2]
    if t == mujoco.mjtGeom.mjGEOM_CYLINDER:
        return math.pi * s[0] ** 2 * 2 * s[1]
    if t == mujoco.mjtGeom.mjGEOM_CAPSULE:
        return math.pi * s[0] ** 2 * 2 * s[1] + 4 / 3 * math.pi * s[0] ** 3
    if t == mujoco.mjtGeom.mjGEOM_ELLIPSOID:
        return 4 / 3 * math.pi * s[0] * s[1] * s[2]
    return 0.0


def moving_body(model, tracked: int) -> int:
    """The jointed body nearest the world on the tracked body's chain (the door leaf, the hammer)."""
    chain, b = [], tracked
    while b > 0:
        chain.append(b)
        b = model.body_parentid[b]
    jointed = [b for b in chain if model.body_jntnum[b] > 0]
    if not jointed:
        raise MeshError("the tracked object body has no joint", fix="the object must be able to move")
    return jointed[-1]


def build_suite_object(spec: ObjectSpec, out_dir: Path) -> dict[str, Any]:
    """Write the fragment and object.json (mass properties of the moving body, the object's joints)."""
    import mujoco

    env = str(spec.params["env"])
    frag = fragment_spec(env, spec.params.get("placement", {}))
    model = frag.compile()
    (out_dir / FRAGMENT).write_text(frag.to_xml())
    tracked = TRACKED_BODY[env]
    bid = moving_body(model, model.body(tracked).id)
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, model.body_iquat[bid])
    R = rot.reshape(3, 3)
    inertia = R @ np.diag(model.body_inertia[bid]) @ R.T
    geoms = [g for g in range(model.ngeom) if model.geom_bodyid[g] == bid and (model.geom_contype[g] or model.geom_conaffinity[g])]
    volume = float(sum(_geom_volume(model, g) for g in geoms))
    props = {
        "mass": float(model.body_mass[bid]),
        "com": [float(x) for x in model.body_ipos[bid]],
        "inertia": [float(inertia[0, 0]), float(inertia[1, 1]), float(inertia[2, 2]), float(inertia[0, 1]), float(inertia[0, 2]), float(inertia[1, 2])],
        "volume": volume,
        "density": float(model.body_mass[bid]) / volume if volume > 0 else None,
    }
    info = {
        "name": spec.name,
        "shape": "suite",
        "kind": "articulated",
        "env": env,
        "fragment": FRAGMENT,
        # names as they are in a bundle's scene (PREFIX); the suite's own names without it
        "body": PREFIX + tracked,
        "mass_body": PREFIX + model.body(bid).name,
        "roots": [PREFIX + b.name for b in frag.worldbody.bodies],
        "joints": [PREFIX + model.joint(j).name for j in range(model.njnt)],
        "visual": None,
        "parts": [],
        "mass_from": "model",
        "mass_source": f"MuJoCo model {Path(spec.params.get('xml', env)).name} (the DAPG suite's inertials)",
        "mass_properties": props,
        "exact_mesh_mass": None,
        "hulls_mass": None,
        "exact_volume": None,
        "hulls_volume": volume,
        "bounds": None,
        "threshold": None,
        "repair": {"notes": [f"the DAPG {env} scene's objects as they are (primitive geoms, their own joints)"]},
        "friction": list(spec.friction),
        "rgba": list(spec.rgba),
    }
    (out_dir / OBJECT_JSON).write_text(json.dumps(info, indent=2))
    return info


def attach(spec, fragment: Path | str, frozen: dict[str, float] | None = None, offset=None) -> list[str]:
    """Attach the fragment's bodies to ``spec``'s world, names prefixed with PREFIX; returns its
    collision geom names (prefixed). ``frozen`` takes the fragment's own (unprefixed) joint names.

    frozen: joint values at which the object is welded in place (its joints removed): a static
    obstacle for the pre-grasp IK."""
    import mujoco

    child = mujoco.MjSpec.from_file(str(fragment))
    if frozen is not None:
        model = child.compile()
        data = mujoco.MjData(model)
        for name, v in frozen.items():
            data.qpos[model.joint(name).qposadr[0]] = v
        mujoco.mj_kinematics(model, data)
        for body in child.worldbody.find_all(mujoco.mjtObj.mjOBJ_BODY):
            b, p = model.body(body.name).id, model.body_parentid[model.body(body.name).id]
            # the body's pose relative to its parent at the frozen state
            pq = np.zeros(4)
            mujoco.mju_negQuat(pq, data.xquat[p])
            rel_pos = np.zeros(3)
            mujoco.mju_rotVecQuat(rel_pos, data.xpos[b] - data.xpos[p], pq)
            rel_quat = np.zeros(4)
            mujoco.mju_mulQuat(rel_quat, pq, data.xquat[b])
            body.pos, body.quat = rel_pos.tolist(), rel_quat.tolist()
            for j in list(body.joints):
                child.delete(j)
    names = geom_names(fragment)
    # the whole child at once: its default classes come over one time, however many roots it has
    pos = [0.0, 0.0, 0.0] if offset is None else [float(x) for x in offset]  # the task's placement for this robot
    spec.attach(child, prefix=PREFIX, frame=spec.worldbody.add_frame(pos=pos))
    return names


def geom_names(fragment: Path | str) -> list[str]:
    """The fragment's collision geoms as named in a scene (PREFIX)."""
    import mujoco

    m = mujoco.MjSpec.from_file(str(fragment)).compile()
    return [PREFIX + m.geom(g).name for g in range(m.ngeom) if m.geom_contype[g] or m.geom_conaffinity[g]]


def frozen_obstacle(fragment: Path | str, joints: dict[str, float], offset=None):
    """A scene callback adding the fragment welded at ``joints`` (the pre-grasp IK's obstacle)."""

    def add(spec) -> None:
        attach(spec, fragment, frozen=joints, offset=offset)

    return add
