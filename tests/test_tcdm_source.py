"""TCDM task files as a source (needs ../shared): trajectories kept exactly, frames converted."""

from __future__ import annotations

import numpy as np
import pytest

from task_compiler.bundle.reader import read_bundle
from task_compiler.errors import TaskFileError, ValidationError
from task_compiler.pipeline import Cache, compile_task

@pytest.mark.reference
def test_bundle_trajectory_is_the_tcdm_trajectory(reference_data, tmp_path, shared_cache):
    """TCDM tracks the object's COM; the bundle its body origin. Converting back gives TCDM's
    file to 1e-6 m; quaternions equal up to sign."""
    import mujoco
    from scipy.spatial.transform import Rotation

    from task_compiler.sources.tcdm import load_tcdm_task, object_xml

    f = reference_data / "tcdm" / "trajectories" / "banana_pass1.npz"
    res = compile_task(f, "dmanus", tmp_path / "out", Cache(shared_cache))
    b = read_bundle(res.bundle)
    t = load_tcdm_task(f)
    model = mujoco.MjModel.from_xml_path(str(object_xml(reference_data / "tcdm", "banana")))
    com_local = model.body_ipos[model.body("object").id]
    q = np.asarray(b.arrays["object_quat"])
    com = b.arrays["object_pos"] + Rotation.from_quat(q[:, [1, 2, 3, 0]]).apply(com_local)
    assert np.max(np.abs(com - t.object_pos)) <= 1e-6
    dots = np.abs(np.sum(q * t.object_quat / np.linalg.norm(t.object_quat, axis=1, keepdims=True), axis=1))
    assert np.allclose(dots, 1.0, atol=1e-9)
    m = b.manifest
    assert m["control"]["substeps"] == t.substeps and m["object"]["mass_from"] == "model"
    assert any(s["role"].startswith("TCDM task file") and "MIT" in s["licence"] for s in m["sources"])
    assert len(m["object"]["parts"]) == 5  # TCDM's convex pieces, as-is


@pytest.mark.reference
def test_penetrating_tcdm_label_fails_the_gate_on_its_own_robot(reference_data, tmp_path, shared_cache):
    """duck_lift's Adroit pre-grasp penetrates the duck by ~9 mm: the gate says so."""
    f = reference_data / "tcdm" / "trajectories" / "duck_lift.npz"
    with pytest.raises(ValidationError, match="pre-grasp: no hand-object contact"):
        compile_task(f, None, tmp_path / "out", Cache(shared_cache))


def test_truncated_tcdm_file(tmp_path):
    from task_compiler.sources.tcdm import load_tcdm_task

    bad = tmp_path / "banana_pass1.npz"
    bad.write_bytes(b"PK\x03\x04 truncated")
    with pytest.raises(TaskFileError, match="not a readable .npz"):
        load_tcdm_task(bad)
    np.savez(tmp_path / "x_y.npz", object_translation=np.zeros((2, 3)))
    with pytest.raises(TaskFileError, match="lacks 'object_orientation'"):
        load_tcdm_task(tmp_path / "x_y.npz")
