"""GRAB human-object mocap (120 fps) as a task source: object track, MANO hand keypoints, MoCap pre-grasp.

A sequence (``GRAB/grab/s<k>/<object>_<intent>[_N].npz``) holds 0-d object arrays (dicts of
arrays); they are read with the restricted unpickler (numpy arrays, strings, containers only).

Conventions (``../shared/docs/formats.md``):
- object: GRAB poses vertices as ``v @ R(aa) + t`` (row vectors), so object-to-world is
  ``R(aa).T``; reading it as ``R(aa)`` gets every orientation wrong (a test shows it);
- hand: MANO through ``smplx`` with ``flat_hand_mean=True``, the file's ``n_comps`` PCA
  components and the subject's ``rhand`` vtemp mesh as the template; 16 joints + the 5 fingertip
  vertices (thumb 744, index 320, middle 443, ring 554, pinky 671) -> 21 keypoints in our
  MANO order (wrist, then thumb, index, middle, ring, pinky: knuckle, middle, distal, tip).

The canonical task frame: the up axis is the world axis along which the object's lowest point
at frame 0 meets the table's top (GRAB's world is not assumed z-up); table top at z = 0; the
object's start at the origin of the table plane; a yaw about z that puts the wrist at the
pre-grasp straight on the robot's side (-y) of the object. Object and hand get the same transform.
"""

from __future__ import annotations

import contextlib
import io
import os
import pickle
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from task_compiler.constants import ENV_GRAB_ROOT, ENV_MANO_DIR  # noqa: F401 - named once there, read (and re-exported) here
from task_compiler.errors import DataNotFoundError, TaskFileError
from task_compiler.quat import rotation as quat_rotation
from task_compiler.quat import wxyz as quat_wxyz
from task_compiler.sources import Source
from task_compiler.sources.safe_pickle import UNREADABLE, load_npz
from task_compiler.types import PREGRASP_CLEARANCE

GRAB_LICENCE = "GRAB dataset licence: non-commercial scientific research only (grab.is.tue.mpg.de); MANO: non-commercial (mano.is.tue.mpg.de)"
#: MANO vertex ids of the fingertips (the tip selection smplx leaves commented out).
TIP_VERTICES = {"thumb": 744, "index": 320, "middle": 443, "ring": 554, "pinky": 671}
#: MANO joint ids per finger (knuckle, middle, distal) in MANO's own joint order.
FINGER_JOINTS = {"index": (1, 2, 3), "middle": (4, 5, 6), "pinky": (7, 8, 9), "ring": (10, 11, 12), "thumb": (13, 14, 15)}
REQUIRED_KEYS = ("obj_name", "framerate", "n_comps", "rhand", "object", "contact")


def _fail(what: str, path: Path, fix: str) -> TaskFileError:
    return TaskFileError(what, where=path, fix=fix)


@dataclass(frozen=True)
class GrabSequence:
    path: Path
    sbj_id: str
    obj_name: str
    intent: str
    framerate: float
    n_comps: int
    rhand: dict[str, Any]  # params {global_orient, hand_pose, transl, ...}, vtemp
    object: dict[str, Any]  # params {global_orient, transl}, object_mesh
    table: dict[str, Any] | None
    contact_object: np.ndarray  # (T, V_object) 0 = no contact

    @property
    def n_frames(self) -> int:
        return int(np.asarray(self.object["params"]["transl"]).shape[0])


