"""The objects stage: the task's object built (repaired mesh, convex pieces, mass properties) into
a cached folder with ``object.json`` (objects/build.py does the work)."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path
from typing import Any

from task_compiler.cache import StageKey
from task_compiler.hashing import sha256_file, sha256_json
from task_compiler.objects import STAGE_VERSION
from task_compiler.tools import tool_versions
from task_compiler.types import StageContext


def key(ctx: StageContext) -> StageKey:
    """The objects stage's key; a suite object, which the source places, reads the source stage's
    key from ``ctx.keys["source"]``."""
    spec, src = ctx.spec, ctx.keys.get("source")
    inputs = {}
    if spec.object.shape == "mesh":
        f = Path(spec.object.params["file"])
        inputs["mesh"] = sha256_file(f) if f.is_file() else "missing"
    if spec.object.shape == "mjcf":
        from task_compiler.objects.mjcf_object import model_files

        inputs["model"] = sha256_json({p.name: sha256_file(p) for p in model_files(Path(spec.object.params["xml"]))})
    if spec.object.shape == "suite":  # placed as the chosen demonstration places it (source stage)
        from task_compiler.sources.adroit import suite_xml

        if src is None:
            raise ValueError("a suite object's key follows the source stage's: pass its key (pipeline.stage_keys does)")
        inputs["model"] = sha256_file(suite_xml(spec.object.params["env"]))
        inputs["source"] = src.digest
    return StageKey("objects", STAGE_VERSION, spec.object.to_config(), inputs, tool_versions("numpy", "trimesh", "coacd"))


def load(folder: Path) -> dict[str, Any]:
    """The stage's output: ``object.json`` (name, shape, parts, mass properties, repair report)."""
    from task_compiler.objects.build import load_object

    return load_object(folder)


def run(ctx: StageContext, out: Path) -> None:
    """Build the object into ``out``; a suite object where the source stage's demonstration placed it."""
    from task_compiler.objects.build import build_object

    obj_spec = ctx.spec.object
    if obj_spec.shape == "suite":
        placement = json.loads((ctx.dirs["source"] / "demo.json").read_text()).get("scene_placement") or {}
        obj_spec = replace(obj_spec, params={**obj_spec.params, "placement": placement})
    build_object(obj_spec, out)
