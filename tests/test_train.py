"""PPO trainer smoke tests (tiny budgets), warm start, evaluation, resume, curves."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from task_compiler.errors import TaskCompilerError

pytest.importorskip("stable_baselines3")
pytest.importorskip("torch")

from task_compiler.cli import main  # noqa: E402
from task_compiler.runtime.env import TaskEnv  # noqa: E402
from task_compiler.train.evaluate import evaluate  # noqa: E402
from task_compiler.train.ppo import PPOConfig, TrainConfig, apply_warm_start, build_model, make_vec_env, train, warm_start_action  # noqa: E402


@pytest.fixture
def bundle(sphere_bundle):
    return sphere_bundle


@pytest.mark.slow
def test_fused_adam(bundle, tmp_path):
    cfg = TrainConfig(bundle=str(bundle), steps=128, out=str(tmp_path), n_envs=2, vec_env="batched", progress=False)
    opt = build_model(cfg, make_vec_env(str(bundle), 2, 0), None).policy.optimizer
    assert opt.defaults["fused"] and opt.defaults["eps"] == 1e-5  # SB3's eps kept


def test_warm_start_mean_holds_and_closes_the_pregrasp(bundle):
    env = TaskEnv(bundle)
    warm = warm_start_action(env)
    zero = env.zero_action()
    assert warm[1] == pytest.approx(min(1.0, zero[1] + 0.2), abs=1e-6)
    assert np.allclose(warm[6:], np.clip(zero[6:] + 0.2, -1, 1), atol=1e-6)
    assert np.allclose(warm[[0, 2, 3, 4, 5]], zero[[0, 2, 3, 4, 5]], atol=1e-6)
    cfg = TrainConfig(bundle=str(bundle), steps=0, n_envs=1)
    vec = make_vec_env(str(bundle), 1, 0)
    model = build_model(cfg, vec, None)
    apply_warm_start(model, warm)
    obs, _ = env.reset(seed=0)
    mean, _ = model.predict(obs, deterministic=True)
    assert np.max(np.abs(mean - warm)) < 0.05  # the untrained policy's mean is the warm start
    std = np.exp(model.policy.log_std.detach().numpy())
    assert np.allclose(std, np.exp(-1.6))
    p = model.policy
    assert [m.out_features for m in p.mlp_extractor.policy_net if hasattr(m, "out_features")] == [256, 128]
    assert model.gamma == 0.95 and model.gae_lambda == 0.95 and model.n_epochs == 5 and model.batch_size == 256
    assert model.ent_coef == 0.001 and model.vf_coef == 0.5 and model.n_steps == 4096
    vec.close()


def test_model_without_tensorboard_leaves_no_temporary_folder(bundle, tmp_path, monkeypatch):
    import tempfile

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))  # SB3's default logger folder goes under gettempdir()
    monkeypatch.delenv("SB3_LOGDIR", raising=False)
    cfg = TrainConfig(bundle=str(bundle), steps=64, n_envs=1, ppo=PPOConfig(steps_per_iteration=64, batch_size=64, n_epochs=1))
    vec = make_vec_env(str(bundle), 1, 0)
    build_model(cfg, vec, None).learn(64)
    vec.close()
    assert not list(tmp_path.glob("SB3-*"))


@pytest.mark.slow
def test_ppo_smoke_train_eval_resume_plot(bundle, tmp_path, capsys):
    out = tmp_path / "run"
    ppo = PPOConfig(steps_per_iteration=1024, batch_size=256)
    cfg = TrainConfig(bundle=str(bundle), steps=2048, seed=1, out=str(out), n_envs=2, eval_every=1024, eval_episodes=1, checkpoint_every=1024, progress=False, ppo=ppo)
    policy = train(cfg)
    assert policy.is_file()
    info = json.loads((out / "policy.json").read_text())
    assert info["steps"] == 2048 and info["bundle"]["build_key"] and info["versions"]["stable-baselines3"]
    assert (out / "checkpoints" / "ppo_1024_steps.zip").is_file() and (out / "checkpoints" / "ppo_1024_steps.json").is_file()
    assert list((out / "tb").rglob("events.out.tfevents.*"))
    from task_compiler.train.plot import read_scalars

    tb = read_scalars(out)
    assert {"env/step_obj_err", "env/lift_frac", "env/step_reward", "env/obj_success"} <= set(tb)  # the reward's terms over training
    # one point per rollout (2 of 1024 steps); lift_frac is the share of that rollout's 1024 env
    # steps paid the lift bonus, so a multiple of 1/1024; the object is never exactly on its track
    steps_logged, lift = tb["env/lift_frac"]
    assert list(steps_logged) == [1024, 2048] and all(abs(v * 1024 - round(v * 1024)) < 1e-6 for v in lift)
    assert all(v > 0 for v in tb["env/step_obj_err"][1])
    res = evaluate(bundle, policy, episodes=2)
    assert 0.0 <= res.success_mean <= 1.0 and res.length_mean > 0
    from task_compiler.train.evaluate import start_mode

    assert start_mode(bundle, policy) == info["config"]["pregrasp"] and start_mode(bundle, policy, "initialized") == "initialized"
    ck = out / "checkpoints"
    assert (ck / "ppo_2048_steps.zip").is_file() and json.loads((ck / "latest.json").read_text())["checkpoint"] == "ppo_2048_steps.zip"  # at exit
    assert not list(ck.glob(".*.tmp*"))
    # damaged: latest.json truncated and the newest zip cut short -> the previous checkpoint, said in a line
    (ck / "latest.json").write_text('{"bundle": ')
    z = (ck / "ppo_2048_steps.zip").read_bytes()
    (ck / "ppo_2048_steps.zip").write_bytes(z[: len(z) // 3])
    capsys.readouterr()
    # resume continues from the newest checkpoint that loads to the new total
    cfg2 = TrainConfig(**{**cfg.__dict__, "steps": 3072, "resume": True})
    train(cfg2)
    err = capsys.readouterr().err
    assert "latest.json is damaged" in err and "ppo_2048_steps.zip does not load" in err
    assert json.loads((out / "policy.json").read_text())["steps"] == 3072
    # --resume with nothing to resume from says so
    with pytest.raises(TaskCompilerError, match="no checkpoint"):
        train(TrainConfig(**{**cfg.__dict__, "out": str(tmp_path / "empty"), "resume": True}))
    assert main(["plot", str(out), "--png", str(tmp_path / "c.png")]) == 0
    assert (tmp_path / "c.png").stat().st_size > 1000
    assert main(["eval", str(bundle), str(policy), "--episodes", "1"]) == 0
    assert "obj_success" in capsys.readouterr().out


def test_train_refuses_missing_baseline_array(bundle, tmp_path, capsys):
    assert main(["train", str(bundle), "--steps", "10", "--baseline", "deepmimic", "--out", str(tmp_path / "x")]) == 2
    assert "lacks array 'hand_qpos' needed by deepmimic" in capsys.readouterr().err


def test_eval_hold_policy_cli(bundle, capsys):
    assert main(["eval", str(bundle), "hold", "--episodes", "2"]) == 0
    assert "2 episodes: obj_success" in capsys.readouterr().out


@pytest.mark.slow
def test_ppo_4096_steps_on_the_batched_env(bundle, tmp_path, capsys):
    """The default trainer: SB3's PPO on the batched env (8 simulations in this process)."""
    from stable_baselines3.common.vec_env import VecMonitor

    from task_compiler.train.vecenv import BatchedVecEnv

    out = tmp_path / "run"
    cfg = TrainConfig(bundle=str(bundle), steps=4096, seed=0, out=str(out), n_envs=8, eval_every=4096, eval_episodes=2, checkpoint_every=4096, progress=False)
    assert cfg.vec_env == "batched" and cfg.pregrasp == "auto"
    venv = make_vec_env(str(bundle), 8, 0)
    assert isinstance(venv, VecMonitor) and isinstance(venv.venv, BatchedVecEnv)
    # a method the batched env defines runs once there for every env; another is the shared env's
    calls = []
    venv.venv.env.scale_wrist_limits = lambda k: calls.append(k)
    assert venv.env_method("scale_wrist_limits", 2.0) == [None] * 8 and calls == [2.0]
    venv.venv.env.ref.zero_action = lambda: calls.append("ref")
    assert len(venv.env_method("zero_action", indices=[0, 1])) == 2 and calls == [2.0, "ref", "ref"]
    venv.close()
    policy = train(cfg)
    info = json.loads((out / "policy.json").read_text())
    assert policy.is_file() and info["steps"] == 4096 and info["config"]["pregrasp"] == "initialized"  # the fixture has no approach
    assert "physics errors" in capsys.readouterr().err


