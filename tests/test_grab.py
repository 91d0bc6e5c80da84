"""GRAB source on SYNTHETIC GRAB and MANO files (task_compiler/synthetic/grab.py): round trip through
GRAB's object convention and the canonical frame, MoCap pre-grasp, compile, bad input."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("smplx")

from task_compiler.errors import DataNotFoundError, TaskFileError  # noqa: E402
from task_compiler.sources import grab  # noqa: E402
from task_compiler.synthetic.grab import synthetic_grab, synthetic_mano  # noqa: E402


def _box_trajectory(n: int = 50):
    """A box (6 x 4 x 12 cm) resting, then lifted 15 cm while turning 60 degrees about x (25 Hz)."""
    import trimesh
    from scipy.spatial.transform import Rotation

    mesh = trimesh.creation.box(extents=[0.06, 0.04, 0.12])
    s = np.clip((np.arange(n) - 10) / (n - 20), 0, 1)
    s = s * s * (3 - 2 * s)
    pos = np.stack([0.02 + 0 * s, -0.01 + 0.05 * s, 0.06 + 0.15 * s], axis=1)
    quat = Rotation.from_euler("x", (60 * s)[:, None], degrees=True).as_quat()[:, [3, 0, 1, 2]]
    return mesh, pos, quat


@pytest.fixture(scope="module")
def mano_dir(tmp_path_factory) -> Path:
    return synthetic_mano(tmp_path_factory.mktemp("mano"))


def _errors(demo, pos, quat):
    n = min(len(demo.trajectory), len(pos))
    exp = pos[:n] - np.array([pos[0, 0], pos[0, 1], 0.0])
    dpos = np.linalg.norm(demo.trajectory.position[:n] - exp, axis=1).max()
    dots = np.abs(np.sum(demo.trajectory.quaternion[:n] * quat[:n], axis=1)).clip(0, 1)
    return dpos, np.degrees(2 * np.arccos(dots)).max(), n


@pytest.mark.parametrize("source", ["box", "tcdm"])
def test_round_trip_and_the_rotation_trap(source, mano_dir, tmp_path, request):
    """A GRAB-format file made from a trajectory reads back to it in the canonical frame
    (<= 1 mm, <= 0.5 deg); the same file with R(aa) instead of R(aa).T is shown to fail."""
    if source == "tcdm":
        from task_compiler.objects import mjcf_object
        from task_compiler.sources import tcdm

        spec = tcdm.task_spec(request.getfixturevalue("tcdm_tree") / "trajectories" / "flute_pass1.npz")
        d = tcdm.load(spec)
        vis, hulls, _ = mjcf_object.extract(Path(spec.object.params["xml"]))
        mesh, pos, quat = vis, d.trajectory.position, d.trajectory.quaternion
    else:
        mesh, pos, quat = _box_trajectory()
    res = {}
    for conv in ("grab", "column"):
        root = tmp_path / conv
        synthetic_grab(root, mano_dir, "flute", mesh, pos, quat, sequence="flute_pass_1", convention=conv)
        demo = grab.load(grab.task_spec("flute-pass1", root, mano_dir))
        res[conv] = _errors(demo, pos, quat)
    dpos, drot, n = res["grab"]
    assert n >= 30  # up to the object's last motion (the box rests over its last frames)
    assert dpos <= 0.001 and drot <= 0.5, res["grab"]
    assert res["column"][1] > 5.0  # the wrong convention turns the object visibly


def test_pregrasp_is_the_last_clear_frame_before_contact(mano_dir, tmp_path):
    mesh, pos, quat = _box_trajectory()
    synthetic_grab(tmp_path, mano_dir, "flute", mesh, pos, quat, sequence="flute_pass_1")
    demo = grab.load(grab.task_spec("flute-pass1", tmp_path, mano_dir))
    assert "MoCap pre-grasp at frame 23 (contact begins at frame 24)" in demo.notes[1]
    kp = demo.human_keypoints
    assert kp.shape == (len(demo.trajectory), 21, 3) and demo.contact_targets.shape == (len(demo.trajectory), 5, 3)
    # the canonical frame: the wrist at the pre-grasp straight on -y of the object, table at z = 0
    w = kp[0, 0] - demo.trajectory.position[0]
    assert abs(w[0]) < 1e-6 and w[1] < 0
    assert abs(demo.trajectory.position[0, 2] - 0.06) < 1e-4
    # hand-like keypoints: wrist to middle fingertip 15-20 cm
    assert 0.15 < np.linalg.norm(kp[0, 12] - kp[0, 0]) < 0.2


@pytest.mark.slow
def test_grab_task_compiles_onto_two_robots(mano_dir, tmp_path, shared_cache):
    from task_compiler.bundle.reader import read_bundle
    from task_compiler.pipeline import Cache, compile_task

    mesh, pos, quat = _box_trajectory()
    # the hand 2 cm above the box at the pre-grasp frame (GRAB's last frame before contact), where
    # every fingertip is near the object: the pre-grasp conditions hold at the first IK start
    synthetic_grab(tmp_path / "GRAB", mano_dir, "flute", mesh, pos, quat, sequence="flute_pass_1", hover=0.02)
    for robot in ("dmanus", "adroit"):
        res = compile_task(grab.task_spec("flute-pass1", tmp_path / "GRAB", mano_dir), robot, tmp_path / "out", Cache(shared_cache))
        b = read_bundle(res.bundle)
        assert b.manifest["provenance"]["source_kind"] == "grab" and "non-commercial" in b.manifest["sources"][0]["licence"]
        n = len(b.arrays["time"])
        assert b.arrays["hand_qpos"].shape == (n, b.manifest["robot"]["nq"])
        assert b.arrays["contact_targets"].shape == (n, len(b.manifest["robot"]["fingertips"]), 3)


def test_bad_input(mano_dir, tmp_path):
    mesh, pos, quat = _box_trajectory()
    seq = synthetic_grab(tmp_path / "G", mano_dir, "flute", mesh, pos, quat, sequence="flute_pass_1")
    bad = tmp_path / "trunc.npz"
    bad.write_bytes(seq.read_bytes()[:500])
    with pytest.raises(TaskFileError, match="truncated or corrupt") as e:
        grab.read_sequence(bad)
    assert "trunc.npz" in str(e.value) and "\n" not in str(e.value)
    z = dict(np.load(seq, allow_pickle=True))
    del z["object"]
    np.savez(tmp_path / "nokeys.npz", **z)
    with pytest.raises(TaskFileError, match="lacks 'object'"):
        grab.read_sequence(tmp_path / "nokeys.npz")
    z = dict(np.load(seq, allow_pickle=True))  # a NaN in the hand's translation, a frame count that disagrees
    rh = z["rhand"][()]
    rh["params"]["transl"] = rh["params"]["transl"].copy()
    rh["params"]["transl"][7, 1] = np.nan
    np.savez(tmp_path / "nan.npz", **{**z, "rhand": np.array(rh, dtype=object)})
    with pytest.raises(TaskFileError, match=r"rhand.params.transl holds a non-finite value at frame 7"):
        grab.read_sequence(tmp_path / "nan.npz")
    ob = dict(np.load(seq, allow_pickle=True))["object"][()]
    ob["params"]["transl"] = ob["params"]["transl"][:-3]
    np.savez(tmp_path / "short.npz", **{**dict(np.load(seq, allow_pickle=True)), "object": np.array(ob, dtype=object)})
    with pytest.raises(TaskFileError, match="frames, other tracks"):
        grab.read_sequence(tmp_path / "short.npz")
    (tmp_path / "empty_mano").mkdir()
    with pytest.raises(DataNotFoundError, match="no MANO_RIGHT.pkl.*your own licence"):
        grab.task_spec("flute-pass1", tmp_path / "G", tmp_path / "empty_mano")
    shutil.copytree(tmp_path / "G", tmp_path / "G2")
    (tmp_path / "G2/tools/object_meshes/contact_meshes/flute.ply").unlink()
    with pytest.raises(DataNotFoundError, match="flute.ply' not found"):
        grab.task_spec("flute-pass1", tmp_path / "G2", mano_dir)
    synthetic_grab(tmp_path / "G3", mano_dir, "flute", mesh, pos, quat, sequence="flute_pass_1", contact=False)
    with pytest.raises(TaskFileError, match="never touches the object"):
        grab.load(grab.task_spec("flute-pass1", tmp_path / "G3", mano_dir))


@pytest.mark.slow
def test_grabnet_prediction_becomes_a_gate_passing_pregrasp(mano_dir, tmp_path, shared_cache):
    """SYNTHETIC GrabNet predictions (in contact, in a rotated GrabNet frame) -> backed off and
    opened until clear -> IK: the bundle passes the gate's clearance and penetration checks."""
    import json

    import trimesh

    from task_compiler.pipeline import Cache, compile_task, load_spec
    from task_compiler.sources import grabnet
    from task_compiler.synthetic.grab import synthetic_grabnet
    from tests.helpers import sphere_task_with_pregrasp

    ball = trimesh.creation.icosphere(subdivisions=3, radius=0.04)
    g = synthetic_grabnet(tmp_path / "grasps.npz", ball)
    cands = grabnet.pregrasps(grabnet.read_grasps(g), mano_dir, ball)
    assert len(cands) == 2 and all(p.backoff > 0 and p.min_tip_clearance > 0.005 for _, p in cands)
    spec = grabnet.with_grasps(load_spec(sphere_task_with_pregrasp(tmp_path)), g, mano_dir)
    res = compile_task(spec, "adroit", tmp_path / "out", Cache(shared_cache))
    m = json.loads((res.bundle / "manifest.json").read_text())
    assert m["provenance"]["pregrasp_source"] == "Learned" and any("GrabNet prediction" in n for n in m["provenance"]["notes"])
    checks = {c["name"]: c for c in json.loads((res.bundle / "validation.json").read_text())["checks"]}
    for name in ("pre-grasp: no hand-object contact", "pre-grasp: hand-table penetration", "pre-grasp: fingertips near object"):
        assert checks[name]["passed"], checks[name]
    one = compile_task(grabnet.with_grasps(load_spec(sphere_task_with_pregrasp(tmp_path)), g, mano_dir, index=1), "adroit", tmp_path / "out1", Cache(shared_cache))
    assert any("prediction 1 of 1" in n for n in json.loads((one.bundle / "manifest.json").read_text())["provenance"]["notes"])


