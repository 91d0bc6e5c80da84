"""Domain randomisation: what ``TaskEnv`` samples per reset, and the pre-compiled width models."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from task_compiler.bundle.reader import Bundle, load_model
from task_compiler.errors import TaskCompilerError


@dataclass(frozen=True)
class Randomization:
    """Domain randomisation sampled per reset (off unless given).

    width_scale: (lo, hi) scale of the object along its frame's x and y axes (its width,
      as the paper's cracker box); realised with ``width_bins`` pre-compiled models.
    mass_scale: (lo, hi) multiplier of the object's mass and inertia.
    friction: (lo, hi) sliding friction of the object's collision geoms.
    """

    width_scale: tuple[float, float] | None = None
    mass_scale: tuple[float, float] | None = None
    friction: tuple[float, float] | None = None
    width_bins: int = 5

    def __post_init__(self) -> None:
        for name in ("width_scale", "mass_scale", "friction"):
            r = getattr(self, name)
            if r is not None and not (len(r) == 2 and 0 < r[0] <= r[1]):
                raise TaskCompilerError(f"randomization {name} = {r} is not a positive (lo, hi) range", fix="e.g. (0.8, 1.2)")


def load_models(bundle: Bundle, rnd: Randomization | None) -> tuple[list[mujoco.MjModel], list[float]]:
    if rnd is None or rnd.width_scale is None:
        return [load_model(bundle.path, bundle.manifest)[0]], [1.0]
    lo, hi = rnd.width_scale
    scales = list(np.linspace(lo, hi, max(1, rnd.width_bins))) if hi > lo else [lo]
    models = []
    for s in scales:
        spec = mujoco.MjSpec.from_file(str(bundle.scene_path))
        for mesh in spec.meshes:
            if mesh.name.startswith("object_"):
                mesh.scale = [mesh.scale[0] * s, mesh.scale[1] * s, mesh.scale[2]]
        body = spec.body("object")
        body.mass = body.mass * s * s
        body.fullinertia = [v * s**4 for v in body.fullinertia]  # mass x s^2 x length^2
        models.append(spec.compile())
    return models, [float(s) for s in scales]
