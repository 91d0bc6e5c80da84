"""The source stage: a task's input read into a ``Demonstration``, cached as demo.npz + demo.json.

``key`` names what the output depends on (the source's own ``key_config`` beside the task id
and control settings); ``run`` reads the input through the registered source; ``load`` reads a
cached output back.
"""

from __future__ import annotations

import json
from pathlib import Path

from task_compiler.cache import StageKey
from task_compiler.sources import get_source
from task_compiler.tools import tool_versions
from task_compiler.types import Demonstration, ObjectTrajectory, SourceFile, StageContext

#: the optional per-frame arrays a Demonstration may carry, as stored in demo.npz
_EXTRA = ("hand_qpos", "object_joint_qpos", "human_keypoints", "contact_targets")


def key(ctx: StageContext) -> StageKey:
    """The source stage's key; a source that follows the objects stage (a TCDM file) reads its key
    from ``ctx.keys["objects"]``."""
    spec, obj = ctx.spec, ctx.keys.get("objects")
    src = get_source(spec.source, spec.path)
    if src.follows_objects and obj is None:
        raise ValueError(f"the {spec.source} source's key follows the objects stage's: pass its key (pipeline.stage_keys does)")
    config = {"source": spec.source, "task_id": str(spec.task_id), "control": spec.control.to_dict(), **src.key_config(spec, obj)}
    return StageKey("source", src.stage_version, config, {}, tool_versions(*src.tools))


def run(ctx: StageContext, out: Path) -> None:
    """Read the task's input and write the Demonstration into ``out``."""
    import numpy as np

    demo = get_source(ctx.spec.source, ctx.spec.path).load(ctx.spec)
    tr = demo.trajectory
    extra = {k: getattr(demo, k) for k in _EXTRA if getattr(demo, k) is not None}
    np.savez(out / "demo.npz", time=tr.time, position=tr.position, quaternion=tr.quaternion, **extra)
    meta = {
        "task_id": demo.task_id,
        "robot": demo.robot,
        "pregrasp_joints": demo.pregrasp_joints,
        "pregrasp_fingertips": demo.pregrasp_fingertips,
        "sources": [s.to_dict() for s in demo.sources],
        "source_kind": demo.source_kind,
        "notes": list(demo.notes),
        "hand_joints": list(demo.hand_joints),
        "object_joints": list(demo.object_joints),
        "scene_placement": demo.scene_placement,
    }
    (out / "demo.json").write_text(json.dumps(meta, indent=2))


def load(folder: Path) -> Demonstration:
    """The Demonstration a ``run`` wrote into ``folder``."""
    import numpy as np

    meta = json.loads((folder / "demo.json").read_text())
    with np.load(folder / "demo.npz", allow_pickle=False) as z:
        traj = ObjectTrajectory(time=z["time"], position=z["position"], quaternion=z["quaternion"])
        extra = {k: z[k] for k in _EXTRA if k in z.files}
    return Demonstration(
        task_id=meta["task_id"],
        trajectory=traj,
        robot=meta["robot"],
        pregrasp_joints=meta["pregrasp_joints"],
        pregrasp_fingertips={k: tuple(v) for k, v in meta["pregrasp_fingertips"].items()} if meta.get("pregrasp_fingertips") else None,
        sources=tuple(SourceFile(**s) for s in meta["sources"]),
        source_kind=meta["source_kind"],
        notes=tuple(meta["notes"]),
        hand_joints=tuple(meta.get("hand_joints", ())),
        object_joints=tuple(meta.get("object_joints", ())),
        scene_placement=meta.get("scene_placement"),
        **extra,
    )