def test_grabnet_bad_input(mano_dir, tmp_path):
    import trimesh

    from task_compiler.sources import grabnet
    from task_compiler.synthetic.grab import synthetic_grabnet

    g = synthetic_grabnet(tmp_path / "g.npz", trimesh.creation.icosphere(radius=0.04))
    z = dict(np.load(g))
    np.savez(tmp_path / "nokey.npz", **{k: v for k, v in z.items() if k != "obj_rotation"})
    with pytest.raises(TaskFileError, match="lacks 'obj_rotation'"):
        grabnet.read_grasps(tmp_path / "nokey.npz")
    np.savez(tmp_path / "nan.npz", **{**z, "transl": np.full_like(z["transl"], np.nan)})
    with pytest.raises(TaskFileError, match="'transl' holds a non-finite value"):
        grabnet.read_grasps(tmp_path / "nan.npz")
    np.savez(tmp_path / "pca.npz", **{**z, "hand_pose": z["hand_pose"][:, :24]})
    with pytest.raises(TaskFileError, match=r"'hand_pose' has shape \(2, 24\).*not PCA"):
        grabnet.read_grasps(tmp_path / "pca.npz")
    spec_like = type("S", (), {})
    with pytest.raises(TaskFileError, match="grasp index 5 does not exist"):
        grabnet.with_grasps(spec_like, g, mano_dir, index=5)