def read_sequence(path: str | Path) -> GrabSequence:
    """A GRAB sequence file, without running any pickle code."""
    path = Path(path)
    if not path.is_file():
        raise DataNotFoundError("GRAB sequence not found", where=path, fix=f"pass the sequence under {ENV_GRAB_ROOT}/grab/s<k>/")
    try:
        data = load_npz(path)
    except UNREADABLE as e:
        raise _fail(f"not a readable GRAB .npz ({type(e).__name__})", path, "the file is truncated or corrupt: download or unpack it again") from None
    except pickle.UnpicklingError as e:
        raise _fail(f"refused by the restricted unpickler ({e})", path, "GRAB sequences hold only arrays, strings and dicts; this file is not one") from None
    missing = [k for k in REQUIRED_KEYS if k not in data]
    if missing:
        raise _fail(f"GRAB sequence lacks '{missing[0]}'", path, "is this a GRAB grab/s<k>/<object>_<intent>.npz?")
    for key, inner in (("rhand", "params"), ("object", "params"), ("contact", "object")):
        if not isinstance(data[key], dict) or inner not in data[key]:
            raise _fail(f"GRAB sequence '{key}' lacks '{inner}'", path, "is this a GRAB sequence (nested layout)?")
    for k in ("global_orient", "transl"):
        for part in ("rhand", "object"):
            if k not in data[part]["params"]:
                raise _fail(f"GRAB sequence {part}.params lacks '{k}'", path, "is this a GRAB sequence?")
    n = None
    for part in ("rhand", "object"):  # every pose track: numbers, finite, (T, k), one row per frame
        for k, v in data[part]["params"].items():
            a = np.asarray(v)
            if a.dtype.kind not in "fiu":
                raise _fail(f"{part}.params.{k} holds {a.dtype} values, not numbers", path, "is this a GRAB sequence?")
            if a.ndim != 2 or len(a) < 2:
                raise _fail(f"{part}.params.{k} has shape {a.shape}, expected (frames, values)", path, "is this a GRAB sequence?")
            width = {"global_orient": 3, "transl": 3}.get(k)
            if width is not None and a.shape[1] != width:
                raise _fail(f"{part}.params.{k} has shape {a.shape}, expected (frames, {width})", path, "the sequence is damaged: unpack it again")
            if not np.all(np.isfinite(a)):
                raise _fail(f"{part}.params.{k} holds a non-finite value at frame {int(np.argwhere(~np.isfinite(a))[0][0])}", path, "the sequence is damaged: unpack it again")
            if n is not None and len(a) != n:
                raise _fail(f"{part}.params.{k} has {len(a)} frames, other tracks {n}", path, "the sequence is damaged: unpack it again")
            n = len(a)
    try:
        rate = float(data["framerate"])
    except (TypeError, ValueError):
        rate = float("nan")
    if not (np.isfinite(rate) and rate > 0):
        raise _fail(f"framerate {data['framerate']!r} is not a positive number", path, "GRAB records at 120 fps")
    return GrabSequence(
        path=path,
        sbj_id=str(data.get("sbj_id", "")),
        obj_name=str(data["obj_name"]),
        intent=str(data.get("motion_intent", "")),
        framerate=float(data["framerate"]),
        n_comps=int(data["n_comps"]),
        rhand=data["rhand"],
        object=data["object"],
        table=data.get("table") if isinstance(data.get("table"), dict) else None,
        contact_object=np.asarray(data["contact"]["object"]),
    )


def grab_path(root: Path, rel: str) -> Path:
    """A path stored in a sequence (relative to GRAB/), under the user's GRAB root."""
    rel = str(rel).replace("\\", "/")
    cands = [root / rel, root / rel.split("GRAB/", 1)[-1]]
    if "tools/subject_meshes/" in rel:  # some unpacked copies drop the subject_meshes level
        cands.append(root / rel.split("GRAB/", 1)[-1].replace("tools/subject_meshes/", "tools/"))
    for c in cands:
        if c.is_file():
            return c
    raise DataNotFoundError(f"GRAB file '{rel}' not found", where=root, fix=f"unpack GRAB's tools/ zips into {root} ({ENV_GRAB_ROOT})")


# ---------------------------------------------------------------- poses


def object_poses(seq: GrabSequence, convention: str = "grab") -> tuple[np.ndarray, np.ndarray]:
    """(T, 3) positions and (T, 4) wxyz object-to-world rotations. convention "grab": R(aa).T
    (GRAB's row-vector convention, correct); "column": R(aa) (the trap, for tests)."""
    from scipy.spatial.transform import Rotation

    aa = np.asarray(seq.object["params"]["global_orient"], dtype=float)
    rot = Rotation.from_rotvec(aa)
    if convention == "grab":
        rot = rot.inv()
    elif convention != "column":
        raise ValueError(convention)
    q = quat_wxyz(rot)
    return np.asarray(seq.object["params"]["transl"], dtype=float), q


