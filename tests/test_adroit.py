"""ADROIT tele-op source: readers, restricted unpickler, physics replay, door-open and the
synthetic hammer / relocate episodes (SYNTHETIC: made by tests/adroit_fixtures.py)."""

from __future__ import annotations

import pickle
from pathlib import Path

import numpy as np
import pytest

from task_compiler.bundle import schema
from task_compiler.errors import DataNotFoundError, TaskFileError
from task_compiler.sources import adroit
from task_compiler.synthetic.adroit import synthetic_episode, to_d4rl, to_minari, write_dapg


@pytest.fixture(scope="module")
def door_pickle(reference_data) -> Path:
    p = reference_data / "dapg" / "door-v0_demos.pickle"
    if not p.is_file():
        pytest.skip(f"{p} absent")
    return p


@pytest.fixture(scope="module")
def door_episodes(door_pickle):
    return adroit.read_dapg(door_pickle)


def test_dapg_door_demos_read(door_episodes):
    assert len(door_episodes) == 25
    e = door_episodes[0]
    assert e.env == "door" and e.actions.shape[1] == 28 and e.observations.shape[1] == 39
    assert set(e.init_state) == {"qpos", "qvel", "door_body_pos"} and all(223 <= len(x) <= 300 for x in door_episodes)


@pytest.mark.slow
def test_three_containers_yield_identical_episodes(door_episodes, tmp_path):
    two = door_episodes[3:5]
    d4rl = adroit.read_episodes(to_d4rl(two, tmp_path / "door-human-v1.hdf5"))
    minari = adroit.read_episodes(to_minari(two, tmp_path / "minari"))
    assert [e.container for e in d4rl + minari] == ["d4rl"] * 2 + ["minari"] * 2
    for a, b, c in zip(two, d4rl, minari):
        assert b.env == c.env == "door" and len(a) == len(b) == len(c)
        np.testing.assert_allclose(b.actions, a.actions, atol=1e-6)  # D4RL stores float32
        np.testing.assert_array_equal(c.actions, a.actions)
        np.testing.assert_allclose(b.observations, a.observations, atol=1e-5)
        np.testing.assert_array_equal(c.observations, a.observations)
        for k in ("qpos", "qvel", "door_body_pos"):
            np.testing.assert_array_equal(b.init_state[k], a.init_state[k])
            np.testing.assert_array_equal(c.init_state[k], a.init_state[k])
        # the same physics from all three
        ra, rc = adroit.replay(a), adroit.replay(c)
        np.testing.assert_array_equal(ra.qpos, rc.qpos)


def test_replay_is_deterministic_and_reports_success(door_episodes):
    r1, r2 = adroit.replay(door_episodes[16]), adroit.replay(door_episodes[16])
    np.testing.assert_array_equal(r1.qpos, r2.qpos)
    np.testing.assert_array_equal(r1.object_pos, r2.object_pos)
    assert r1.final_measure > 1.35 and r1.success  # the door hinge opened past DAPG's threshold
    assert r1.obs_error is not None and r1.obs_error[1] > 0.1  # stored observations are off
    reps = [adroit.replay(e) for e in door_episodes[14:18]]
    best = adroit.choose(reps, None, "x")
    assert best.final_measure == max(r.final_measure for r in reps)
    win = adroit.manipulation_window(best)
    assert not best.contact[win.pregrasp] and best.contact[win.contact] and win.end > win.contact


def test_malicious_pickle_is_refused_and_runs_nothing(tmp_path):
    marker = tmp_path / "pwned"

    class Evil:
        def __reduce__(self):
            import os

            return (os.system, (f"touch {marker}",))

    bad = tmp_path / "door-v0_demos.pickle"
    bad.write_bytes(pickle.dumps([{"actions": Evil()}], protocol=2))
    with pytest.raises(TaskFileError, match="refused global .*system"):
        adroit.read_dapg(bad)
    assert not marker.exists()


def _write_d4rl(path: Path, drop: str | None = None, short: str | None = None, width: int = 28) -> Path:
    import h5py

    n = 10
    data = {
        "actions": np.zeros((n, width)),
        "observations": np.zeros((n, 39)),
        "rewards": np.zeros(n),
        "timeouts": np.arange(n) == n - 1,
        "infos/qpos": np.zeros((n, 30)),
        "infos/qvel": np.zeros((n, 30)),
        "infos/door_body_pos": np.tile([-0.1, 0.3, 0.3], (n, 1)),
    }
    with h5py.File(path, "w") as f:
        for k, v in data.items():
            if k == drop:
                continue
            f[k] = v[:-2] if k == short else v
    return path


