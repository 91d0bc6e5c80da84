"""Unit quaternions (w, x, y, z), as MuJoCo stores them."""

from __future__ import annotations

import numpy as np


def angle(qa: np.ndarray, qb: np.ndarray) -> np.ndarray:
    """The rotation angle between orientations ``qa`` and ``qb`` [rad], row by row for (N, 4)
    arrays, either sign of each quaternion (q and -q are the same orientation)."""
    dots = np.abs(np.sum(np.asarray(qa, dtype=float) * np.asarray(qb, dtype=float), axis=-1)).clip(0.0, 1.0)
    return 2.0 * np.arccos(dots)


def rotation(q: np.ndarray):
    """A scipy ``Rotation`` from wxyz quaternion(s) ((4,) or (N, 4)); scipy orders them xyzw."""
    from scipy.spatial.transform import Rotation

    return Rotation.from_quat(np.asarray(q, dtype=float)[..., [1, 2, 3, 0]])


def wxyz(r) -> np.ndarray:
    """The wxyz quaternion(s) of a scipy ``Rotation``."""
    return r.as_quat()[..., [3, 0, 1, 2]]


def matrix_angle(ra: np.ndarray, rb: np.ndarray) -> float:
    """The rotation angle between two 3x3 rotation matrices [rad]."""
    c = (float(np.trace(np.asarray(ra).T @ np.asarray(rb))) - 1.0) / 2.0
    return float(np.arccos(np.clip(c, -1.0, 1.0)))