def mano_model_file(mano_dir: str | Path) -> Path:
    d = Path(mano_dir)
    if d.is_file() and d.name == "MANO_RIGHT.pkl":
        return d
    for c in (d / "MANO_RIGHT.pkl", d / "mano" / "MANO_RIGHT.pkl", d / "models" / "MANO_RIGHT.pkl"):
        if c.is_file():
            return c
    raise DataNotFoundError(
        "no MANO_RIGHT.pkl in the MANO folder",
        where=d,
        fix=f"download MANO (mano.is.tue.mpg.de, your own licence) and set {ENV_MANO_DIR} to the folder holding mano/MANO_RIGHT.pkl",
    )


def mano_data(model_file: Path) -> dict:
    """MANO_RIGHT.pkl read with the restricted unpickler (numpy; chumpy arrays and scipy sparse
    matrices taken as their numbers): smplx is handed the data, never the file to unpickle."""
    from task_compiler.sources.safe_pickle import load_mano

    try:
        data = load_mano(Path(model_file).read_bytes())
    except pickle.UnpicklingError as e:
        raise _fail(f"refused by the restricted unpickler ({e})", Path(model_file), "MANO's model holds arrays (numpy, chumpy, scipy.sparse); this file is not one: download it again") from None
    except (EOFError, ValueError, OSError) as e:
        raise _fail(f"not a readable MANO pickle ({type(e).__name__})", Path(model_file), "download MANO_RIGHT.pkl again") from None
    missing = [k for k in ("v_template", "shapedirs", "posedirs", "J_regressor", "weights", "kintree_table", "f", "hands_components", "hands_mean") if k not in data]
    if missing:
        raise _fail(f"lacks {missing[0]!r}: not MANO's model", Path(model_file), "point MANO_DIR at the folder holding mano/MANO_RIGHT.pkl")
    return data


def hand_keypoints(mano_dir: str | Path, vtemp: np.ndarray | None, global_orient: np.ndarray, hand_pose: np.ndarray, transl: np.ndarray, n_comps: int | None) -> np.ndarray:
    """(T, 21, 3) keypoints in MANO_KEYPOINTS order, through smplx's MANO (flat_hand_mean=True).
    n_comps: PCA components of hand_pose, or None for full axis-angle (45)."""
    import smplx
    import torch

    from task_compiler.robots.spec import MANO_KEYPOINTS

    model_file = mano_model_file(mano_dir)
    T = len(transl)
    kw = dict(is_rhand=True, flat_hand_mean=True, batch_size=T, use_pca=n_comps is not None, num_pca_comps=n_comps or 45)
    if vtemp is not None:
        kw["v_template"] = torch.as_tensor(np.asarray(vtemp), dtype=torch.float32)
    from smplx.utils import Struct

    with contextlib.redirect_stdout(io.StringIO()):  # smplx prints a notice about MANO's 10 shape coefficients
        layer = smplx.MANO(model_path=str(model_file), data_struct=Struct(**mano_data(model_file)), **kw)
    f = lambda a: torch.as_tensor(np.asarray(a, dtype=np.float32))  # noqa: E731
    with torch.no_grad():
        out = layer(global_orient=f(global_orient), hand_pose=f(hand_pose), transl=f(transl), return_verts=True)
    joints, verts = out.joints.numpy().astype(float), out.vertices.numpy().astype(float)
    kp = np.zeros((T, len(MANO_KEYPOINTS), 3))
    for i, name in enumerate(MANO_KEYPOINTS):
        if name == "wrist":
            kp[:, i] = joints[:, 0]
            continue
        finger, part = name.split("_")
        kp[:, i] = verts[:, TIP_VERTICES[finger]] if part == "tip" else joints[:, FINGER_JOINTS[finger][("knuckle", "middle", "distal").index(part)]]
    return kp


def posed(vertices: np.ndarray, pos: np.ndarray, quat: np.ndarray) -> np.ndarray:

    return quat_rotation(quat).apply(vertices) + pos


@dataclass(frozen=True)
class Frame:
    """World -> task frame: x_task = R @ x_world + t."""

    R: np.ndarray
    t: np.ndarray
    up: str

    def points(self, x: np.ndarray) -> np.ndarray:
        return np.asarray(x) @ self.R.T + self.t

    def quats(self, q: np.ndarray) -> np.ndarray:
        from scipy.spatial.transform import Rotation

        r = Rotation.from_matrix(self.R) * quat_rotation(q)
        return quat_wxyz(r)


_AXES = {"x": 0, "y": 1, "z": 2}


