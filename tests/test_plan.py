"""Approach planner: a verified plan lands in a new bundle version; failures name their phase."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from task_compiler.bundle.reader import read_bundle
from task_compiler.cli import main


@pytest.fixture(scope="module")
def bundle(tmp_path_factory, sphere_bundle):
    """A copy of the session's sphere bundle in a home of its own (planning adds versions to it)."""
    import shutil

    home = tmp_path_factory.mktemp("plan") / "sphere-pass" / "adroit"
    shutil.copytree(sphere_bundle.parent, home)
    return home / sphere_bundle.name


@pytest.mark.slow
def test_plan_reaches_the_pregrasp_without_disturbing_the_object(bundle, capsys):
    assert main(["plan", str(bundle), "--iterations", "3"]) == 0
    out = capsys.readouterr().out
    assert "approach ok" in out and "written:" in out
    b = read_bundle(bundle.parent)  # LATEST: the planned version
    assert b.version == "v2" and b.manifest["derived"][-1]["role"] == "approach planned"
    assert main(["plan", str(bundle), "--iterations", "3"]) == 0  # the same plan again: found, not redone
    assert "up to date" in capsys.readouterr().out and sorted(p.name for p in bundle.parent.glob("v*")) == ["v1", "v2"]
    ver = b.manifest["approach"]["verification"]
    assert ver["max_joint_error"] <= 0.05 and ver["max_tip_error"] <= 0.005
    assert ver["object_shift"] <= 0.005 and ver["object_rotation"] <= 2.0 and not ver["table_contact"]
    assert b.arrays["approach_actions"].shape == (40, 30)
    start = b.arrays["approach_start_qpos"]
    assert start[1] > b.arrays["pregrasp_qpos"][1] + 0.1  # starts well above (ARTy is vertical)
    # the runtime's motion_planned mode replays it and arrives at the pre-grasp
    from task_compiler.runtime.env import TaskEnv

    env = TaskEnv(b, pregrasp="motion_planned")
    obs, _ = env.reset(seed=0)
    assert np.max(np.abs(obs[env.obs_layout["robot_qpos"]] - b.arrays["pregrasp_qpos"])) <= 0.05
    assert np.linalg.norm(obs[env.obs_layout["object_pos"]] - b.arrays["object_pos"][0]) <= 0.005
    # the gate replays the stored approach: the planned bundle passes; the same actions reversed fail
    from task_compiler.bundle.validate import validate
    from task_compiler.bundle.writer import derive_bundle
    from task_compiler.plan.run import stored_approach_check

    arrays = {k: np.array(v) for k, v in b.arrays.items()}
    check = next(c for c in validate(b.path, b.manifest, arrays, [stored_approach_check]).checks if c.name == "stored approach replays to the pre-grasp")
    assert check.passed and check.hard
    bad = derive_bundle(b, bundle.parent.parent / "tampered" / "v1", {"approach_actions": arrays["approach_actions"][::-1].copy()})
    b2 = read_bundle(bad)
    rep = validate(b2.path, b2.manifest, {k: np.array(v) for k, v in b2.arrays.items()}, [stored_approach_check])
    assert [c.name for c in rep.failures] == ["stored approach replays to the pre-grasp"]


def test_unreachable_plan_reports_its_phase_and_writes_nothing(bundle, capsys):
    before = sorted(p.name for p in bundle.parent.iterdir())
    assert main(["plan", str(bundle.parent / "v1"), "--steps", "3", "--iterations", "1", "--population", "4"]) == 1
    err = capsys.readouterr().err
    assert "could not reach the pre-grasp: it failed in phase" in err
    assert sorted(p.name for p in bundle.parent.iterdir()) == before


def _planner(bundle, **cfg):
    import mujoco

    from task_compiler.plan.approach import ApproachPlanner, PlanConfig

    b = read_bundle(bundle.parent / "v1")
    model = mujoco.MjModel.from_xml_path(str(b.scene_path))
    return ApproachPlanner(model, b.manifest["robot"], b.arrays["pregrasp_qpos"], int(b.manifest["control"]["substeps"]), PlanConfig(**cfg), obj=b.manifest["object"])


@pytest.mark.slow
def test_plan_is_deterministic_for_a_seed_and_the_seed_matters(bundle):
    """The same plan whether its CEM starts run in one process or two."""
    small = {"population": 6, "iterations": 2, "corrections": 1}
    a, b = _planner(bundle, **small).plan(workers=1), _planner(bundle, **small).plan(workers=2)
    assert np.array_equal(a.actions, b.actions) and a.cost == b.cost
    c = _planner(bundle, seed=1, **small).plan()
    assert not np.array_equal(a.actions, c.actions)


