"""Pipeline: content-hash cache, versions, status, compile errors."""

from __future__ import annotations

import numpy as np
import pytest

from task_compiler.bundle.reader import read_bundle
from task_compiler.bundle.schema import SCHEMA_VERSION
from task_compiler.bundle.store import list_versions
from task_compiler.errors import TaskFileError, ValidationError
from task_compiler.objects import build as objects_stage
from task_compiler.pipeline import Cache, compile_task, status
from tests.conftest import RAW_DATA
from tests.helpers import sphere_task_text, sphere_task_with_pregrasp


def test_second_compile_is_full_cache_hit(tmp_path, shared_cache, out_dir, monkeypatch):
    task = sphere_task_with_pregrasp(tmp_path)
    cache = Cache(shared_cache)
    first = compile_task(task, None, out_dir, cache)
    assert first.status == "written"

    def must_not_run(*a, **k):
        raise AssertionError("objects stage ran on a cache hit")

    monkeypatch.setattr(objects_stage, "build_object", must_not_run)
    second = compile_task(task, None, out_dir, cache)
    assert second.status == "up to date" and all(second.hits.values())
    assert second.bundle == first.bundle
    assert [s.fresh for s in status(task, None, out_dir, cache)] == [True, True, True]


def test_changed_input_gives_new_version_and_keeps_old(tmp_path, shared_cache, out_dir):
    cache = Cache(shared_cache)
    task = sphere_task_with_pregrasp(tmp_path)
    v1 = compile_task(task, None, out_dir, cache).bundle
    task.write_text(task.read_text().replace("position = [0.0, 0.0, 0.14]", "position = [0.05, 0.0, 0.14]"))
    st = {s.stage: s for s in status(task, None, out_dir, cache)}
    assert st["objects"].fresh and not st["source"].fresh and not st["bundle"].fresh
    assert any("config.trajectory" in r for r in st["source"].reasons)
    v2 = compile_task(task, None, out_dir, cache)
    assert v2.hits == {"source": False, "objects": True, "bundle": False}
    assert [p.name for p in list_versions(v1.parent)] == ["v1", "v2"]
    assert read_bundle(v1).arrays["object_pos"][-1, 0] == pytest.approx(0.0)
    assert read_bundle(v1.parent).arrays["object_pos"][-1, 0] == pytest.approx(0.05)  # LATEST


def test_status_explains_object_change(tmp_path, shared_cache, out_dir):
    cache = Cache(shared_cache)
    task = sphere_task_with_pregrasp(tmp_path)
    compile_task(task, None, out_dir, cache)
    task.write_text(task.read_text().replace("threshold = 0.05", "threshold = 0.08"))
    st = {s.stage: s for s in status(task, None, out_dir, cache)}
    assert not st["objects"].fresh
    assert st["objects"].reasons == ["config.threshold: 0.05 -> 0.08"]


def test_bundle_contents(tmp_path, shared_cache, out_dir):
    import mujoco

    res = compile_task(sphere_task_with_pregrasp(tmp_path), None, out_dir, Cache(shared_cache))
    b = read_bundle(res.bundle)
    m = b.manifest
    assert m["schema_version"] == SCHEMA_VERSION and m["object"]["kind"] == "free" and m["control"] == {"timestep": 0.004, "substeps": 10, "control_dt": 0.04, "integrator": "implicitfast"}
    assert m["reward"] == {"lambda1": 10.0, "lambda2": 2.5, "alpha": 50.0, "beta": 5.0, "zeta": 0.02, "omega": 0.25}
    assert set(m["stages"]) == {"source", "objects", "bundle"}
    assert m["robot"]["nq"] == 30 and len(m["robot"]["actuators"]) == 30
    assert m["object"]["mass_properties"]["mass"] == pytest.approx(4 / 3 * np.pi * 0.04**3 * 1250, rel=0.01)
    assert {s["role"] for s in m["sources"]} >= {"animator keyframes and pre-grasp label", "robot model"}
    assert "validation.json" in m["files"]
    # the scene is self-contained: every mesh file it names is inside the bundle
    import xml.etree.ElementTree as ET

    root = ET.parse(b.scene_path).getroot()
    for mesh in root.find("asset").iter("mesh"):
        assert (b.path / "meshes" / mesh.get("file")).is_file()
    model = mujoco.MjModel.from_xml_path(str(b.scene_path))
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("pregrasp").id)
    for _ in range(1000):
        mujoco.mj_step(model, data)
    assert all(w.number == 0 for w in data.warning)
    assert model.opt.timestep == 0.004
    assert np.allclose(data.qpos[:30], b.arrays["pregrasp_qpos"], atol=0.05)  # the hand holds its pre-grasp