def test_preset_and_overrides_parse_or_name_the_fix():
    from task_compiler.train.ppo import PRESETS, ppo_config

    assert ppo_config() == PRESETS["pgdm"] == PPOConfig()
    c = ppo_config("pgdm", {"learning_rate": "3e-4", "normalize_obs": "true", "net_arch": "400,300", "steps_per_iteration": "4080"})
    assert (c.learning_rate, c.normalize_obs, c.net_arch, c.steps_per_iteration, c.gamma) == (3e-4, True, (400, 300), 4080, 0.95)
    for bad, says in (({"learning_rat": "1"}, "unknown"), ({"normalize_obs": "maybe"}, "not a bool"), ({"batch_size": "1.5"}, "not a int")):
        with pytest.raises(TaskCompilerError, match=says):
            ppo_config("pgdm", bad)
    with pytest.raises(TaskCompilerError, match="preset 'fastest' unknown"):
        ppo_config("fastest")
    fast = ppo_config("fast")
    assert (fast.n_envs, fast.steps_per_iteration, fast.batch_size, fast.net_arch) == (20, 4080, 255, (400, 300))
    assert fast.normalize_obs and fast.state_dependent_std and fast.learning_rate == 3e-4 and fast.adaptive_kl == 0.5
    assert TrainConfig(bundle="b", steps=1, ppo=fast).n_envs == 20 and TrainConfig(bundle="b", steps=1).n_envs == 32
    assert TrainConfig(bundle="b", steps=1, n_envs=4, ppo=fast).n_envs == 4


