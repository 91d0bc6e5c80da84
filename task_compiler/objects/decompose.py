"""Convex decomposition with coacd, with a progress bar while it runs."""

from __future__ import annotations

import threading

import numpy as np
import trimesh

from task_compiler.errors import MeshError
from task_compiler.progress import spinner


def decompose(mesh: trimesh.Trimesh, threshold: float, max_hulls: int = 32, seed: int = 0, label: str = "object") -> list[trimesh.Trimesh]:
    """Split a watertight mesh into convex hulls (coacd). Deterministic for a seed.

    threshold: coacd concavity threshold (lower = more, tighter hulls).
    """
    import coacd

    coacd.set_log_level("error")
    result: dict = {}

    def work() -> None:
        try:
            result["parts"] = coacd.run_coacd(
                coacd.Mesh(np.asarray(mesh.vertices, dtype=float), np.asarray(mesh.faces, dtype=int)),
                threshold=float(threshold),
                max_convex_hull=int(max_hulls),
                seed=int(seed),
            )
        except Exception as e:  # coacd raises RuntimeError subclasses from C++
            result["error"] = e

    th = threading.Thread(target=work, daemon=True)
    with spinner(f"decomposing {label} (coacd, threshold {threshold})") as tick:
        th.start()
        while th.is_alive():
            th.join(0.2)
            tick()
    if "error" in result:
        raise MeshError(f"coacd failed on {label}: {result['error']}", fix="raise the threshold or repair the mesh")
    hulls = []
    for verts, faces in result["parts"]:
        hull = trimesh.Trimesh(np.asarray(verts), np.asarray(faces), process=True).convex_hull
        if hull.volume > 1e-12:
            hulls.append(hull)
    if not hulls:
        raise MeshError(f"coacd returned no convex part for {label}", fix="check the mesh is a closed solid in metres")
    return hulls
