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


@dataclass(frozen=True)
class TaskDraws:
    """A task's own per-reset draws, as its manifest's ``episode.randomization`` states them.

    ``tcdm_sim2real`` (TCDM's dmanus_sim2real, ``Sim2RealMimicTask``): the contact geom's sliding,
    torsional and rolling friction, then its half-width along x (geom_size[0]), each uniform, in
    that order from the task's RandomState (TCDM's order, so one seed gives TCDM's boxes), and the
    geom's contact priority. Like TCDM, the geom's bounding radius is left as compiled.
    """

    geom: int
    friction: tuple[tuple[float, float], ...]
    half_width: tuple[float, float]
    priority: int

    def draw(self, model: mujoco.MjModel, rs: np.random.RandomState) -> dict:
        f = [rs.uniform(lo, hi) for lo, hi in self.friction]
        w = rs.uniform(*self.half_width)
        sample = {"friction": [float(x) for x in f], "half_width": float(w)}
        self.apply(model, sample)
        return sample

    def fixed(self, half_width: float, sliding: float) -> dict:
        """One box of the range, held at every reset: its half-width [m] and sliding friction, the
        torsional and rolling friction at their ranges' middles (``draw``'s sample layout); a value
        outside the drawn range is refused."""
        from task_compiler.errors import TaskCompilerError

        for name, v, (lo, hi) in (("half-width", half_width, self.half_width), ("sliding friction", sliding, self.friction[0])):
            if not lo <= v <= hi:
                raise TaskCompilerError(f"box {name} {v:g} is outside the task's range {lo:g}..{hi:g}", fix="give a box within the range the task trains on")
        return {"friction": [float(sliding), *(float((lo + hi) / 2) for lo, hi in self.friction[1:])], "half_width": float(half_width)}

    def apply(self, model: mujoco.MjModel, sample: dict, geom: int | None = None) -> None:
        """A drawn box (``draw``'s sample) written into ``model`` (``geom``: its id there, where
        that model is another, e.g. playback's composed scene)."""
        g = self.geom if geom is None else geom
        model.geom_priority[g] = self.priority
        model.geom_size[g, 0] = sample["half_width"]
        model.geom_friction[g] = sample["friction"]


TASK_DRAW_KINDS = ("tcdm_sim2real",)


def task_draws(model: mujoco.MjModel, manifest: dict, where=None) -> TaskDraws | None:
    """The manifest's per-reset draws (None where the task has none), or a one-line error."""
    r = (manifest.get("episode") or {}).get("randomization")
    if r is None:
        return None
    from task_compiler.errors import BundleError

    if not isinstance(r, dict) or r.get("kind") not in TASK_DRAW_KINDS:
        raise BundleError(f"episode.randomization kind {r.get('kind') if isinstance(r, dict) else r!r} unknown", where=where, fix=f"known: {', '.join(TASK_DRAW_KINDS)}; recompile the task")
    try:
        gid = model.geom(r["geom"]).id
        friction = tuple((float(lo), float(hi)) for lo, hi in r["friction"])
        half = (float(r["half_width"][0]), float(r["half_width"][1]))
        prio = int(r["priority"])
    except (KeyError, TypeError, ValueError, IndexError) as e:
        raise BundleError(f"episode.randomization is malformed ({type(e).__name__}: {e})", where=where, fix="recompile the task") from None
    if len(friction) != 3 or any(not 0 <= lo <= hi for lo, hi in friction) or not 0 < half[0] <= half[1]:
        raise BundleError("episode.randomization ranges are not (lo, hi) with 0 <= lo <= hi", where=where, fix="recompile the task")
    return TaskDraws(gid, friction, half, prio)
