"""SYNTHETIC stand-ins for the licence-gated GRAB and MANO files, in their exact formats.

Nothing here is, or is derived from, the real MANO model or GRAB data: the "MANO" model is a
made-up 16-joint hand skeleton (plausible human proportions, flat hand, fingers along +x,
palm facing -z, thumb towards +y) skinned rigidly to 778 vertices, with the fingertip vertex
ids MANO uses (744, 320, 443, 554, 671); the GRAB sequence is built from an object trajectory
we give it (e.g. a TCDM task's), written with GRAB's object convention (R(aa).T), and a hand
that hovers over the object, then moves with it.
"""

from __future__ import annotations

import pickle
from pathlib import Path

import numpy as np

# rest positions [m]: 0 wrist; 1-3 index; 4-6 middle; 7-9 pinky; 10-12 ring; 13-15 thumb (MANO order)
JOINTS = np.array([
    [0.0, 0.0, 0.0],
    [0.085, 0.022, 0.0], [0.122, 0.025, 0.0], [0.145, 0.026, 0.0],
    [0.088, 0.002, 0.0], [0.130, 0.002, 0.0], [0.156, 0.002, 0.0],
    [0.075, -0.035, 0.0], [0.103, -0.040, 0.0], [0.120, -0.043, 0.0],
    [0.083, -0.017, 0.0], [0.120, -0.019, 0.0], [0.145, -0.020, 0.0],
    [0.025, 0.025, -0.005], [0.050, 0.050, -0.008], [0.070, 0.068, -0.010],
])  # fmt: skip
PARENTS = [-1, 0, 1, 2, 0, 4, 5, 0, 7, 8, 0, 10, 11, 0, 13, 14]
TIP_POS = {15: (744, [0.090, 0.082, -0.011]), 3: (320, [0.165, 0.027, 0.0]), 6: (443, [0.178, 0.002, 0.0]), 12: (554, [0.166, -0.021, 0.0]), 9: (671, [0.137, -0.046, 0.0])}
N_VERTS = 778


def synthetic_mano(folder: Path, seed: int = 0) -> Path:
    """Write SYNTHETIC ``folder/mano/MANO_RIGHT.pkl`` (plain numpy, smplx's MANO keys); returns ``folder``."""
    rng = np.random.default_rng(seed)
    v = np.zeros((N_VERTS, 3))
    owner = np.zeros(N_VERTS, dtype=int)
    v[:16], owner[:16] = JOINTS, np.arange(16)  # one vertex on each joint: the joint regressor's
    special = {idx: (j, pos) for j, (idx, pos) in TIP_POS.items()}
    bones = [(j, c) for c in range(1, 16) for j in [PARENTS[c]]] + [(j, None) for j in TIP_POS]
    k = 16
    while k < N_VERTS:
        if k in special:
            j, pos = special[k]
            v[k], owner[k] = pos, j
            k += 1
            continue
        j, c = bones[k % len(bones)]
        end = JOINTS[c] if c is not None else np.array(TIP_POS[j][1])
        a = rng.uniform(0.1, 0.9)
        radial = rng.normal(size=3)
        radial[0] = 0
        radial = 0.008 * radial / (np.linalg.norm(radial) + 1e-9)
        v[k] = JOINTS[j] + a * (end - JOINTS[j]) + radial
        owner[k] = j  # a bone's vertices turn with the joint at its start
        k += 1
    weights = np.zeros((N_VERTS, 16))
    weights[np.arange(N_VERTS), owner] = 1.0
    jreg = np.zeros((16, N_VERTS))
    jreg[np.arange(16), np.arange(16)] = 1.0
    q, _ = np.linalg.qr(rng.normal(size=(45, 45)))
    faces = np.stack([np.arange(N_VERTS) % N_VERTS, (np.arange(N_VERTS) + 1) % N_VERTS, (np.arange(N_VERTS) + 2) % N_VERTS], axis=1)
    faces = np.concatenate([faces, faces[: 1538 - N_VERTS, ::-1]])
    model = {
        "v_template": v,
        "shapedirs": np.zeros((N_VERTS, 3, 10)),
        "posedirs": np.zeros((N_VERTS, 3, 135)),
        "J_regressor": jreg,
        "weights": weights,
        "kintree_table": np.array([[4294967295] + PARENTS[1:], list(range(16))], dtype=np.int64),
        "f": faces.astype(np.int64),
        "hands_components": q,
        "hands_mean": np.full(45, 0.1),
    }
    (folder / "mano").mkdir(parents=True, exist_ok=True)
    (folder / "mano" / "MANO_RIGHT.pkl").write_bytes(pickle.dumps(model, protocol=2))
    (folder / "SYNTHETIC_README.txt").write_text("SYNTHETIC MANO-format model made by tests/grab_fixtures.py. Not MANO.\n")
    return folder


