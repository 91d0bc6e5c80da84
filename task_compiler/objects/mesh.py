"""Load a mesh file and repair what can be repaired; refuse the rest with the reason."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import trimesh

from task_compiler.errors import MeshError

MESH_SUFFIXES = (".stl", ".obj", ".ply", ".off", ".glb")


@dataclass
class RepairReport:
    """What repair changed: counts before/after, in mesh units."""

    merged_vertices: int = 0
    removed_degenerate: int = 0
    removed_duplicate: int = 0
    flipped_winding: bool = False
    filled_holes: bool = False
    notes: list[str] = field(default_factory=list)

    def to_dict(self) -> dict:
        return dict(self.__dict__)


def load_mesh(path: str | Path, scale: float = 1.0) -> trimesh.Trimesh:
    """Load STL/OBJ/PLY (scenes are concatenated into one mesh); ``scale`` converts to metres."""
    path = Path(path)
    if not path.is_file():
        raise MeshError("object mesh not found", where=path, fix="check [object] file = ... (relative to the task file)")
    if path.suffix.lower() not in MESH_SUFFIXES:
        raise MeshError(f"unsupported mesh format '{path.suffix}'", where=path, fix=f"convert to one of {', '.join(MESH_SUFFIXES)}")
    if path.suffix.lower() == ".stl":
        _check_stl(path)
    try:
        loaded = trimesh.load(path, force="mesh", process=False)
    except Exception as e:  # trimesh raises many types for corrupt files (a missing optional decoder among them)
        raise MeshError(f"cannot parse the {path.suffix.lstrip('.').upper()} file ({type(e).__name__})", where=path, fix="re-export the mesh from your modelling tool") from None
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0 or len(loaded.vertices) == 0:
        raise MeshError("mesh is empty (no faces)", where=path, fix="export the object with its geometry, not an empty scene")
    if not np.all(np.isfinite(loaded.vertices)):
        bad = int(np.argwhere(~np.isfinite(loaded.vertices))[0][0])
        raise MeshError(f"vertex {bad} is not a finite number (NaN or Inf)", where=path, fix="the file is damaged: re-export the mesh from your modelling tool")
    if len(loaded.faces) > MAX_FACES:
        raise MeshError(
            f"mesh has {len(loaded.faces)} faces, more than the {MAX_FACES} MuJoCo takes",
            where=path,
            fix=f"simplify it below {MAX_FACES} faces (e.g. Blender's Decimate, or trimesh's simplify_quadric_decimation) and compile again",
        )
    if scale != 1.0:
        loaded.apply_scale(scale)
    size = float(np.max(loaded.extents))
    if not (MIN_SIZE <= size <= MAX_SIZE):
        raise MeshError(
            f"mesh is {size:.3g} m across after scale {scale:g}: not a hand-held object", where=path, fix="set [object] scale so the mesh is in metres (0.001 for millimetres, 0.01 for centimetres)"
        )
    return loaded


#: a hand-held object's largest extent [m] (TCDM's smallest, the cube, is 25 mm; the largest 0.4 m)
MIN_SIZE, MAX_SIZE = 0.002, 5.0
#: MuJoCo's limit on a mesh's faces (its compiler refuses more: "number of faces should be between 1 and 200000")
MAX_FACES = 200_000


def _check_stl(path: Path) -> None:
    """An STL is binary (80-byte header, a face count, 50 bytes a face) or ASCII ("solid ... facet")."""
    data = path.read_bytes()
    if len(data) >= 84:
        n = int.from_bytes(data[80:84], "little")
        if len(data) == 84 + 50 * n:
            if n == 0:
                raise MeshError("the STL holds no triangles (a valid, empty binary STL)", where=path, fix="export the object with its geometry, not an empty selection")
            return
    head = data[:1024].lstrip().lower()
    if head.startswith(b"solid") and b"facet" in data[: 1 << 16].lower():
        return
    raise MeshError(f"not an STL file ({len(data)} bytes: neither binary STL, 84 + 50 x faces bytes, nor ASCII 'solid ... facet')", where=path, fix="re-export the mesh as STL (or OBJ / PLY)")


def repair_mesh(mesh: trimesh.Trimesh, where: str | Path = "mesh") -> tuple[trimesh.Trimesh, RepairReport]:
    """Merge vertices, drop degenerate and duplicate faces, fix winding, fill small holes.

    Raises MeshError when the result is empty, not watertight, or encloses no volume.
    """
    rep = RepairReport()
    m = mesh.copy()
    if len(m.faces) == 0:
        raise MeshError("mesh is empty (no faces)", where=where, fix="export the object with its geometry")
    if not np.all(np.isfinite(m.vertices)):
        raise MeshError("mesh has non-finite vertex coordinates", where=where, fix="re-export the mesh")
    nv = len(m.vertices)
    m.merge_vertices()
    rep.merged_vertices = nv - len(m.vertices)
    nondeg = m.nondegenerate_faces()
    rep.removed_degenerate = int((~nondeg).sum())
    m.update_faces(nondeg)
    uniq = m.unique_faces()
    rep.removed_duplicate = int((~uniq).sum())
    m.update_faces(uniq)
    m.remove_unreferenced_vertices()
    if len(m.faces) == 0:
        raise MeshError("mesh has only degenerate faces", where=where, fix="re-export the mesh with real geometry")
    if not m.is_watertight:
        rep.filled_holes = bool(trimesh.repair.fill_holes(m))
    if not m.is_watertight:
        _, counts = np.unique(m.edges_sorted, axis=0, return_counts=True)
        raise MeshError(
            f"mesh is not watertight after repair ({int(np.sum(counts == 1))} open edges, {int(np.sum(counts > 2))} edges shared by more than two faces)",
            where=where,
            fix="close its holes in a mesh editor (e.g. Blender's 3D-Print toolbox) and export it again",
        )
    if not m.is_winding_consistent:
        trimesh.repair.fix_winding(m)
        rep.flipped_winding = True
    if not m.is_winding_consistent:
        raise MeshError("mesh is non-manifold beyond repair (inconsistent winding)", where=where, fix="remesh it in a mesh editor")
    if m.volume < 0:
        m.invert()
        rep.flipped_winding = True
    if not (m.volume > 1e-12):
        raise MeshError(f"mesh encloses no volume ({m.volume:.3g} m^3)", where=where, fix="check the mesh is a closed solid in metres (set scale)")
    return m, rep
