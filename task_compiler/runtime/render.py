"""Pictures of a bundle with MuJoCo's offscreen renderer: the pre-grasp (PNG) and the goal (MP4).

Offscreen GL: MUJOCO_GL=egl (libegl1) or MUJOCO_GL=osmesa (libosmesa6).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from task_compiler.bundle.reader import Bundle
from task_compiler.bundle.scene import PREGRASP_KEY
from task_compiler.constants import GL_BACKENDS
from task_compiler.errors import TaskCompilerError
from task_compiler.mjutil import qpos_adr


def _renderer(model, width: int, height: int):
    os.environ.setdefault("MUJOCO_GL", "egl")
    gl = os.environ["MUJOCO_GL"].lower()
    if gl not in GL_BACKENDS:
        raise TaskCompilerError(f"MUJOCO_GL={os.environ['MUJOCO_GL']!r} is not a backend MuJoCo knows", fix=f"set MUJOCO_GL to one of {', '.join(GL_BACKENDS)} (egl for a headless machine)")
    if not (0 < width <= 8192 and 0 < height <= 8192):
        raise TaskCompilerError(f"an image of {width} x {height} pixels", fix="give --width and --height between 1 and 8192")
    import mujoco

    # the offscreen framebuffer sized to the image (the scene's default is 640 x 480)
    model.vis.global_.offwidth = max(int(model.vis.global_.offwidth), width)
    model.vis.global_.offheight = max(int(model.vis.global_.offheight), height)

    try:
        return mujoco.Renderer(model, height=height, width=width)
    except Exception as e:  # GL context failures come as several types
        raise TaskCompilerError(
            f"offscreen rendering failed ({e})",
            fix="install EGL (apt-get install libegl1) or OSMesa (libosmesa6) and set MUJOCO_GL=egl or osmesa",
        ) from None


def _camera(model, name: str) -> int:
    try:
        return model.camera(name).id
    except KeyError:
        names = [model.camera(i).name for i in range(model.ncam)]
        raise TaskCompilerError(f"camera '{name}' not in the scene", fix=f"known: {', '.join(names)}") from None


def save_png(rgb: np.ndarray, path: Path) -> Path:
    try:
        from PIL import Image
    except ImportError:
        raise TaskCompilerError("writing PNG needs pillow", fix="pip install 'task-compiler[render]'") from None
    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(rgb).save(path)
    return path


def write_video(frames: list[np.ndarray], path: Path, fps: int = 25) -> Path:
    """MP4 (H.264 via imageio-ffmpeg) or, for a .gif path, an animated GIF."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.suffix.lower() == ".gif":
        from PIL import Image

        imgs = [Image.fromarray(f) for f in frames]
        imgs[0].save(path, save_all=True, append_images=imgs[1:], duration=int(1000 / fps), loop=0)
        return path
    try:
        import imageio.v2 as imageio
    except ImportError:
        raise TaskCompilerError("writing MP4 needs imageio and imageio-ffmpeg", fix="pip install 'task-compiler[render]' or give a .gif path") from None
    with imageio.get_writer(path, fps=fps, codec="libx264", quality=7, macro_block_size=8) as w:
        for f in frames:
            w.append_data(f)
    return path


def _model(bundle: Bundle):
    import mujoco

    model = mujoco.MjModel.from_xml_path(str(bundle.scene_path))
    return model, mujoco.MjData(model)


def render_pregrasp(bundle: Bundle, path: Path, camera: str = "front", width: int = 640, height: int = 480) -> Path:
    """PNG of the scene at the pre-grasp keyframe."""
    import mujoco

    model, data = _model(bundle)
    mujoco.mj_resetDataKeyframe(model, data, model.key(PREGRASP_KEY).id)
    mujoco.mj_forward(model, data)
    cam = _camera(model, camera)
    with _renderer(model, width, height) as r:
        r.update_scene(data, camera=cam)
        return save_png(r.render(), Path(path))


def render_goal(bundle: Bundle, path: Path, camera: str = "front", width: int = 640, height: int = 480) -> Path:
    """Video of the goal: the object following its reference, the hand held at the pre-grasp."""
    import mujoco

    model, data = _model(bundle)
    mujoco.mj_resetDataKeyframe(model, data, model.key(PREGRASP_KEY).id)
    cam = _camera(model, camera)
    frames = []
    pos, quat = bundle.arrays["object_pos"], bundle.arrays["object_quat"]
    obj = bundle.manifest["object"]
    if obj.get("kind") == "articulated":  # the object's own joints along the reference
        adrs = qpos_adr(model, obj["joints"])
        states = [dict(zip(adrs, row)) for row in bundle.arrays["object_joint_qpos"]]
    else:
        adr = model.joint(obj["joint"]).qposadr[0]
        states = [dict(zip(range(adr, adr + 7), np.concatenate([p, q]))) for p, q in zip(pos, quat)]
    with _renderer(model, width, height) as r:
        for state in states:
            for a, v in state.items():
                data.qpos[a] = v
            mujoco.mj_forward(model, data)
            r.update_scene(data, camera=cam)
            frames.append(r.render())
    return write_video(frames, Path(path), fps=round(1.0 / bundle.manifest["control"]["control_dt"]))