def test_penetrating_pregrasp_fails_the_gate_and_leaves_no_bundle(tmp_path, shared_cache, out_dir):
    task = sphere_task_with_pregrasp(tmp_path)
    task.write_text(task.read_text().replace("ARTy = ", "ARTy = -0.12 #"))  # 6 cm lower: into the ball and table
    with pytest.raises(ValidationError, match="validation failed: pre-grasp"):
        compile_task(task, None, out_dir, Cache(shared_cache))
    assert not list_versions(out_dir / "test-sphere" / "adroit")


def test_pregrasp_errors(tmp_path, shared_cache, out_dir):
    task = sphere_task_with_pregrasp(tmp_path)
    text = task.read_text()
    task.write_text(text.replace("ARTx = ", "BOGUS = 0.0\nARTx = "))
    with pytest.raises(TaskFileError, match="joint 'BOGUS' which robot 'adroit' does not have"):
        compile_task(task, None, out_dir, Cache(shared_cache))
    task.write_text(text.replace("FFJ2 = ", "FFJ2 = 5.0 #"))
    with pytest.raises(TaskFileError, match=r"FFJ2 = 5.0 outside its range \[0.0, 1.571\]"):
        compile_task(task, None, out_dir, Cache(shared_cache))


def test_floating_object_refused(tmp_path, shared_cache, out_dir):
    task = sphere_task_with_pregrasp(tmp_path)
    task.write_text(task.read_text().replace("position = [0.0, 0.0, 0.04]", "position = [0.0, 0.0, 0.09]", 1))
    with pytest.raises(TaskFileError, match="does not start resting on the table.*set keyframe 0 position z to 0.0400"):
        compile_task(task, None, out_dir, Cache(shared_cache))


def test_unknown_robot(tmp_path, shared_cache, out_dir):
    from task_compiler.errors import RobotError

    with pytest.raises(RobotError, match="robot 'dmanu' unknown; known: adroit"):
        compile_task(sphere_task_with_pregrasp(tmp_path), "dmanu", out_dir, Cache(shared_cache))


FINGERTIP_TASK = sphere_task_text(
    "ball-tips",
    """[pregrasp.fingertips]
thumb = [-0.009, -0.051, 0.0]
index = [-0.026, 0.045, 0.0]
middle = [-0.0045, 0.052, 0.0]
ring = [0.018, 0.049, 0.0]
pinky = [0.037, 0.037, 0.005]""",
)


@pytest.mark.parametrize("robot", [pytest.param("adroit", marks=pytest.mark.slow), "dmanus"])
def test_pregrasp_from_fingertip_targets(tmp_path, shared_cache, out_dir, robot):
    """[pregrasp.fingertips] is solved by IK for whichever robot; the gate accepts the result."""
    from task_compiler.bundle.validate import validate

    task = tmp_path / "ball-tips.toml"
    task.write_text(FINGERTIP_TASK)
    res = compile_task(task, robot, out_dir, Cache(shared_cache))
    assert res.hits["retarget"] is False
    b = read_bundle(res.bundle)
    assert validate(b.path, b.manifest, dict(b.arrays)).ok


