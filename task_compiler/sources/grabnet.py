"""GrabNet grasp predictions as a Learned pre-grasp for any task's object.

GrabNet writes nothing to disk by default; this is the file format the compiler reads (save your
predictions with ``np.savez``):

| key | shape | content |
|---|---|---|
| global_orient | (B, 3) | MANO wrist rotation, axis-angle, in GrabNet's object frame |
| hand_pose | (B, 45) | MANO finger joints, full axis-angle (not PCA; ``use_pca=False``) |
| transl | (B, 3) | MANO translation [m], GrabNet's object frame |
| obj_centre | (3,) | the bounding-box centre ``(max + min) / 2`` GrabNet subtracted from the object mesh (object frame) [m] |
| obj_scale | () | the factor the centred mesh was scaled by (GrabNet rescales objects whose radius exceeds 0.3 m; else 1) |
| obj_rotation | (3, 3) | the rotation applied after centring and scaling |

So ``x_grabnet = obj_rotation @ ((x_object - obj_centre) * obj_scale)`` and back
``x_object = obj_rotation.T @ x_grabnet / obj_scale + obj_centre``.

A prediction is a grasp (in contact); a pre-grasp is near but clear: the hand is backed off
along its approach direction (wrist -> object centre) while the fingers open towards the flat
hand, in small joint steps, until every fingertip clears the object by ``clearance`` and no
keypoint is inside it. Then the pre-grasp IK solves it for the robot; with several predictions
each is solved and ranked by the pre-grasp score (fingertip gaps, clearance, IK residual), or
``--grasp-index`` picks one.
"""

from __future__ import annotations

import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from task_compiler.errors import DataNotFoundError, TaskFileError
from task_compiler.types import PREGRASP_CLEARANCE

KEYS = {"global_orient": (None, 3), "hand_pose": (None, 45), "transl": (None, 3), "obj_centre": (3,), "obj_scale": (), "obj_rotation": (3, 3)}
#: back-off search: up to OPEN_STEPS steps, each opening the fingers 1/OPEN_STEPS of the way
#: to flat and backing the hand off BACKOFF_STEP metres
OPEN_STEPS = 20
BACKOFF_STEP = 0.0025


@dataclass(frozen=True)
class Grasps:
    path: Path
    global_orient: np.ndarray
    hand_pose: np.ndarray
    transl: np.ndarray
    obj_centre: np.ndarray
    obj_scale: float
    obj_rotation: np.ndarray

    def __len__(self) -> int:
        return int(self.transl.shape[0])

    def to_object(self, x: np.ndarray) -> np.ndarray:
        return np.asarray(x) @ self.obj_rotation / self.obj_scale + self.obj_centre  # R.T @ x, row-wise