def test_bad_input_one_line_errors(tmp_path):
    with pytest.raises(TaskFileError, match="missing dataset '/actions'") as e:
        adroit.read_episodes(_write_d4rl(tmp_path / "a.hdf5", drop="actions"))
    assert "a.hdf5" in str(e.value) and "\n" not in str(e.value)
    with pytest.raises(TaskFileError, match="inconsistent lengths"):
        adroit.read_episodes(_write_d4rl(tmp_path / "b.hdf5", short="rewards"))
    ep = adroit.read_episodes(_write_d4rl(tmp_path / "c.hdf5", width=20))[0]
    with pytest.raises(TaskFileError, match="actions are 20 wide, the door scene has 28 actuators"):
        adroit.replay(ep)
    unknown = write_dapg([{"actions": np.zeros((3, 28)), "init_state_dict": {"qpos": np.zeros(30), "qvel": np.zeros(30), "mystery": np.zeros(3)}}], tmp_path / "u.pickle")
    with pytest.raises(TaskFileError, match="unknown ADROIT environment"):
        adroit.read_episodes(unknown)
    (tmp_path / "t.pickle").write_bytes(pickle.dumps([{"a": 1}], protocol=2)[:7])
    with pytest.raises(TaskFileError, match="truncated or corrupt"):
        adroit.read_episodes(tmp_path / "t.pickle")
    (tmp_path / "task.npz").write_bytes(b"PK")
    with pytest.raises(TaskFileError, match="'.npz' is not an ADROIT demonstration container"):
        adroit.read_episodes(tmp_path / "task.npz")
    with pytest.raises(DataNotFoundError, match="pass --adroit-data PATH or set ADROIT_DATA"):
        adroit.adroit_data(tmp_path / "nowhere.pickle", "door")
    # NaN actions (used to be reported as "never touches the object"), a NaN state, strings
    door_state = {"qpos": np.zeros(30), "qvel": np.zeros(30), "door_body_pos": np.zeros(3)}
    acts = np.zeros((5, 28))
    acts[3, 7] = np.nan
    with pytest.raises(TaskFileError, match=r"episode 0: actions holds a non-finite value at \(3, 7\)"):
        adroit.read_episodes(write_dapg([{"actions": acts, "init_state_dict": door_state}], tmp_path / "nan.pickle"))
    with pytest.raises(TaskFileError, match="initial state 'qvel' holds a non-finite value"):
        adroit.read_episodes(write_dapg([{"actions": np.zeros((5, 28)), "init_state_dict": {**door_state, "qvel": np.full(30, np.inf)}}], tmp_path / "inf.pickle"))
    with pytest.raises(TaskFileError, match="actions holds <U"):
        adroit.read_episodes(write_dapg([{"actions": np.array([["a"] * 28] * 5), "init_state_dict": door_state}], tmp_path / "str.pickle"))


def _compile(task: str, data: Path, robot: str, out: Path, cache: Path):
    from task_compiler.pipeline import Cache, compile_task

    return compile_task(adroit.task_spec(task, data), robot, out, Cache(cache))


@pytest.mark.slow
def test_door_open_compiles_onto_three_robots(door_pickle, tmp_path, shared_cache):
    from gymnasium.utils.env_checker import check_env

    from task_compiler.bundle.reader import read_bundle
    from task_compiler.runtime.env import TaskEnv

    for robot in ("adroit", "dhand", "dmanus"):
        res = _compile("door-open", door_pickle, robot, tmp_path / "out", shared_cache)
        b = read_bundle(res.bundle)
        m = b.manifest
        assert m["schema_version"] == schema.SCHEMA_VERSION and m["object"]["kind"] == "articulated"
        assert m["object"]["joints"] == ["dapg_door_hinge", "dapg_latch"]
        assert "chosen demo 16" in " ".join(m["provenance"]["notes"])  # the widest final hinge angle
        assert b.arrays["object_joint_qpos"].shape == (len(b.arrays["time"]), 2)
        hinge = b.arrays["object_joint_qpos"][:, 0]
        assert hinge[0] < 0.05 and hinge[-1] > 1.35
        assert b.arrays["hand_qpos"].shape == (len(b.arrays["time"]), m["robot"]["nq"])  # DeepMimic's reference
        env = TaskEnv(b)
        check_env(env, skip_render_check=True)
        TaskEnv(b, baseline="deepmimic").reset(seed=0)
        obs, _ = env.reset(seed=0)
        np.testing.assert_allclose(obs[env.obs_layout["object_pos"]], env.ref_com[0], atol=1e-5)  # the centre of mass