@pytest.mark.parametrize(
    "edit, message",
    [
        ("[pregrasp.joints]\nARTx = 0.0\n", "gives both joints and fingertips"),
        (None, "'wrist' is not a MANO finger"),
        ("", "need the thumb"),
    ],
)
def test_bad_fingertip_pregrasps(tmp_path, shared_cache, out_dir, edit, message):
    text = FINGERTIP_TASK
    if edit is None:
        text = text.replace("pinky =", "wrist =")
    elif edit == "":
        text = text.replace("thumb = [-0.009, -0.051, 0.0]\n", "")
    else:
        text = text + edit
    task = tmp_path / "ball-tips.toml"
    task.write_text(text)
    with pytest.raises(TaskFileError, match=message):
        compile_task(task, None, out_dir, Cache(shared_cache))


@pytest.mark.slow
def test_four_concurrent_compiles_of_one_task(tmp_path):
    """Four processes compile one task at once into one output and one cache: every one succeeds,
    one version is written (the others find it up to date) and LATEST names it."""
    import subprocess
    import sys

    out, cache = tmp_path / "out", tmp_path / "cache"
    cmd = [sys.executable, "-m", "task_compiler.cli", "compile", str(RAW_DATA / "tasks" / "sphere-pass.toml"), "--out", str(out), "--cache", str(cache)]
    procs = [subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for _ in range(4)]
    results = [p.communicate(timeout=600) + (p.returncode,) for p in procs]
    assert all(rc == 0 for _, _, rc in results), [err for _, err, rc in results if rc]
    home = out / "sphere-pass" / "adroit"
    assert [v.name for v in list_versions(home)] == ["v1"]
    assert (home / "LATEST").read_text().strip() == "v1"
    assert sum("written" in o for o, _, _ in results) == 1 and sum("up to date" in o for o, _, _ in results) == 3
    assert not [p for p in home.iterdir() if p.name.startswith(".tmp")]


def test_stages_import_only_what_comes_before_them():
    """The import levels follow the stage order: sources, objects and retarget read nothing from
    the stages after them (bundle, plan, runtime, train, playback); the facts they share with the
    scene live below them (world.py, constants.py). retarget/run.py is the ``retarget`` command,
    which also reads a finished bundle, so it is not a stage module."""
    import ast
    from pathlib import Path

    import task_compiler

    pkg = Path(task_compiler.__file__).parent
    later = ("bundle", "plan", "runtime", "train", "playback")
    found = []
    for stage in ("sources", "objects", "retarget"):
        for f in sorted((pkg / stage).rglob("*.py")):
            if f.relative_to(pkg).as_posix() == "retarget/run.py":
                continue
            for node in ast.walk(ast.parse(f.read_text())):
                names = [node.module or ""] if isinstance(node, ast.ImportFrom) else [a.name for a in node.names] if isinstance(node, ast.Import) else []
                found += [f"{f.relative_to(pkg)}: {n}" for n in names if n.split(".")[:2] in ([["task_compiler", s] for s in later])]
    assert not found, found