@pytest.mark.slow
def test_ctrl_c_stops_training_and_says_what_is_kept(bundle, tmp_path):
    """SIGINT (Ctrl-C) ends a run at once with exit 130, naming the checkpoint it keeps."""
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "task_compiler.cli", "train", str(bundle), "--steps", "10000000", "--out", str(out), "--n-envs", "2"]
    cmd += ["--checkpoint-every", "256", "--set", "steps_per_iteration=256", "--set", "batch_size=64"]
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        for _ in range(600):  # a checkpoint written: the run is in its loop
            if list((out / "checkpoints").glob("ppo_*_steps.zip")) or p.poll() is not None:
                break
            time.sleep(0.2)
        assert p.poll() is None, p.stderr.read()
        p.send_signal(signal.SIGINT)
        _, err = p.communicate(timeout=60)
    finally:
        p.kill()
    assert p.returncode == 130
    assert "interrupted:" in err and "keeps its checkpoint at" in err and "--resume" in err


def test_observation_normalisation_lives_in_the_policy(bundle, tmp_path):
    """normalize_obs: the statistics are the policy's buffers: constant within a rollout, updated
    from the rollout just trained on (their mean is that rollout's observation mean), saved and
    loaded with the weights, and applied by predict."""
    from stable_baselines3 import PPO

    from task_compiler.train.policies import ObsNormUpdate, RunningObsNorm

    ppo = PPOConfig(steps_per_iteration=64, batch_size=64, n_epochs=1, normalize_obs=True)
    cfg = TrainConfig(bundle=str(bundle), steps=128, n_envs=2, ppo=ppo)
    vec = make_vec_env(str(bundle), 2, 0)
    model = build_model(cfg, vec, None)
    norm = model.policy.features_extractor
    assert isinstance(norm, RunningObsNorm) and float(norm.mean.abs().max()) == 0.0
    seen = {}

    class Grab(ObsNormUpdate):
        def _on_rollout_end(self) -> None:
            seen.setdefault("first", self.model.rollout_buffer.observations.reshape(-1, norm.mean.numel()).copy())
            seen.setdefault("mean_while_first", norm.mean.clone())
            super()._on_rollout_end()

    model.learn(128, callback=Grab())  # two rollouts: the second starts with the first's statistics
    first = seen["first"]
    assert float(seen["mean_while_first"].abs().max()) == 0.0  # unchanged until the rollout was trained on
    assert np.allclose(norm.mean.numpy(), first.mean(0), atol=1e-5 * (1 + np.abs(first.mean(0))).max())
    n, m0 = len(first), 1e-4  # the prior: mean 0, variance 1, weight 1e-4 (as SB3's RunningMeanStd)
    expect = (m0 * 1.0 + n * first.var(0) + first.mean(0) ** 2 * m0 * n / (n + m0)) / (n + m0)
    assert np.allclose(norm.var.numpy(), expect, rtol=1e-4, atol=1e-9)
    model.save(tmp_path / "p.zip")
    loaded = PPO.load(tmp_path / "p.zip", device="cpu")
    assert np.array_equal(loaded.policy.features_extractor.mean.numpy(), norm.mean.numpy())
    obs = first[:3]
    a, _ = model.predict(obs, deterministic=True)
    b, _ = loaded.predict(obs, deterministic=True)
    assert np.array_equal(a, b)
    loaded.policy.features_extractor.mean.zero_()  # the statistics change what the policy does
    c, _ = loaded.predict(obs, deterministic=True)
    assert not np.allclose(a, c)
    vec.close()


