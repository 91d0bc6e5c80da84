"""TCDM's dmanus_sim2real: the cracker box drawn anew at every reset, as the manifest states it."""

from __future__ import annotations

import numpy as np
import pytest


@pytest.fixture(scope="module")
def sim2real_bundle(tmp_path_factory, tcdm_tree, shared_cache):
    from task_compiler.pipeline import Cache, compile_task

    out = tmp_path_factory.mktemp("s2r")
    return compile_task(tcdm_tree / "trajectories" / "dmanus_sim2real.npz", None, out, Cache(shared_cache), tcdm_root=tcdm_tree).bundle


def test_manifest_states_tcdms_ranges(sim2real_bundle):
    from task_compiler.bundle.reader import read_bundle
    from task_compiler.sources.tcdm import SIM2REAL

    m = read_bundle(sim2real_bundle).manifest
    r = m["episode"]["randomization"]
    assert m["task_id"] == "dmanus-sim2real" and m["object"]["name"] == "crackerbox"
    assert r["kind"] == "tcdm_sim2real" and r["geom"].endswith("crackerbox_contact0")
    assert r["friction"] == [list(x) for x in SIM2REAL["friction"]] and r["half_width"] == [0.015, 0.033] and r["priority"] == 10


def test_draws_over_1000_resets(sim2real_bundle):
    """Every draw within its range, each mean within 4 standard errors of the range's middle, the
    model changed to the draw, and one seed giving one sequence."""
    from task_compiler.runtime.env import TaskEnv

    env = TaskEnv(sim2real_bundle)
    g = env.task_rand.geom
    draws = []
    for i in range(1000):
        _, info = env.reset(seed=0 if i == 0 else None)
        d = info["task_randomization"]
        draws.append(d["friction"] + [d["half_width"]])
        assert env.model.geom_size[g, 0] == d["half_width"] and env.model.geom_friction[g].tolist() == d["friction"]
        assert env.model.geom_priority[g] == 10
    x = np.array(draws)
    ranges = np.array([[0.3, 0.7], [0.0001, 0.005], [0.00001, 0.0002], [0.015, 0.033]])
    assert np.all(x >= ranges[:, 0]) and np.all(x <= ranges[:, 1])
    mid, sd = ranges.mean(axis=1), (ranges[:, 1] - ranges[:, 0]) / np.sqrt(12)
    assert np.all(np.abs(x.mean(axis=0) - mid) < 4 * sd / np.sqrt(len(x)))
    assert np.all(x.std(axis=0) > 0.9 * sd)
    again = TaskEnv(sim2real_bundle)
    first = again.reset(seed=0)[1]["task_randomization"]
    assert first["friction"] + [first["half_width"]] == draws[0]
    fixed = TaskEnv(sim2real_bundle, task_randomization=False)
    assert "task_randomization" not in fixed.reset(seed=0)[1]


def test_batched_env_draws_each_envs_box_as_taskenvs_do(sim2real_bundle):
    """Each batched env draws its box into its own model copy from its own RandomState: the same
    boxes, rewards and observations as N TaskEnvs seeded seed..seed+N-1, through resets; and the
    trainer runs the task on the batched env."""
    from task_compiler.runtime.vector import BatchedTaskEnv
    from tests.helpers import compare_batched

    assert compare_batched(sim2real_bundle, 3, 120, pregrasp="motion_planned", seed=4) >= 3
    vec = BatchedTaskEnv(sim2real_bundle, 3)
    vec.reset(seed=4)
    drawn = [s["half_width"] for s in vec.task_samples]
    assert len(set(drawn)) == 3  # three boxes, one per env
    g = vec.ref.task_rand.geom
    assert [float(m.geom_size[g, 0]) for m in vec.models] == drawn
    vec.close()
    pytest.importorskip("stable_baselines3")
    from task_compiler.train.ppo import make_vec_env

    venv = make_vec_env(str(sim2real_bundle), 2, 0, pregrasp="motion_planned")
    assert type(venv.venv).__name__ == "BatchedVecEnv"
    venv.close()


@pytest.mark.slow
def test_playback_replays_the_box_each_episode_drew(sim2real_bundle, tmp_path, capsys):
    pytest.importorskip("mink")
    from task_compiler.bundle.reader import read_bundle
    from task_compiler.cli import main
    from task_compiler.playback.run import playback

    b = read_bundle(sim2real_bundle)
    pb = playback(b, None, "franka", seed=1)
    d = pb.rollout.task_draw
    g = pb.composed.model.geom(d["geom"]).id
    assert pb.composed.model.geom_size[g, 0] == d["half_width"] and pb.composed.model.geom_friction[g].tolist() == d["friction"]
    assert main(["playback", str(sim2real_bundle), "hold", "--episodes", "2", "--out", str(tmp_path / "pb")]) == 0
    said = [line for line in capsys.readouterr().out.splitlines() if "the box drawn" in line]
    assert len(said) == 2 and said[0] != said[1]
    assert (tmp_path / "pb" / "episode1" / "trajectory.json").is_file()


def test_eval_holds_one_box_of_the_range(sim2real_bundle, sphere_bundle):
    """``evaluate(box=...)``: one box at every episode, whatever the seed (no draw), a narrow and a
    wide box ending apart; a box outside the range, or on a task without draws, is refused."""
    from task_compiler.errors import TaskCompilerError
    from task_compiler.train.evaluate import evaluate

    narrow = evaluate(sim2real_bundle, None, episodes=1, seed=0, box=(0.015, 0.5))
    again = evaluate(sim2real_bundle, None, episodes=1, seed=7, box=(0.015, 0.5))
    wide = evaluate(sim2real_bundle, None, episodes=1, seed=0, box=(0.033, 0.5))
    assert narrow.err_mean == again.err_mean and narrow.err_mean != wide.err_mean
    with pytest.raises(TaskCompilerError, match="outside the task's range 0.015..0.033"):
        evaluate(sim2real_bundle, None, episodes=1, box=(0.05, 0.5))
    with pytest.raises(TaskCompilerError, match="draws its box at every reset"):
        evaluate(sphere_bundle, None, episodes=1, box=(0.02, 0.5))