def _ply(path: Path, vertices: np.ndarray, faces: np.ndarray) -> Path:
    import trimesh

    path.parent.mkdir(parents=True, exist_ok=True)
    trimesh.Trimesh(vertices, faces, process=False).export(path)
    return path


def _world(R: np.ndarray, t: np.ndarray, x: np.ndarray) -> np.ndarray:
    return x @ R.T + t


def synthetic_grab(
    root: Path,
    mano_dir: Path,
    obj_name: str,
    obj_mesh,  # trimesh.Trimesh in the object frame
    obj_pos: np.ndarray,  # (N, 3) task frame, at fps_in
    obj_quat: np.ndarray,  # (N, 4) wxyz
    fps_in: float = 25.0,
    sequence: str = "synthetic_pass_1",
    convention: str = "grab",
    lead_frames: int = 24,
    hover: float = 0.05,
    contact: bool = True,
) -> Path:
    """A SYNTHETIC GRAB tree (grab/s1/<sequence>.npz + tools/ meshes) for an object trajectory.

    The trajectory is given in a task frame (table top z = 0); the file's world is that frame
    turned 30 degrees about z, shifted by (0.3, -0.2) and lifted by 0.8 m (a table 0.8 m high),
    so reading it back exercises the whole canonical-frame step. ``lead_frames`` frames of rest
    come first, the last of them the trajectory's first frame; contact begins right after it,
    so frame ``lead_frames - 1`` is the pre-grasp and the trajectory's t = 0.
    convention "column" writes R(aa) instead of GRAB's R(aa).T (a wrong file, for tests)."""
    import torch  # noqa: F401  (smplx needs it; fail early here)
    from scipy.interpolate import CubicSpline
    from scipy.spatial.transform import Rotation, RotationSpline

    yaw = np.radians(30.0)
    Rw = Rotation.from_euler("z", yaw).as_matrix()
    tw = np.array([0.3, -0.2, 0.8])
    n_in = len(obj_pos)
    t_in = np.arange(n_in) / fps_in
    t_out = np.arange(int(t_in[-1] * 120) + 1) / 120.0
    pos = CubicSpline(t_in, obj_pos, axis=0)(t_out)
    rot = RotationSpline(t_in, Rotation.from_quat(np.asarray(obj_quat)[:, [1, 2, 3, 0]]))(t_out)  # a smooth 120 fps motion through the samples
    pos = np.concatenate([np.repeat(pos[:1], lead_frames - 1, axis=0), pos])
    rot = Rotation.concatenate([rot[[0] * (lead_frames - 1)], rot])
    T = len(pos)
    world_rot = Rotation.from_matrix(Rw) * rot
    world_pos = _world(Rw, tw, pos)
    aa = world_rot.as_rotvec()
    if convention == "grab":
        aa = world_rot.inv().as_rotvec()  # v_world = v @ R(aa) + t  =>  R(aa) = R_obj^T
    # the hand: flat, palm down, fingers towards +y of the task frame, wrist on -y of the object,
    # hovering ``hover`` above the object's top; after contact it moves rigidly with the object
    top = pos[0, 2] + (rot[0].apply(obj_mesh.vertices)[:, 2].max())
    wrist0 = np.array([pos[0, 0], pos[0, 1] - 0.11, top + hover])
    hand_rot0 = Rotation.from_euler("z", 90, degrees=True)  # MANO +x (fingers) -> task +y
    g_orient, transl = [], []
    for f in range(T):
        motion = rot[f] * rot[0].inv()
        w = motion.apply(wrist0 - pos[0]) + pos[f]
        hr = Rotation.from_matrix(Rw) * motion * hand_rot0
        g_orient.append(hr.as_rotvec())
        transl.append(_world(Rw, tw, w))
    g_orient, transl = np.array(g_orient), np.array(transl)
    n_comps = 24
    hand_pose = np.zeros((T, n_comps))
    vtemp_path = "tools/subject_meshes/male/s1_rhand.ply"
    import trimesh

    with open(mano_dir / "mano" / "MANO_RIGHT.pkl", "rb") as fh:
        mano = pickle.load(fh)
    _ply(root / vtemp_path, mano["v_template"] * 1.0, mano["f"])
    mesh_rel = f"tools/object_meshes/contact_meshes/{obj_name}.ply"
    _ply(root / mesh_rel, np.asarray(obj_mesh.vertices), np.asarray(obj_mesh.faces))
    table = trimesh.creation.box(extents=[1.2, 0.8, 0.05])
    table.apply_translation([0, 0, -0.025])
    _ply(root / "tools/object_meshes/contact_meshes/table.ply", table.vertices, table.faces)
    nv = len(obj_mesh.vertices)
    labels = np.zeros((T, nv), dtype=np.int8)
    if contact:
        labels[lead_frames:, : max(1, nv // 20)] = 41  # some vertices, from the first moving frame on

    def obj(d):
        return np.array(d, dtype=object)

    seq = {
        "gender": obj("male"),
        "sbj_id": obj("s1"),
        "obj_name": obj(obj_name),
        "motion_intent": obj(sequence.split("_")[1] if "_" in sequence else "pass"),
        "framerate": obj(120.0),
        "n_frames": obj(T),
        "n_comps": obj(n_comps),
        "rhand": obj({"params": {"global_orient": g_orient, "hand_pose": hand_pose, "transl": transl, "fullpose": np.zeros((T, 45))}, "vtemp": vtemp_path}),
        "object": obj({"params": {"global_orient": aa, "transl": world_pos}, "object_mesh": mesh_rel}),
        "table": obj(
            {
                "params": {"global_orient": np.repeat(Rotation.from_matrix(Rw).inv().as_rotvec()[None], T, 0), "transl": np.repeat(tw[None], T, 0)},
                "table_mesh": "tools/object_meshes/contact_meshes/table.ply",
            }
        ),
        "contact": obj({"body": np.zeros((T, 8), dtype=np.int8), "object": labels}),
    }
    out = root / "grab" / "s1" / f"{sequence}.npz"
    out.parent.mkdir(parents=True, exist_ok=True)
    np.savez(out, **seq)
    (root / "SYNTHETIC_README.txt").write_text("SYNTHETIC GRAB-format tree made by task_compiler/synthetic/grab.py. Not GRAB data.\n")
    return out


def synthetic_grabnet(path: Path, mesh, seed: int = 0, curl: float = 0.8) -> Path:
    """SYNTHETIC GrabNet-format predictions (not from GrabNet) for ``mesh`` (object frame): two
    grasps of the synthetic MANO hand, palm down on the object's top with the fingers curled
    over it (in contact, as a predicted grasp is): 0 reaches from the far side (+y), 1 from the
    robot's side (-y). Written in a GrabNet frame: centred at the bounding-box centre and turned
    by a random rotation, which the file records. The synthetic MANO's wrist joint is at its
    origin, so the translation is the wrist position."""
    from scipy.spatial.transform import Rotation

    lo, hi = mesh.bounds
    c = (lo + hi) / 2
    R = Rotation.random(random_state=seed)
    go, hp, tr = [], [], []
    for side in (+1.0, -1.0):
        wrist = np.array([c[0], c[1] + side * 0.07, hi[2] - 0.005])
        hand = Rotation.from_euler("z", -90 * side, degrees=True)  # fingers towards the object
        pose = np.zeros((15, 3))
        pose[:12, 1] = curl  # index, middle, pinky, ring joints flex towards the palm
        pose[12:, 1] = 0.3 * curl
        go.append((R * hand).as_rotvec())
        hp.append(pose.ravel())
        tr.append(R.apply(wrist - c))
    np.savez(path, global_orient=np.array(go), hand_pose=np.array(hp), transl=np.array(tr), obj_centre=c, obj_scale=np.array(1.0), obj_rotation=R.as_matrix())
    return path