def _up_basis(axis: int, sign: float) -> np.ndarray:
    """A rotation taking world axis ``sign * e_axis`` to +z (right-handed)."""
    up = np.zeros(3)
    up[axis] = sign
    ref = np.array([1.0, 0.0, 0.0]) if axis != 0 else np.array([0.0, 1.0, 0.0])
    x = ref - up * (ref @ up)
    x /= np.linalg.norm(x)
    y = np.cross(up, x)
    return np.stack([x, y, up])


def canonical_frame(obj_v0: np.ndarray, obj_start: np.ndarray, table_v0: np.ndarray | None, wrist_pre: np.ndarray, up: str = "auto", where: Path | None = None) -> Frame:
    """obj_v0: object vertices at frame 0 (world); obj_start: the object frame's origin at the
    start (world); table_v0: table vertices (world) or None; wrist_pre: the wrist at the pre-grasp."""
    if up == "auto":
        if table_v0 is None:
            raise TaskFileError("the sequence has no table to find the up axis from", where=where, fix="pass up='z' or 'y' (the world's vertical axis)")
        best = None
        for name, ax in _AXES.items():
            for sign in (1.0, -1.0):
                # along the true up axis the object's lowest point sits on the table's top
                gap = abs((obj_v0[:, ax] * sign).min() - (table_v0[:, ax] * sign).max())
                if best is None or gap < best[0]:
                    best = (gap, ax, sign, name)
        _, ax, sign, name = best
        up = ("+" if sign > 0 else "-") + name
    sign = -1.0 if up.startswith("-") else 1.0
    ax = _AXES[up.lstrip("+-")]
    B = _up_basis(ax, sign)
    ov = obj_v0 @ B.T
    top = (table_v0 @ B.T)[:, 2].max() if table_v0 is not None else ov[:, 2].min()
    start = B @ obj_start
    w = wrist_pre @ B.T - start
    yaw = -np.pi / 2 - np.arctan2(w[1], w[0])  # wrist to azimuth -90 degrees
    c, s = np.cos(yaw), np.sin(yaw)
    Rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    R = Rz @ B
    origin = Rz @ np.array([start[0], start[1], top])
    return Frame(R, -origin, up)


def tip_clearances(tips: np.ndarray, mesh) -> np.ndarray:
    """Distance of each point to the (posed) object surface [m]; negative inside a watertight mesh."""
    import trimesh

    _, dist, _ = trimesh.proximity.closest_point(mesh, tips)
    if mesh.is_watertight:
        inside = mesh.contains(tips)
        dist = np.where(inside, -dist, dist)
    return dist


# ---------------------------------------------------------------- a sequence -> a task


def find_sequence(root: Path, name: str) -> Path:
    hits = sorted((root / "grab").glob(f"s*/{name}.npz"))
    if not hits:
        raise DataNotFoundError(f"no GRAB sequence {name}.npz under grab/s*/", where=root, fix=f"check {ENV_GRAB_ROOT} (it holds grab/ and tools/) or pass --grab-sequence")
    return hits[0]


def grab_root(explicit: str | Path | None = None) -> Path:
    for c in (explicit, os.environ.get(ENV_GRAB_ROOT)):
        if c and Path(c).is_dir():
            return Path(c)
    raise DataNotFoundError("no GRAB root", where=explicit or f"${ENV_GRAB_ROOT}", fix=f"download GRAB (your own licence) and pass --grab-root or set {ENV_GRAB_ROOT}")