@pytest.mark.slow
def test_final_target_correction_removes_the_servos_steady_state_error(bundle):
    """Servos settle short of their targets (gravity, contact): the correction passes aim the
    final targets past the pre-grasp by the measured error, and the reached error drops, on every
    joint whose pre-grasp lies inside its range (a target at a limit cannot be aimed past)."""
    small = {"population": 6, "iterations": 2}
    plain_planner = _planner(bundle, corrections=0, **small)
    plain = plain_planner.plan()
    corrected = _planner(bundle, **small).plan()
    assert np.array_equal(plain.params, corrected.params)  # the same CEM result, then corrected
    assert np.any(corrected.correction != 0) and np.all(np.abs(corrected.correction) <= 0.15)
    m, pre = plain_planner.m, plain_planner.pre
    lo, hi = m.jnt_range[[m.joint(n).id for n in plain_planner.robot["joints"]]].T
    inside = (pre - lo > 0.05) & (hi - pre > 0.05)
    err_plain = np.max(np.abs(plain.reached_qpos - pre)[inside])
    err_corrected = np.max(np.abs(corrected.reached_qpos - pre)[inside])
    assert err_corrected < 0.5 * err_plain, (err_plain, err_corrected)


def test_a_joint_held_short_at_its_control_limit_is_named(bundle):
    """A pre-grasp with a joint at the end of its control range that the servo cannot hold
    (gravity on a slide at its top): the failure says which joint, by how much, and why."""
    p = _planner(bundle, population=4, iterations=1)
    a = 1  # any actuator (here the second wrist slide)
    j = p.act_index[a]
    p.pre = p.pre.copy()
    p.pre[j] = p.ctrl_hi[a]
    q = p.pre.copy()
    q[j] -= 0.008  # sagged 8 mm below the limit
    note = p._at_limit(q)
    name = p.robot["joints"][j]
    assert note.startswith(f"{name} settles 0.0080 short") and "control limit" in note
    q[j] = p.pre[j]  # held: nothing to say
    assert p._at_limit(q) == ""


def test_thumb_joints_come_from_the_hand_description(bundle):
    """The thumb phase moves the joints above the thumb's tip and no other tip (the robot's
    finger_map names its thumb): Adroit's THJ4..THJ0, not its wrist WRJ1/WRJ0; a hand whose map
    names no thumb plans without a thumb phase."""
    p = _planner(bundle, population=4, iterations=1)
    names = p.robot["joints"]
    assert [names[i] for i in p.thumb] == ["THJ4", "THJ3", "THJ2", "THJ1", "THJ0"]
    assert not {"WRJ1", "WRJ0"} & {names[i] for i in p.thumb}
    p.robot = {**p.robot, "finger_map": {k: v for k, v in p.robot["finger_map"].items() if k != "thumb"}}
    assert len(p._thumb_joints()) == 0


def _children(pid: int) -> list[int]:
    out = []
    for p in Path("/proc").iterdir():
        if p.name.isdigit():
            try:
                if int((p / "stat").read_text().rsplit(")", 1)[1].split()[1]) == pid:
                    out.append(int(p.name))
            except (OSError, IndexError, ValueError):
                pass
    return out


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc").is_dir(), reason="needs /proc to find the workers")
def test_planner_workers_die_with_a_killed_parent(bundle):
    """kill -9 of a planning process: its CEM workers are gone 5 s later (they used to run on)."""
    import os
    import signal
    import subprocess
    import sys
    import time

    proc = subprocess.Popen([sys.executable, "-m", "task_compiler.cli", "plan", str(bundle), "--iterations", "50"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    kids: list[int] = []
    deadline = time.time() + 60
    while not kids and time.time() < deadline:
        time.sleep(0.2)
        kids = _children(proc.pid)
    assert kids, "the planner started no workers"
    time.sleep(0.5)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    time.sleep(5)
    alive = [k for k in kids if Path(f"/proc/{k}").exists() and "Z" not in (Path(f"/proc/{k}/stat").read_text().rsplit(")", 1)[1].split()[0])]
    assert not alive, f"workers still running: {alive}"


@pytest.mark.slow
def test_two_plans_of_one_bundle_at_once_write_one_version(sphere_bundle, tmp_path):
    """Two processes asked for the same plan at once: one plans, the other waits for it and finds
    its version (one new version, no second plan)."""
    import shutil
    import subprocess
    import sys

    home = tmp_path / "sphere-pass" / "adroit"
    shutil.copytree(sphere_bundle.parent, home)
    cmd = [sys.executable, "-m", "task_compiler.cli", "plan", str(home / sphere_bundle.name), "--iterations", "2"]
    procs = [subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True) for _ in range(2)]
    outs = [p.communicate(timeout=900)[0] for p in procs]
    assert [p.returncode for p in procs] == [0, 0], outs
    assert sum("written:" in o for o in outs) == 1 and sum("up to date" in o for o in outs) == 1, outs
    assert sorted(p.name for p in home.glob("v*")) == ["v1", "v2"]


def test_a_tcdm_profile_bundle_is_not_planned_but_told_why(tcdm_tree, tmp_path, shared_cache, capsys):
    """TCDM's profile carries TCDM's own planned start: `plan` says so in one line and names the fix."""
    from task_compiler.pipeline import Cache, compile_task

    b = compile_task(tcdm_tree / "trajectories" / "duck_lift.npz", None, tmp_path / "out", Cache(shared_cache), tcdm_root=tcdm_tree).bundle
    assert main(["plan", str(b)]) != 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "TCDM-profile bundle" in err[0] and "--fidelity compiler" in err[0], err
    assert [p.name for p in b.parent.iterdir() if p.name.startswith("v")] == [b.name]  # nothing written
