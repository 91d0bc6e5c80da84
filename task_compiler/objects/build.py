"""The objects stage: spec -> repaired visual mesh, convex parts, mass properties (files in a folder)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import trimesh

from task_compiler.objects import OBJECT_JSON, STAGE_VERSION, inertia, primitives  # noqa: F401  (re-exported)
from task_compiler.objects import decompose as _decompose
from task_compiler.objects import mesh as _mesh
from task_compiler.types import ObjectSpec

VISUAL_FILE = "visual.stl"


def source_mesh(spec: ObjectSpec) -> tuple[trimesh.Trimesh, _mesh.RepairReport]:
    """The object's watertight mesh in its own frame [m], repaired."""
    if spec.shape == "mesh":
        raw = _mesh.load_mesh(spec.params["file"], scale=float(spec.params.get("scale", 1.0)))
        return _mesh.repair_mesh(raw, where=spec.params["file"])
    return _mesh.repair_mesh(primitives.build_primitive(spec), where=f"procedural {spec.shape} '{spec.name}'")


def _write_meshes(out_dir: Path, visual: trimesh.Trimesh, hulls: list[trimesh.Trimesh]) -> list[dict[str, Any]]:
    """visual.stl and hull_NNN.stl; returns the parts' records for object.json."""
    visual.export(out_dir / VISUAL_FILE, file_type="stl")
    parts = []
    for i, h in enumerate(hulls):
        name = f"hull_{i:03d}.stl"
        h.export(out_dir / name, file_type="stl")
        parts.append({"file": name, "volume": float(h.volume), "vertices": int(len(h.vertices))})
    return parts


def build_mjcf_object(spec: ObjectSpec, out_dir: Path) -> dict[str, Any]:
    """An object taken from an MJCF body as it is (TCDM-faithful: its convex pieces and mass)."""
    from task_compiler.objects import mjcf_object

    visual, hulls, props = mjcf_object.extract(Path(spec.params["xml"]), spec.params.get("body", "object"))
    if visual is None:
        visual = trimesh.util.concatenate(hulls)
    decompose = spec.params.get("decompose", "as-is")
    if decompose == "coacd":  # our own decomposition of the visual mesh; MuJoCo's mass as TCDM simulated it
        visual, _ = _mesh.repair_mesh(visual, where=f"{Path(spec.params['xml']).name} visual mesh")
        hulls = _decompose.decompose(visual, spec.threshold, spec.max_hulls, label=spec.name)
    parts = _write_meshes(out_dir, visual, hulls)
    lo, hi = visual.bounds
    info = {
        "name": spec.name,
        "shape": spec.shape,
        "visual": VISUAL_FILE,
        "parts": parts,
        "mass_from": "model",
        "mass_source": f"MuJoCo model {Path(spec.params['xml']).name} (its geoms at their density or mass)",
        "mass_properties": props,
        "exact_mesh_mass": None,
        "hulls_mass": props["mass"],
        "exact_volume": None,
        "hulls_volume": props["volume"],
        "bounds": [[float(x) for x in lo], [float(x) for x in hi]],
        "threshold": spec.threshold if decompose == "coacd" else None,
        "repair": {"notes": ["taken as-is from the model's convex pieces" if decompose == "as-is" else "visual mesh decomposed with coacd"]},
        "friction": list(spec.friction),
        "rgba": list(spec.rgba),
        "decomposition": {"tool": "coacd", "threshold": spec.threshold} if decompose == "coacd" else {"tool": "as-is", "from": "the model's convex pieces (TCDM's)"},
    }
    (out_dir / OBJECT_JSON).write_text(json.dumps(info, indent=2))
    return info


def build_object(spec: ObjectSpec, out_dir: Path) -> dict[str, Any]:
    """Write visual.stl, hull_NNN.stl and object.json into out_dir; return the object.json content."""
    out_dir.mkdir(parents=True, exist_ok=True)
    if spec.shape == "mjcf":
        return build_mjcf_object(spec, out_dir)
    if spec.shape == "suite":
        from task_compiler.objects.suite import build_suite_object

        return build_suite_object(spec, out_dir)
    mesh, report = source_mesh(spec)
    hulls = _decompose.decompose(mesh, spec.threshold, spec.max_hulls, label=spec.name)
    exact = inertia.from_mesh(mesh, spec.density)
    from_hulls = inertia.from_parts(hulls, spec.density)
    props = exact if spec.mass_from == "mesh" else from_hulls
    if spec.mass is not None:
        props = props.scaled_to(spec.mass)
    parts = _write_meshes(out_dir, mesh, hulls)
    lo, hi = mesh.bounds
    info = {
        "name": spec.name,
        "shape": spec.shape,
        "visual": VISUAL_FILE,
        "parts": parts,
        "mass_from": spec.mass_from,
        "mass_source": "measured" if spec.mass is not None else f"density {spec.density:g} kg/m^3",
        "mass_properties": props.to_dict(),
        "exact_mesh_mass": exact.mass if spec.mass is None else None,
        "hulls_mass": from_hulls.mass if spec.mass is None else None,
        "exact_volume": exact.volume,
        "hulls_volume": from_hulls.volume,
        "bounds": [[float(x) for x in lo], [float(x) for x in hi]],
        "threshold": spec.threshold,
        "repair": report.to_dict(),
        "friction": list(spec.friction),
        "rgba": list(spec.rgba),
    }
    (out_dir / OBJECT_JSON).write_text(json.dumps(info, indent=2))
    return info


def load_object(folder: Path) -> dict[str, Any]:
    """A built object's ``object.json``, as ``build_object`` wrote it."""
    return json.loads((folder / OBJECT_JSON).read_text())