@pytest.mark.slow
def test_reward_scaling_is_sb3s_vecnormalize_and_lives_in_the_policy(bundle, tmp_path):
    """normalize_reward: the rewards PPO sees are SB3's VecNormalize(norm_obs=False,
    norm_reward=True) rewards on the same stream, episode ends included; the logged step reward
    stays the env's; the return statistics are the policy's buffers, saved in its checkpoints and
    continued by a resume; the policy file knows the setting from its weights."""
    from stable_baselines3.common.vec_env import VecNormalize

    from task_compiler.train import policy_file
    from task_compiler.train.policies import ReturnScale, RunningReturnVar

    gamma = 0.95
    a, b = make_vec_env(str(bundle), 3, 0), make_vec_env(str(bundle), 3, 0)
    ours, sb3 = ReturnScale(a, gamma), VecNormalize(b, norm_obs=False, norm_reward=True, gamma=gamma)
    ours.bind(RunningReturnVar())
    ours.reset(), sb3.reset()
    rng = np.random.default_rng(0)
    ends = 0
    for _ in range(150):
        act = rng.uniform(-1, 1, (3,) + a.action_space.shape).astype(np.float32)
        _, r1, d1, i1 = ours.step(act)
        _, r2, d2, _ = sb3.step(act)
        assert np.array_equal(d1, d2)
        np.testing.assert_allclose(r1, r2, rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose([i["raw_reward"] for i in i1], sb3.get_original_reward(), rtol=1e-6)
        ends += int(d1.sum())
    assert ends >= 1 and abs(float(ours.stats.var) - float(sb3.ret_rms.var)) <= 1e-6 * float(sb3.ret_rms.var)
    assert not np.allclose(r1, sb3.get_original_reward())  # the scale is not 1
    ours.close(), sb3.close()

    ppo = PPOConfig(steps_per_iteration=64, batch_size=64, n_epochs=1, normalize_reward=True)
    out = tmp_path / "run"
    train(TrainConfig(bundle=str(bundle), steps=128, n_envs=2, ppo=ppo, out=str(out), progress=False, checkpoint_every=64))
    state = policy_file.read(out / "policy.zip")[2]
    count = float(state["return_scale.count"])
    assert count > 100 and float(state["return_scale.var"]) != 1.0  # 128 steps of 2 envs' returns
    assert policy_file.ppo_settings(state).normalize_reward and not policy_file.ppo_settings({}).normalize_reward
    train(TrainConfig(bundle=str(bundle), steps=256, n_envs=2, ppo=ppo, out=str(out), progress=False, checkpoint_every=64, resume=True))
    after = policy_file.read(out / "policy.zip")[2]
    assert float(after["return_scale.count"]) > count + 100  # continued, not started anew
    assert evaluate(bundle, out / "policy.zip", episodes=1).episodes == 1


def test_state_dependent_std_starts_at_pgdms_noise_and_the_warm_start(bundle):
    """state_dependent_std: the action layer outputs mean and log std; at initialisation the std is
    exp(log_std_init) (the layer's 0.01 gain keeps its output near 0) and the mean is the warm start."""
    import torch

    env = TaskEnv(bundle)
    warm = warm_start_action(env)
    cfg = TrainConfig(bundle=str(bundle), steps=0, n_envs=1, ppo=PPOConfig(state_dependent_std=True))
    vec = make_vec_env(str(bundle), 1, 0)
    model = build_model(cfg, vec, None)
    apply_warm_start(model, warm)
    n = len(warm)
    assert model.policy.action_net.out_features == 2 * n
    obs, _ = env.reset(seed=0)
    mean, _ = model.predict(obs, deterministic=True)
    assert np.max(np.abs(mean - warm)) < 0.05
    dist = model.policy.get_distribution(torch.as_tensor(obs[None], dtype=torch.float32)).distribution
    std = dist.stddev.detach().numpy()[0]
    assert std.shape == (n,) and np.allclose(std, np.exp(-1.6), rtol=0.1) and np.ptp(std) > 0  # state-dependent, near PGDM's start
    vec.close()


def test_a_finished_run_is_never_trained_over_silently(bundle, tmp_path, capsys):
    """train into a folder holding a run: refused without --resume or --overwrite (nothing touched);
    --overwrite starts anew; counts that are not positive are one-line errors (exit 2)."""
    out = tmp_path / "run"
    out.mkdir()
    (out / "policy.zip").write_bytes(b"trained")
    (out / "checkpoints").mkdir()
    args = ["train", str(bundle), "--out", str(out), "--n-envs", "2", "--steps", "64", "--eval-every", "64", "--checkpoint-every", "64"]
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert "holds a run" in err and "--resume" in err and "--overwrite" in err and "\n" not in err
    assert (out / "policy.zip").read_bytes() == b"trained"
    for bad in (["--steps", "0"], ["--steps", "-5"], ["--eval-every", "0"], ["--episodes", "0"]):
        cmd = ["eval", str(bundle), "hold", *bad] if bad[0] == "--episodes" else args + bad
        with pytest.raises(SystemExit) as e:
            main(cmd)
        assert e.value.code == 2
        err = capsys.readouterr().err.strip()
        assert "must be at least 1" in err and "\n" not in err
    with pytest.raises(TaskCompilerError, match="at least 1 environment step"):
        train(TrainConfig(bundle=str(bundle), steps=0, out=str(tmp_path / "x"), n_envs=2))
    assert main(args + ["--overwrite", "--set", "steps_per_iteration=64", "--set", "batch_size=64"]) == 0
    assert (out / "policy.zip").read_bytes() != b"trained" and json.loads((out / "policy.json").read_text())["steps"] == 64


@pytest.mark.slow
def test_loading_a_policy_runs_no_code_from_it(bundle, tmp_path, capsys):
    """A policy zip whose pickled fields would run a command (as SB3's own loader shows) is loaded
    for eval and for --resume with them never unpickled: the command does not run, the odd field
    is named, and the weights are the zip's."""
    import base64
    import zipfile

    import cloudpickle
    import torch
    from stable_baselines3 import PPO

    from task_compiler.train import policy_file

    marker = tmp_path / "ran"

    class Payload:
        def __reduce__(self):
            return (os.system, (f"touch {marker}",))

    out = tmp_path / "run"
    ppo = PPOConfig(steps_per_iteration=64, batch_size=64, n_epochs=1)
    cfg = TrainConfig(bundle=str(bundle), steps=64, out=str(out), n_envs=2, eval_every=64, eval_episodes=1, checkpoint_every=64, progress=False, ppo=ppo)
    train(cfg)
    good = out / "policy.zip"
    evil = tmp_path / "evil" / "policy.zip"
    evil.parent.mkdir()
    blob = {"policy_class": None, "evil": None}
    with zipfile.ZipFile(good) as src, zipfile.ZipFile(evil, "w") as dst:
        for item in src.infolist():
            data = src.read(item.filename)
            if item.filename == "data":
                d = json.loads(data)
                for k in blob:
                    d[k] = {":type:": "<class 'Payload'>", ":serialized:": base64.b64encode(cloudpickle.dumps(Payload())).decode()}
                data = json.dumps(d).encode()
            dst.writestr(item, data)
    (evil.parent / "policy.json").write_text((out / "policy.json").read_text())
    try:  # SB3's own loader unpickles the payload, which runs it (then fails on what it returned)
        PPO.load(evil, device="cpu")
    except Exception:  # noqa: BLE001 - how it fails afterwards does not matter here
        pass
    assert marker.exists()
    marker.unlink()
    res = evaluate(bundle, evil, episodes=1)
    assert not marker.exists() and res.length_mean > 0
    assert "pickled fields evil ignored" in capsys.readouterr().err
    model = policy_file.load(evil, TaskEnv(bundle))
    ref = policy_file.load(good, TaskEnv(bundle))
    for (k, a), (_, b) in zip(model.policy.state_dict().items(), ref.policy.state_dict().items(), strict=True):
        assert torch.equal(a, b), k
    assert not marker.exists()
    # --resume reads the checkpoint the same way
    ck = out / "checkpoints" / "ppo_64_steps.zip"
    ck.write_bytes(evil.read_bytes())
    train(TrainConfig(**{**cfg.__dict__, "steps": 128, "resume": True}))
    assert not marker.exists() and json.loads((out / "policy.json").read_text())["steps"] == 128


@pytest.mark.slow
def test_checkpoints_hold_their_last_update_and_resume_keeps_the_start(bundle, tmp_path, monkeypatch):
    """A mid-run checkpoint is taken once the rollouts it counts have been trained on; a resume
    keeps the run's start mode (and refuses another one asked for); a full disk while saving
    leaves the previous policy and no temporary file."""
    import errno

    from task_compiler.train import policy_file

    out = tmp_path / "run"
    ppo = PPOConfig(steps_per_iteration=64, batch_size=64, n_epochs=2)
    cfg = TrainConfig(bundle=str(bundle), steps=192, out=str(out), n_envs=2, pregrasp="initialized", eval_every=10**6, eval_episodes=1, checkpoint_every=64, progress=False, ppo=ppo)
    train(cfg)
    for steps in (64, 128):
        plain, *_ = policy_file.read(out / "checkpoints" / f"ppo_{steps}_steps.zip")
        assert plain["num_timesteps"] == steps and plain["_n_updates"] == 2 * steps // 64  # n_epochs per rollout, all of them
    with pytest.raises(TaskCompilerError, match="trained from initialized starts, --pregrasp says motion_planned"):
        train(TrainConfig(**{**cfg.__dict__, "steps": 256, "resume": True, "pregrasp": "motion_planned"}))
    resumed = TrainConfig(**{**cfg.__dict__, "steps": 256, "resume": True, "pregrasp": "auto"})
    train(resumed)
    assert resumed.pregrasp == "initialized" and json.loads((out / "policy.json").read_text())["config"]["pregrasp"] == "initialized"
    before = (out / "policy.zip").read_bytes()
    from stable_baselines3 import PPO

    def full(self, path, *a, **k):
        with open(path, "wb") as f:
            f.write(b"half")
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(PPO, "save", full)
    with pytest.raises(TaskCompilerError, match="disk is full"):
        train(TrainConfig(**{**cfg.__dict__, "steps": 320, "resume": True, "pregrasp": "auto"}))
    assert (out / "policy.zip").read_bytes() == before and not list(out.rglob(".*.tmp*"))


@pytest.mark.slow
def test_one_run_per_folder_at_a_time(bundle, tmp_path):
    """A run folder another train (or sweep) holds is refused in one line; free again once it ends."""
    import fcntl

    out = tmp_path / "run"
    out.mkdir()
    cfg = TrainConfig(
        bundle=str(bundle), steps=64, out=str(out), n_envs=2, eval_every=10**6, eval_episodes=1, checkpoint_every=64, progress=False, ppo=PPOConfig(steps_per_iteration=64, batch_size=64, n_epochs=1)
    )
    with open(out / ".lock", "a+") as other:
        fcntl.flock(other, fcntl.LOCK_EX | fcntl.LOCK_NB)
        with pytest.raises(TaskCompilerError, match="in use by another train or sweep") as e:
            train(cfg)
        assert "\n" not in str(e.value) and not (out / "policy.zip").exists()
    train(cfg)
    assert (out / "policy.zip").is_file()


@pytest.mark.slow
def test_a_resume_from_another_folder_logs_into_the_run(bundle, tmp_path, monkeypatch):
    """A run started with a relative --out, resumed from elsewhere: every TensorBoard file stays
    under the run folder's tb/."""
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir()
    b.mkdir()
    ppo = PPOConfig(steps_per_iteration=64, batch_size=64, n_epochs=1)
    monkeypatch.chdir(a)
    cfg = TrainConfig(bundle=str(bundle), steps=64, out="run", n_envs=2, eval_every=10**6, eval_episodes=1, checkpoint_every=64, progress=False, ppo=ppo)
    train(cfg)
    monkeypatch.chdir(b)
    train(TrainConfig(**{**cfg.__dict__, "out": str(a / "run"), "steps": 128, "resume": True}))
    events = list(tmp_path.rglob("events.out.tfevents.*"))
    assert len(events) >= 2 and all((a / "run" / "tb") in e.parents for e in events)


@pytest.mark.slow
def test_a_policy_evaluated_on_another_task_is_said(bundle, tmp_path, capsys, shared_cache):
    """The policy's JSON names the task it was trained on; evaluating it on another one warns."""
    from task_compiler.pipeline import Cache, compile_task
    from tests.conftest import RAW_DATA

    out = tmp_path / "run"
    train(
        TrainConfig(
            bundle=str(bundle),
            steps=64,
            out=str(out),
            n_envs=2,
            eval_every=10**6,
            eval_episodes=1,
            checkpoint_every=64,
            progress=False,
            ppo=PPOConfig(steps_per_iteration=64, batch_size=64, n_epochs=1),
        )
    )
    other = compile_task(RAW_DATA / "tasks" / "crackerbox-lift.toml", None, tmp_path / "out", Cache(shared_cache)).bundle
    capsys.readouterr()
    evaluate(other, out / "policy.zip", episodes=1)
    err = capsys.readouterr().err
    assert "was trained on test-sphere / adroit, evaluated here on crackerbox-lift / adroit" in err
    evaluate(bundle, out / "policy.zip", episodes=1)
    assert "trained on" not in capsys.readouterr().err


def test_target_kl_reaches_sb3(bundle):
    from task_compiler.train.ppo import ppo_config

    env = make_vec_env(str(bundle), 1, 0, pregrasp="initialized")
    try:
        on = build_model(TrainConfig(bundle=str(bundle), steps=1, n_envs=1, ppo=ppo_config("pgdm", {"target_kl": "0.02", "steps_per_iteration": "64", "batch_size": "64"})), env, None)
        off = build_model(TrainConfig(bundle=str(bundle), steps=1, n_envs=1, ppo=ppo_config("pgdm", {"steps_per_iteration": "64", "batch_size": "64"})), env, None)
    finally:
        env.close()
    assert on.target_kl == 0.02 and off.target_kl is None


@pytest.mark.slow
@pytest.mark.parametrize("target, factor", [(1e-12, 1 / 1.5), (1e6, 1.5)])
def test_adaptive_kl_moves_the_rate_per_update_and_a_resume_keeps_it(bundle, tmp_path, target, factor):
    """An update whose mean KL is past twice the target divides the rate by 1.5, one below half
    multiplies it; the rate reached is in the checkpoint, so a resume continues from it."""
    from task_compiler.train.ppo import ADAPT_BOUNDS, CHECKPOINTS, ppo_config

    ppo = ppo_config("pgdm", {"adaptive_kl": str(target), "steps_per_iteration": "64", "batch_size": "32", "n_epochs": "3", "learning_rate": "1e-4"})
    out = tmp_path / "run"
    cfg = TrainConfig(bundle=str(bundle), steps=128, out=str(out), n_envs=1, vec_env="batched", progress=False, eval_every=10**9, checkpoint_every=64, ppo=ppo)
    train(cfg)
    from task_compiler.train import policy_file

    model = policy_file.load(out / "policy.zip", TaskEnv(bundle), ppo=ppo, n_envs=1)
    assert type(model).__name__ == "AdaptiveKLPPO" and model.target_kl == pytest.approx(2 * target)
    lr = model.policy.optimizer.param_groups[0]["lr"]
    assert lr == pytest.approx(np.clip(1e-4 * factor**2, *ADAPT_BOUNDS))  # two updates
    train(TrainConfig(bundle=str(bundle), steps=192, out=str(out), n_envs=1, vec_env="batched", progress=False, eval_every=10**9, checkpoint_every=64, resume=True, ppo=ppo))
    resumed = policy_file.load(out / "policy.zip", TaskEnv(bundle), ppo=ppo, n_envs=1)
    assert resumed.policy.optimizer.param_groups[0]["lr"] == pytest.approx(np.clip(1e-4 * factor**3, *ADAPT_BOUNDS))
    assert (out / CHECKPOINTS).is_dir()


def _torch_in_a_child(q) -> None:
    """torch in a forked child, first as it is, then inside an update's thread block."""
    import torch

    from task_compiler.train.ppo import update_threads

    a = torch.randn(256, 256)
    (a @ a).tanh().sum()
    with update_threads():
        inside = torch.get_num_threads()
        (a @ a).tanh().sum()
    q.put(inside)


def test_the_update_takes_every_core_and_a_later_fork_runs_torch(bundle, monkeypatch):
    """The PPO update runs on every core, the rollouts and everything after it on one torch
    thread, so a process forked after training (the local launcher's workers, the planner's
    pool) runs torch, and its own updates on one thread, instead of hanging or dying in libgomp."""
    import multiprocessing

    import torch
    from stable_baselines3 import PPO

    seen = []
    original = PPO.train

    def spy(self):
        seen.append(torch.get_num_threads())
        original(self)

    monkeypatch.setattr(PPO, "train", spy)
    env = make_vec_env(str(bundle), 2, 0, pregrasp="initialized")
    try:
        model = build_model(TrainConfig(bundle=str(bundle), steps=64, n_envs=2, ppo=PPOConfig(steps_per_iteration=64, batch_size=64, n_epochs=1)), env, None)
        torch.set_num_threads(1)
        model.learn(total_timesteps=64)
    finally:
        env.close()
    assert seen == [max(1, os.cpu_count() or 1)] and torch.get_num_threads() == 1
    ctx = multiprocessing.get_context("fork")
    q = ctx.Queue()
    p = ctx.Process(target=_torch_in_a_child, args=(q,))
    p.start()
    p.join(60)
    hung = p.is_alive()
    if hung:
        p.kill()
    assert not hung and p.exitcode == 0 and q.get(timeout=5) == 1


def test_a_run_starts_from_another_policy_and_refuses_one_for_another_robot(bundle, tmp_path):
    """--init-policy: the new run starts at step 0 from the policy's weights, observation
    statistics and optimiser state (no warm start over them); a policy for another number of
    actuators is refused in one line naming the file."""
    import gymnasium as gym
    import torch
    from stable_baselines3.common.vec_env import DummyVecEnv

    from task_compiler.train import policy_file
    from task_compiler.train.ppo import init_from

    ppo = PPOConfig(steps_per_iteration=64, batch_size=64, n_epochs=1, normalize_obs=True, state_dependent_std=True)
    common = dict(bundle=str(bundle), n_envs=2, pregrasp="initialized", eval_every=10**6, eval_episodes=1, checkpoint_every=64, progress=False, ppo=ppo)
    src = train(TrainConfig(steps=128, out=str(tmp_path / "a"), **common))  # the statistics take in the first rollout at the second's start
    _, _, weights, _ = policy_file.read(src)
    cfg = TrainConfig(steps=128, out=str(tmp_path / "b"), init_policy=str(src), **common)
    env = make_vec_env(str(bundle), 2, 0, pregrasp="initialized")
    model = init_from(cfg, env, None)
    state = model.policy.state_dict()
    assert model.num_timesteps == 0 and all(torch.equal(state[k], v) for k, v in weights.items())
    assert float(weights["features_extractor.count"]) >= 64  # statistics carried, not a fresh normaliser's
    fresh = build_model(cfg, env, None).policy.state_dict()
    assert not torch.equal(fresh["action_net.weight"], weights["action_net.weight"])
    train(cfg)
    info = json.loads((tmp_path / "b" / "policy.json").read_text())
    assert info["steps"] == 128 and info["config"]["init_policy"] == str(src)

    class OneMore(gym.Env):
        observation_space = env.observation_space
        action_space = gym.spaces.Box(-1, 1, (env.action_space.shape[0] + 1,), np.float32)

    with pytest.raises(TaskCompilerError, match=f"policy drives {env.action_space.shape[0]} actuators, the bundle has {env.action_space.shape[0] + 1}"):
        policy_file.load(src, DummyVecEnv([OneMore]))