def task_spec(task_id: str, root: str | Path | None = None, mano_dir: str | Path | None = None, sequence: str | Path | None = None, max_seconds: float | None = None, up: str = "auto"):
    """A TaskSpec for a GRAB sequence (by catalog id, or the sequence file)."""
    from task_compiler import catalog
    from task_compiler.hashing import sha256_file, sha256_json
    from task_compiler.types import ControlSettings, ObjectSpec, RewardParams, TaskId, TaskSpec

    tid = TaskId.parse(task_id)
    root = grab_root(root)
    mano = mano_model_file(mano_dir or os.environ.get(ENV_MANO_DIR) or root / "models")
    if sequence is None:
        entry = catalog.CATALOG.get(str(tid))
        if entry is None or entry.grab_sequence is None:
            raise TaskFileError(f"'{tid}' is not a GRAB task of the catalog", fix="pass the sequence file (--grab-sequence)")
        sequence = find_sequence(root, entry.grab_sequence)
    seq_path = Path(sequence).resolve()
    seq = read_sequence(seq_path)
    mesh = grab_path(root, seq.object["object_mesh"]) if "object_mesh" in seq.object else grab_path(root, f"tools/object_meshes/contact_meshes/{seq.obj_name}.ply")
    vtemp = grab_path(root, seq.rhand["vtemp"]) if "vtemp" in seq.rhand else None
    files = {"sequence": sha256_file(seq_path), "mano": sha256_file(mano), "mesh": sha256_file(mesh), "vtemp": sha256_file(vtemp) if vtemp else None}
    if seq.table and "table_mesh" in seq.table:
        tm = grab_path(root, seq.table["table_mesh"])
        files["table"] = sha256_file(tm)
    else:
        tm = None
    return TaskSpec(
        path=seq_path,
        sha256=sha256_json(files),
        task_id=tid,
        description=f"GRAB {seq.sbj_id}/{seq_path.stem} ({seq.obj_name}, {seq.n_frames} frames at {seq.framerate:g} fps)",
        robot="adroit",
        licence=GRAB_LICENCE,
        source="grab",
        control=ControlSettings(),
        reward=RewardParams(),
        object=ObjectSpec(name=seq.obj_name, shape="mesh", params={"file": str(mesh)}, mass_from="mesh"),
        config=GrabConfig(str(seq_path), str(mano), str(vtemp) if vtemp else None, str(mesh), str(tm) if tm else None, max_seconds, up),
        pregrasp={"keypoints": "mocap"},
    )


