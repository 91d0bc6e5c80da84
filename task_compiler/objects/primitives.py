"""Procedural object meshes, watertight, centred at their bounding-box centre [m]."""

from __future__ import annotations

import numpy as np
import trimesh

from task_compiler.errors import MeshError
from task_compiler.types import ObjectSpec


def _positive(spec: ObjectSpec, key: str, n: int = 1) -> np.ndarray:
    try:
        v = np.atleast_1d(np.asarray(spec.params[key], dtype=float))
    except (TypeError, ValueError):
        v = np.full(n + 1, np.nan)  # not numbers: the message below
    if v.shape != (n,) or not np.all(np.isfinite(v)) or np.any(v <= 0):
        raise MeshError(
            f"object '{spec.name}': {key} = {spec.params[key]!r} must be {n} positive number(s) [m]",
            fix=f"set {key} in [object]",
        )
    return v


def _centre(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    lo, hi = mesh.bounds
    mesh.apply_translation(-(lo + hi) / 2.0)
    return mesh


def _cup(radius: float, height: float, wall: float) -> trimesh.Trimesh:
    """A cup: a cylinder with a closed bottom and an open top, wall thickness ``wall``."""
    if wall >= radius or wall >= height:
        raise MeshError(f"cup wall {wall} m must be thinner than its radius and height", fix="reduce wall")
    inner = radius - wall
    # profile in the (r, z) half-plane, revolved about z: outer wall up, rim, inner wall down, floor
    profile = np.array([[0.0, 0.0], [radius, 0.0], [radius, height], [inner, height], [inner, wall], [0.0, wall]])
    return trimesh.creation.revolve(profile, sections=64)


def build_primitive(spec: ObjectSpec) -> trimesh.Trimesh:
    """Mesh for a procedural shape; the cylinder, capsule and cup axes are along z."""
    s = spec.shape
    if s == "sphere":
        mesh = trimesh.creation.icosphere(subdivisions=4, radius=float(_positive(spec, "radius")[0]))
    elif s == "box":
        mesh = trimesh.creation.box(extents=_positive(spec, "size", 3))
    elif s == "cylinder":
        mesh = trimesh.creation.cylinder(radius=float(_positive(spec, "radius")[0]), height=float(_positive(spec, "height")[0]), sections=64)
    elif s == "capsule":
        mesh = trimesh.creation.capsule(radius=float(_positive(spec, "radius")[0]), height=float(_positive(spec, "length")[0]), count=[32, 32])
    elif s == "torus":
        major, minor = float(_positive(spec, "major_radius")[0]), float(_positive(spec, "minor_radius")[0])
        if minor >= major:
            raise MeshError(f"torus minor_radius {minor} must be below major_radius {major}", fix="reduce minor_radius")
        mesh = trimesh.creation.torus(major_radius=major, minor_radius=minor, major_sections=64, minor_sections=32)
    elif s == "pyramid":
        bx, by = _positive(spec, "base", 2)
        h = float(_positive(spec, "height")[0])
        pts = np.array([[-bx / 2, -by / 2, 0], [bx / 2, -by / 2, 0], [bx / 2, by / 2, 0], [-bx / 2, by / 2, 0], [0, 0, h]])
        mesh = trimesh.convex.convex_hull(pts)
    elif s == "cup":
        mesh = _cup(float(_positive(spec, "radius")[0]), float(_positive(spec, "height")[0]), float(_positive(spec, "wall")[0]))
    else:
        raise MeshError(f"'{s}' is not a procedural shape", fix='use a primitive or shape = "mesh" with file = ...')
    mesh.fix_normals()
    return _centre(mesh)
