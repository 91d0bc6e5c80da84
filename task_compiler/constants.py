"""Names the command line, the runtime and the tests share (no imports: safe to read first)."""

from __future__ import annotations

#: The offscreen OpenGL backends MuJoCo accepts in MUJOCO_GL (egl for a headless machine).
GL_BACKENDS = ("egl", "osmesa", "glfw")