def read_grasps(path: str | Path) -> Grasps:
    path = Path(path)
    if not path.is_file():
        raise DataNotFoundError("GrabNet grasp file not found", where=path, fix="save GrabNet's outputs with np.savez (keys: see task_compiler/sources/grabnet.py)")
    try:
        with np.load(path, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
    except (zipfile.BadZipFile, ValueError, OSError, EOFError) as e:
        raise TaskFileError(f"not a readable .npz ({type(e).__name__})", where=path, fix="the file is truncated or corrupt: save the predictions again") from None
    for k, shape in KEYS.items():
        if k not in data:
            raise TaskFileError(f"GrabNet file lacks '{k}'", where=path, fix=f"save {', '.join(KEYS)} (the object-frame transform GrabNet used too)")
        a = data[k]
        if len(shape) != a.ndim or any(s is not None and s != d for s, d in zip(shape, a.shape)):
            raise TaskFileError(f"'{k}' has shape {a.shape}, expected {tuple('B' if s is None else s for s in shape)}", where=path, fix="hand_pose is full axis-angle (45), not PCA")
        if a.dtype.kind not in "fiu" or not np.all(np.isfinite(a.astype(float) if a.dtype.kind in "fiu" else 0.0)):
            raise TaskFileError(f"'{k}' holds {'non-numbers' if a.dtype.kind not in 'fiu' else 'a non-finite value'}", where=path, fix="save GrabNet's float outputs as they are")
    B = len(data["transl"])
    if len(data["global_orient"]) != B or len(data["hand_pose"]) != B or B == 0:
        raise TaskFileError(
            f"global_orient, hand_pose and transl disagree on the number of grasps ({len(data['global_orient'])}, {len(data['hand_pose'])}, {B})", where=path, fix="save one row per prediction"
        )
    R = np.asarray(data["obj_rotation"], dtype=float)
    if not np.allclose(R @ R.T, np.eye(3), atol=1e-5) or np.linalg.det(R) < 0:
        raise TaskFileError("obj_rotation is not a rotation matrix", where=path, fix="store the rotation GrabNet applied to the object")
    scale = float(data["obj_scale"])
    if not np.isfinite(scale) or scale <= 0:
        raise TaskFileError(f"obj_scale {scale} is not positive", where=path, fix="store GrabNet's rescale factor (1 when it did not rescale)")
    f = lambda k: np.asarray(data[k], dtype=float)  # noqa: E731
    return Grasps(path, f("global_orient"), f("hand_pose"), f("transl"), f("obj_centre"), scale, R)


@dataclass(frozen=True)
class Pregrasp:
    keypoints: np.ndarray  # (21, 3) MANO order, object frame [m]
    opened: float  # fraction of the way to the flat hand
    backoff: float  # [m] along the approach direction
    min_tip_clearance: float  # [m]


def pregrasps(grasps: Grasps, mano: str | Path, mesh, clearance: float = PREGRASP_CLEARANCE, index: int | None = None) -> list[tuple[int, Pregrasp]]:
    """The pre-grasp of each prediction (or the one ``index`` names), in the object frame."""
    from task_compiler.robots.spec import MANO_KEYPOINTS
    from task_compiler.sources.grab import hand_keypoints, tip_clearances

    if index is not None and not 0 <= index < len(grasps):
        raise TaskFileError(f"grasp index {index} does not exist ({len(grasps)} predictions)", where=grasps.path, fix=f"use --grasp-index 0..{len(grasps) - 1}")
    chosen = range(len(grasps)) if index is None else [index]
    tips = [MANO_KEYPOINTS.index(f"{f}_tip") for f in ("thumb", "index", "middle", "ring", "pinky")]
    centre = np.asarray(mesh.centroid)
    out = []
    for i in chosen:
        fr = np.linspace(0.0, 1.0, OPEN_STEPS + 1)
        k = len(fr)
        go = np.repeat(grasps.global_orient[i : i + 1], k, axis=0)
        hp = grasps.hand_pose[i][None] * (1.0 - fr[:, None])
        tr = np.repeat(grasps.transl[i : i + 1], k, axis=0)
        kps = np.stack([grasps.to_object(kp) for kp in hand_keypoints(mano, None, go, hp, tr, None)])
        approach = centre - kps[0, 0]
        approach /= np.linalg.norm(approach) + 1e-12
        found = None
        for s in range(k):
            kp = kps[s] - s * BACKOFF_STEP * approach
            d_tips = tip_clearances(kp[tips], mesh)
            d_all = tip_clearances(kp, mesh)
            if d_tips.min() > clearance and d_all.min() > 0:
                found = Pregrasp(kp, float(fr[s]), s * BACKOFF_STEP, float(d_tips.min()))
                break
        if found is None:  # fully open: keep backing off
            for extra in range(1, 41):
                kp = kps[-1] - (OPEN_STEPS + extra) * BACKOFF_STEP * approach
                if tip_clearances(kp[tips], mesh).min() > clearance and tip_clearances(kp, mesh).min() > 0:
                    found = Pregrasp(kp, 1.0, (OPEN_STEPS + extra) * BACKOFF_STEP, float(tip_clearances(kp[tips], mesh).min()))
                    break
        if found is not None:
            out.append((i, found))
    if not out:
        raise TaskFileError("no prediction clears the object even fully opened and backed off 15 cm", where=grasps.path, fix="is the grasp file for this object (check obj_centre / obj_rotation)?")
    return out


def with_grasps(spec, grasps: str | Path, mano_dir: str | Path | None = None, index: int | None = None):
    """``spec`` with its pre-grasp taken from GrabNet predictions (Learned) instead of its own."""
    import dataclasses
    import os

    from task_compiler.hashing import sha256_file
    from task_compiler.sources.grab import ENV_MANO_DIR, mano_model_file

    g = read_grasps(grasps)
    if index is not None and not 0 <= index < len(g):
        raise TaskFileError(f"grasp index {index} does not exist ({len(g)} predictions)", where=g.path, fix=f"use --grasp-index 0..{len(g) - 1}")
    mano = mano_model_file(mano_dir or os.environ.get(ENV_MANO_DIR) or "")
    from task_compiler.types import GrabNetConfig

    gn = GrabNetConfig(str(g.path.resolve()), sha256_file(g.path), str(mano), sha256_file(mano), index)
    return dataclasses.replace(spec, grabnet=gn)