def _as_written_by_mano(plain: Path, dst: Path, protocol: int) -> Path:
    """The synthetic MANO dict pickled with the types MANO's own file uses: chumpy arrays (a
    stand-in class registered as chumpy.ch.Ch while pickling; chumpy is not installed) and a
    scipy sparse J_regressor."""
    import pickle
    import sys
    import types

    import scipy.sparse

    data = pickle.loads(plain.read_bytes())
    mod = types.ModuleType("chumpy.ch")

    class Ch:
        def __init__(self, x):
            self.x = x

    Ch.__module__, Ch.__qualname__ = "chumpy.ch", "Ch"
    mod.Ch = Ch
    pkg = types.ModuleType("chumpy")
    pkg.ch = mod
    sys.modules["chumpy"], sys.modules["chumpy.ch"] = pkg, mod
    try:
        data = {**data, "shapedirs": Ch(data["shapedirs"]), "v_template": Ch(data["v_template"]), "J_regressor": scipy.sparse.csc_matrix(data["J_regressor"])}
        dst.mkdir(parents=True, exist_ok=True)
        (dst / "MANO_RIGHT.pkl").write_bytes(pickle.dumps(data, protocol=protocol))
    finally:
        del sys.modules["chumpy.ch"], sys.modules["chumpy"]
    return dst


def test_mano_files_go_through_the_restricted_unpickler(mano_dir, tmp_path):
    """MANO's pickle types (chumpy arrays, scipy sparse) read as their numbers, at protocols 0 and
    2, to the same keypoints as the plain file; a pickle that would run a command is refused in one
    line naming the file, and the command does not run."""
    import os
    import pickle

    plain = grab.mano_model_file(mano_dir)
    args = (None, np.zeros((2, 3)), np.zeros((2, 45)), np.zeros((2, 3)), None)
    ref = grab.hand_keypoints(mano_dir, *args)
    for protocol in (0, 2):
        d = _as_written_by_mano(plain, tmp_path / f"p{protocol}", protocol)
        assert np.allclose(grab.hand_keypoints(d, *args), ref, atol=1e-9)
    marker = tmp_path / "ran"

    class Payload:
        def __reduce__(self):
            return (os.system, (f"touch {marker}",))

    evil = tmp_path / "evil"
    evil.mkdir()
    (evil / "MANO_RIGHT.pkl").write_bytes(pickle.dumps({**pickle.loads(plain.read_bytes()), "f": Payload()}))
    with pytest.raises(TaskFileError, match="refused by the restricted unpickler") as e:
        grab.hand_keypoints(evil, *args)
    assert "MANO_RIGHT.pkl" in str(e.value) and "\n" not in str(e.value) and not marker.exists()


def test_a_pose_track_of_the_wrong_width_is_named(mano_dir, tmp_path):
    mesh, pos, quat = _box_trajectory()
    seq = synthetic_grab(tmp_path / "G", mano_dir, "flute", mesh, pos, quat, sequence="flute_pass_1")
    z = dict(np.load(seq, allow_pickle=True))
    rh = z["rhand"][()]
    rh["params"]["transl"] = rh["params"]["transl"][:, :2]
    np.savez(tmp_path / "t2.npz", **{**z, "rhand": np.array(rh, dtype=object)})
    with pytest.raises(TaskFileError, match=r"rhand.params.transl has shape \(\d+, 2\), expected \(frames, 3\)") as e:
        grab.read_sequence(tmp_path / "t2.npz")
    assert "\n" not in str(e.value)