def load(spec, convention: str = "grab"):
    """The Demonstration of a GRAB sequence (see the module doc for the frame and the pre-grasp)."""
    import trimesh

    from task_compiler.robots.spec import MANO_KEYPOINTS
    from task_compiler.types import Demonstration, ObjectTrajectory, SourceFile

    cfg = spec.config
    path = Path(cfg.sequence)
    seq = read_sequence(path)
    where = path
    pos_w, quat_w = object_poses(seq, convention)
    mesh = trimesh.load(cfg.mesh, force="mesh", process=False)
    contact = np.asarray(seq.contact_object)
    if contact.ndim != 2 or len(contact) != len(pos_w):
        raise _fail(f"contact.object has shape {contact.shape}, expected ({len(pos_w)}, n_object_vertices)", where, "the sequence is inconsistent: unpack it again")
    touching = np.nonzero((contact > 0).any(axis=1))[0]
    if len(touching) == 0:
        raise _fail("the hand never touches the object (contact labels all 0)", where, "choose a sequence with a grasp (GRAB's contact labels find the pre-grasp)")
    vtemp = np.asarray(trimesh.load(cfg.vtemp, force="mesh", process=False).vertices) if cfg.vtemp else None
    rp = seq.rhand["params"]
    n_comps = seq.n_comps
    hand_pose = np.asarray(rp["hand_pose"], dtype=float)
    if hand_pose.shape[1] != n_comps:
        raise _fail(f"rhand hand_pose has {hand_pose.shape[1]} columns, n_comps = {n_comps}", where, "the sequence is inconsistent: unpack it again")
    kp_w = hand_keypoints(cfg.mano, vtemp, rp["global_orient"], hand_pose, rp["transl"], n_comps)
    tips_idx = [MANO_KEYPOINTS.index(f"{f}_tip") for f in TIP_VERTICES]
    # the MoCap pre-grasp: the last frame before contact begins with every fingertip clear
    c0 = int(touching[0])
    pre = None
    for f in range(c0 - 1, -1, -1):
        m = mesh.copy().apply_transform(_matrix(pos_w[f], quat_w[f]))
        if tip_clearances(kp_w[f, tips_idx], m).min() > PREGRASP_CLEARANCE:
            pre = f
            break
    if pre is None:
        raise _fail(f"no frame before contact (frame {c0}) has every fingertip clear of the object", where, "the sequence starts in contact: choose another")
    # task frame
    obj_v0 = posed(np.asarray(mesh.vertices), pos_w[0], quat_w[0])
    table_v0 = None
    if cfg.table and seq.table is not None:
        tmesh = trimesh.load(cfg.table, force="mesh", process=False)
        tp = seq.table["params"]
        from scipy.spatial.transform import Rotation

        tr = Rotation.from_rotvec(np.asarray(tp["global_orient"], dtype=float)[0]).inv()  # GRAB's convention, as the object
        table_v0 = tr.apply(np.asarray(tmesh.vertices)) + np.asarray(tp["transl"], dtype=float)[0]
    frame = canonical_frame(obj_v0, pos_w[pre], table_v0, kp_w[pre, 0], cfg.up, where)
    # window: pre-grasp -> the object's last motion
    dt_src = 1.0 / seq.framerate
    from task_compiler.sources.animator import motion_end

    end = motion_end(pos_w, quat_w, dt_src, c0, pre, cfg.max_seconds)
    idx = np.arange(pre, end + 1)
    t_src = (idx - pre) * dt_src
    from scipy.interpolate import CubicSpline

    from task_compiler.sources.animator import resample_track

    dt = spec.control.control_dt
    t, pos, quat = resample_track(t_src, frame.points(pos_w[idx]), frame.quats(quat_w[idx]), dt)
    kp_src = frame.points(kp_w[idx])
    kp = CubicSpline(t_src, kp_src.reshape(len(kp_src), -1), axis=0)(t).reshape(len(t), -1, 3)
    # fingertip contact targets (GRAFF*): per frame and MANO finger, the contact-labelled object
    # vertex nearest the human fingertip (the nearest object vertex when that frame has none)
    sel = np.clip(np.round(pre + t / dt_src).astype(int), 0, len(pos_w) - 1)
    targets = np.zeros((len(t), len(TIP_VERTICES), 3))
    verts = np.asarray(mesh.vertices)
    for i, f in enumerate(sel):
        vw = frame.points(posed(verts, pos_w[f], quat_w[f]))
        lab = np.nonzero(contact[f] > 0)[0]
        cand = vw[lab] if len(lab) else vw
        for j, ti in enumerate(tips_idx):
            targets[i, j] = cand[np.argmin(np.linalg.norm(cand - kp[i, ti], axis=1))]
    start_frame = (pos[0], quat[0])
    from scipy.spatial.transform import Rotation

    inv = quat_rotation(start_frame[1]).inv()
    tips_obj = {f: tuple(map(float, inv.apply(kp[0, ti] - start_frame[0]))) for f, ti in zip(TIP_VERTICES, tips_idx)}
    notes = (
        f"GRAB {seq.sbj_id}/{path.stem}: {seq.n_frames} frames at {seq.framerate:g} fps; object pose as R(aa).T (GRAB's row-vector convention)",
        f"MoCap pre-grasp at frame {pre} (contact begins at frame {c0}); window to frame {end} ({len(t)} frames at {dt:g} s)",
        f"task frame: up axis {frame.up}, table top at z = 0, object start at the origin, wrist at the pre-grasp on -y",
    )
    return Demonstration(
        task_id=str(spec.task_id),
        trajectory=ObjectTrajectory(time=t, position=pos, quaternion=quat),
        robot="mano",
        pregrasp_joints=None,
        sources=(SourceFile(path=path.name, sha256=spec.sha256, licence=GRAB_LICENCE, role=f"GRAB sequence (subject {seq.sbj_id}), MANO hand, object mesh"),),
        source_kind="grab",
        notes=notes,
        pregrasp_fingertips=tips_obj,
        human_keypoints=kp,
        contact_targets=targets,
    )


def _matrix(pos: np.ndarray, quat: np.ndarray) -> np.ndarray:

    T = np.eye(4)
    T[:3, :3] = quat_rotation(quat).as_matrix()
    T[:3, 3] = pos
    return T


@dataclass(frozen=True)
class GrabConfig:
    """A GRAB sequence as a source: its files (sequence, MANO model, the subject's template mesh,
    the object and table meshes), the longest window taken [s] and the up-axis convention."""

    sequence: str
    mano: str
    vtemp: str | None
    mesh: str
    table: str | None
    max_seconds: float | None
    up: str


def _key_config(spec, obj) -> dict:
    return {"data": spec.sha256, "max_seconds": spec.config.max_seconds, "up": spec.config.up}


SOURCE = Source("grab", 1, ("numpy", "scipy", "trimesh", "smplx", "torch"), load, _key_config, pregrasp_kind="MoCap")