@pytest.mark.slow
def test_adroit_bundle_hand_trajectory_matches_replay(door_pickle, tmp_path, shared_cache):
    """On Adroit no IK: the bundle's pre-grasp and hand trajectory are the replayed tele-op states."""
    from task_compiler.bundle.reader import read_bundle

    b = read_bundle(_compile("door-open", door_pickle, "adroit", tmp_path / "out", shared_cache).bundle)
    rep = adroit.replay(adroit.read_dapg(door_pickle)[16])
    win = adroit.manipulation_window(rep)
    joints = b.manifest["robot"]["joints"]
    for i, n in enumerate(joints):
        v = rep.qpos[win.pregrasp, rep.joint_names.index(n)] if n in rep.joint_names else 0.0
        assert b.arrays["pregrasp_qpos"][i] == pytest.approx(v, abs=1e-12)
        assert b.arrays["hand_qpos"][0, i] == pytest.approx(v, abs=1e-12)
    # every 4th suite step is one control step (0.01 s -> 0.04 s): exact samples
    np.testing.assert_allclose(b.arrays["object_pos"][1], rep.object_pos[win.pregrasp + 4], atol=1e-9)


@pytest.mark.slow
@pytest.mark.parametrize(("task", "env", "robots"), [("spheremedium-relocate", "relocate", ("dhand", "dmanus")), ("hammer-strike", "hammer", ("adroit", "dmanus"))])
def test_synthetic_episodes_compile(task, env, robots, tmp_path, shared_cache):
    """SYNTHETIC hammer and relocate episodes (the real ones are not in ../shared)."""
    from task_compiler.bundle.reader import read_bundle

    data = write_dapg([synthetic_episode(env, seed=s) for s in range(2)], tmp_path / f"{env}-v0_demos.pickle")
    eps = adroit.read_episodes(data)
    assert [e.env for e in eps] == [env, env]
    for robot in robots:
        b = read_bundle(_compile(task, data, robot, tmp_path / "out", shared_cache).bundle)
        assert b.manifest["object"]["kind"] == "articulated"
        assert b.manifest["control"]["control_dt"] == pytest.approx(0.04)
        assert b.manifest["object"]["body"] == "dapg_Object"


def test_v1_bundles_stay_readable(tmp_path, sphere_bundle):
    """A schema-1 manifest (no object kind) reads as a free object, and the env runs on it."""
    import json
    import shutil

    from task_compiler.bundle.reader import read_bundle
    from task_compiler.runtime.env import TaskEnv

    b = tmp_path / "v1"
    shutil.copytree(sphere_bundle, b)
    m = json.loads((b / "manifest.json").read_text())
    m["schema_version"] = 1
    del m["object"]["kind"]
    (b / "manifest.json").write_text(json.dumps(m))
    (b / "manifest.sha256").unlink()  # v1 bundles have no manifest hash
    env = TaskEnv(read_bundle(b))
    assert env.object_kind == "free"
    obs, _ = env.reset(seed=0)
    assert np.all(np.isfinite(obs))


def test_malformed_demonstration_shapes_are_named(tmp_path):
    """A D4RL file with scalar actions and a GRAB-style track of the wrong width: one-line errors
    naming the dataset and its shape (not an internal error)."""
    import h5py

    from task_compiler.errors import TaskFileError
    from task_compiler.sources.adroit.readers import read_d4rl

    p = tmp_path / "bad.hdf5"
    with h5py.File(p, "w") as f:
        f["actions"] = np.float64(0.5)
        f["timeouts"] = np.array([False, True])
        f.create_group("infos")["qpos"] = np.zeros((2, 3))
    with pytest.raises(TaskFileError, match=r"dataset 'actions' has shape \(\), expected \(steps, nu\)") as e:
        read_d4rl(p)
    assert "bad.hdf5" in str(e.value) and "\n" not in str(e.value)
