"""Objects defined in an MJCF file (e.g. TCDM's asset tree): take the geometry and mass of one body.

Collision geoms become convex parts (their meshes' hulls, or the primitive itself), the visual
geom's mesh becomes the visual; mass, centre of mass and inertia are MuJoCo's own for that model
(TCDM simulated exactly these), all in the body's frame.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh

from task_compiler.errors import MeshError


def _geom_mesh(model, gid: int) -> trimesh.Trimesh:
    import mujoco

    t = model.geom_type[gid]
    size = model.geom_size[gid]
    if t == mujoco.mjtGeom.mjGEOM_MESH:
        mid = model.geom_dataid[gid]
        va, vn = model.mesh_vertadr[mid], model.mesh_vertnum[mid]
        fa, fn = model.mesh_faceadr[mid], model.mesh_facenum[mid]
        return trimesh.Trimesh(model.mesh_vert[va : va + vn].copy(), model.mesh_face[fa : fa + fn].copy(), process=True)
    if t == mujoco.mjtGeom.mjGEOM_BOX:
        return trimesh.creation.box(extents=2 * size)
    if t == mujoco.mjtGeom.mjGEOM_SPHERE:
        return trimesh.creation.icosphere(subdivisions=3, radius=size[0])
    if t == mujoco.mjtGeom.mjGEOM_CYLINDER:
        return trimesh.creation.cylinder(radius=size[0], height=2 * size[1], sections=48)
    if t == mujoco.mjtGeom.mjGEOM_CAPSULE:
        return trimesh.creation.capsule(radius=size[0], height=2 * size[1], count=[24, 24])
    if t == mujoco.mjtGeom.mjGEOM_ELLIPSOID:
        m = trimesh.creation.icosphere(subdivisions=3, radius=1.0)
        m.apply_scale(size)
        return m
    raise MeshError(f"geom type {int(t)} not supported as an object part", fix="use meshes or primitives")


def _in_body_frame(model, gid: int, mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    import mujoco

    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, model.geom_quat[gid])
    T = np.eye(4)
    T[:3, :3] = rot.reshape(3, 3)
    T[:3, 3] = model.geom_pos[gid]
    return mesh.copy().apply_transform(T)


def extract(xml: Path, body: str = "object") -> tuple[trimesh.Trimesh | None, list[trimesh.Trimesh], dict]:
    """(visual mesh or None, convex parts, mass properties dict) of ``body`` in its own frame."""
    import mujoco

    from task_compiler.robots.mjcf import absolutize_assets

    xml = Path(xml)
    spec = mujoco.MjSpec.from_file(str(xml))
    absolutize_assets(spec, xml.parent)
    model = spec.compile()
    try:
        bid = model.body(body).id
    except KeyError:
        raise MeshError(f"no body '{body}' in the object model", where=xml, fix="name the object's root body 'object'") from None
    visual, parts = None, []
    for g in range(model.ngeom):
        if model.geom_bodyid[g] != bid:
            continue
        mesh = _in_body_frame(model, g, _geom_mesh(model, g))
        if model.geom_contype[g] or model.geom_conaffinity[g]:
            parts.append(mesh.convex_hull)
        elif model.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH and visual is None:
            visual = mesh
    if not parts:
        raise MeshError("the object body has no collision geom", where=xml, fix="give it contact geoms")
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, model.body_iquat[bid])
    R = rot.reshape(3, 3)
    inertia = R @ np.diag(model.body_inertia[bid]) @ R.T
    props = {
        "mass": float(model.body_mass[bid]),
        "com": [float(x) for x in model.body_ipos[bid]],
        "inertia": [float(inertia[0, 0]), float(inertia[1, 1]), float(inertia[2, 2]), float(inertia[0, 1]), float(inertia[0, 2]), float(inertia[1, 2])],
        "volume": float(sum(p.volume for p in parts)),
    }
    props["density"] = props["mass"] / props["volume"]
    return visual, parts, props


def model_files(xml: Path) -> list[Path]:
    """The object XML and every mesh it loads (hashed for the cache key)."""
    import mujoco

    from task_compiler.robots.mjcf import absolutize_assets

    spec = mujoco.MjSpec.from_file(str(xml))
    absolutize_assets(spec, Path(xml).parent)
    return [Path(xml)] + sorted({Path(m.file) for m in spec.meshes if m.file})