def test_pregrasp_clearance_brings_a_solved_pregrasp_closer(tmp_path, shared_cache, out_dir):
    """``[pregrasp] clearance`` (and ``--pregrasp-clearance``) sets the gap the IK keeps: at 1 mm
    the closest hand-object distance falls from the default 5 mm to about 1 mm, the retarget stage
    runs anew (its key holds the clearance) and the gate accepts the bundle; out of range, or in
    the TCDM profile, it is refused."""
    from task_compiler.bundle.validate import validate

    def closest(res) -> float:
        b = read_bundle(res.bundle)
        assert validate(b.path, b.manifest, dict(b.arrays)).ok
        line = next(n for n in b.manifest["provenance"]["notes"] if n.startswith("pre-grasp solved by IK"))
        return float(line.split("closest hand-object ")[1].split(" mm")[0])

    task = tmp_path / "ball-tips.toml"
    task.write_text(FINGERTIP_TASK)
    default = compile_task(task, "dmanus", out_dir, Cache(shared_cache))
    task.write_text(FINGERTIP_TASK.replace("[pregrasp.fingertips]", "[pregrasp]\nclearance = 0.001\n\n[pregrasp.fingertips]"))
    near = compile_task(task, "dmanus", out_dir, Cache(shared_cache))
    assert near.hits["retarget"] is False and near.hits["objects"] is True
    assert closest(default) >= 4.0 and closest(near) <= 2.0, (closest(default), closest(near))
    assert "pre-grasp clearance 1 mm (the default 5 mm)" in read_bundle(near.bundle).manifest["provenance"]["notes"]
    task.write_text(FINGERTIP_TASK)
    flag = compile_task(task, "dmanus", out_dir, Cache(shared_cache), pregrasp_clearance=0.001)
    assert flag.hits["retarget"] is True  # the same key as the task file's clearance: cached
    with pytest.raises(TaskFileError, match=r"--pregrasp-clearance = 0.05 m is outside \[0, 0.02\] m"):
        compile_task(task, "dmanus", out_dir, Cache(shared_cache), pregrasp_clearance=0.05)
    task.write_text(FINGERTIP_TASK.replace("[pregrasp.fingertips]", "[pregrasp]\nclearance = -0.001\n\n[pregrasp.fingertips]"))
    with pytest.raises(TaskFileError, match=r"pregrasp.clearance = -0.001 m is outside"):
        compile_task(task, "dmanus", out_dir, Cache(shared_cache))


def test_a_bundle_of_an_older_schema_is_rebuilt_not_reused(tmp_path, shared_cache, out_dir):
    """A version written by an older bundle schema, its build key the same, is read but not taken
    as up to date: the next compile writes a new version (what a key leaves out, such as how a
    limit applies, may have changed with the schema)."""
    import json

    from tests.helpers import rewrite_manifest

    task = sphere_task_with_pregrasp(tmp_path)
    cache = Cache(shared_cache)
    first = compile_task(task, None, out_dir, cache).bundle
    m = json.loads((first / "manifest.json").read_text())
    m["schema_version"] = SCHEMA_VERSION - 1
    rewrite_manifest(first, m)
    again = compile_task(task, None, out_dir, cache)
    assert again.status == "written" and again.bundle != first
    assert read_bundle(first).manifest["schema_version"] == SCHEMA_VERSION - 1 and read_bundle(again.bundle).manifest["schema_version"] == SCHEMA_VERSION
    assert compile_task(task, None, out_dir, cache).status == "up to date"


@pytest.mark.slow
def test_a_changed_wrist_limit_rebuilds_a_tcdm_profile_bundle(tcdm_tree, tmp_path, monkeypatch):
    """The TCDM profile's key for a wrist within an arm's limits holds those limits' record, as
    the compiler profile's does: a change in them (here the acceleration's share) writes a new
    version rather than finding the old one up to date."""
    from dataclasses import replace

    from task_compiler.robots.wrist import WRIST_ARMS

    args = (tcdm_tree / "trajectories" / "dmanus_crackerbox.npz", None, tmp_path / "out", Cache(tmp_path / "cache"))
    first = compile_task(*args, tcdm_root=tcdm_tree, wrist_arm="ur5")
    assert compile_task(*args, tcdm_root=tcdm_tree, wrist_arm="ur5").status == "up to date"
    monkeypatch.setitem(WRIST_ARMS, "ur5", replace(WRIST_ARMS["ur5"], accel_share=0.25))
    second = compile_task(*args, tcdm_root=tcdm_tree, wrist_arm="ur5")
    assert second.status == "written" and second.bundle != first.bundle
    assert read_bundle(second.bundle).manifest["robot"]["wrist_limits"]["accel_share"] == 0.25
