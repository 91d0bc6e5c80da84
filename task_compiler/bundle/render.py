"""Offscreen pictures of a bundle (MuJoCo renderer; needs MUJOCO_GL=egl or osmesa without a display)."""

from __future__ import annotations

import os
from pathlib import Path

import mujoco
import numpy as np

from task_compiler.bundle.reader import Bundle
from task_compiler.bundle.scene import PREGRASP_KEY
from task_compiler.errors import TaskCompilerError


def _save_png(rgb: np.ndarray, path: Path) -> None:
    try:
        from PIL import Image
    except ImportError:
        raise TaskCompilerError("writing PNG needs pillow", fix="pip install 'task-compiler[render]'") from None
    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(rgb).save(path)


def render_pregrasp(bundle: Bundle, path: Path, camera: str = "front", width: int = 640, height: int = 480) -> Path:
    """PNG of the scene at the pre-grasp keyframe, seen from a scene camera."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    model = mujoco.MjModel.from_xml_path(str(bundle.scene_path))
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key(PREGRASP_KEY).id)
    mujoco.mj_forward(model, data)
    try:
        cam = model.camera(camera).id
    except KeyError:
        names = [model.camera(i).name for i in range(model.ncam)]
        raise TaskCompilerError(f"camera '{camera}' not in the scene", fix=f"known: {', '.join(names)}") from None
    try:
        with mujoco.Renderer(model, height=height, width=width) as r:
            r.update_scene(data, camera=cam)
            rgb = r.render()
    except Exception as e:  # GL context failures come as several types
        raise TaskCompilerError(
            f"offscreen rendering failed ({e})",
            fix="install EGL (apt-get install libegl1) or OSMesa (libosmesa6) and set MUJOCO_GL=egl or osmesa",
        ) from None
    _save_png(rgb, path)
    return path
