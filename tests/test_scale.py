"""Scale-out (#15): sweeps of resumable runs on the local pool, a local Ray and submitit's
LocalExecutor; a killed run resumes from its checkpoint; compile-all on Ray writes the local
pool's bundles, each once, a killed worker's task retried."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from task_compiler.errors import TaskCompilerError
from task_compiler.launch import Local, make_launcher
from task_compiler.resolve import DataPaths
from task_compiler.train.sweep import RESULT, sweep

pytest.importorskip("stable_baselines3", reason="training needs the 'train' extra")
REPO = Path(__file__).resolve().parent.parent
SMALL = {"n_envs": 2, "checkpoint_every": 2048, "eval_episodes": 1}


def _results(out: Path) -> dict[tuple[str, int], dict]:
    return {(r["task"], r["seed"]): r for r in (json.loads(p.read_text()) for p in out.glob(f"runs/*/seed*/{RESULT}"))}


@pytest.mark.slow
def test_sweep_local_summary_and_relaunch(tmp_path, shared_cache):
    out = tmp_path / "sweep"
    res = sweep(["sphere-pass", "coffeecan-tilt"], None, 2, 4096, Local(2), out, shared_cache, DataPaths(), **SMALL)
    assert sorted((r["task"], r["seed"]) for r in res) == [("coffeecan-tilt", 0), ("coffeecan-tilt", 1), ("sphere-pass", 0), ("sphere-pass", 1)]
    assert all(r["steps"] == 4096 for r in res)
    from task_compiler.train.evaluate import evaluate

    for r in res:  # each row's figures are its own policy's evaluation
        ev = evaluate(r["bundle"], Path(r["folder"]) / "policy.zip", episodes=r["eval_episodes"], seed=r["seed"])
        assert (ev.success_mean, ev.err_mean) == (r["success"], r["error_m"])
    for f in ("summary.csv", "summary.md", "summary.png"):
        assert (out / f).stat().st_size > 0
    md = (out / "summary.md").read_text()
    assert "| sphere-pass | 2 | 4096 |" in md and "Table 4" in md
    before = {k: r["seconds"] for k, r in _results(out).items()}
    written = {p: p.stat().st_mtime_ns for p in out.glob("runs/*/seed*/**/*") if p.is_file()}
    again = sweep(["sphere-pass", "coffeecan-tilt"], None, 2, 4096, Local(2), out, shared_cache, DataPaths(), **SMALL)
    assert {(r["task"], r["seed"]): r["seconds"] for r in again} == before  # finished runs are skipped:
    assert {p: p.stat().st_mtime_ns for p in written} == written  # no policy, checkpoint or result rewritten
    longer = sweep(["sphere-pass"], None, 1, 8192, Local(2), out, shared_cache, DataPaths(), **SMALL)  # a relaunch with more steps
    assert longer[0]["steps"] == 8192 and longer[0]["resumed_from_steps"] >= 4096
    assert json.loads((out / "runs" / "sphere-pass" / "seed0" / "policy.json").read_text())["steps"] >= 8192


@pytest.mark.slow
def test_killed_sweep_resumes_its_run_from_a_checkpoint(tmp_path, shared_cache):
    out = tmp_path / "sweep"
    cmd = [sys.executable, "-m", "task_compiler.cli", "sweep", "--tasks", "sphere-pass", "--seeds", "1", "--steps", "8192", "--n-envs", "2"]
    cmd += ["--checkpoint-every", "2048", "--eval-episodes", "1", "--out", str(out), "--cache", str(shared_cache), "-j", "1"]
    env = {**os.environ, "TASK_COMPILER_PROGRESS": "0"}
    p = subprocess.Popen(cmd, cwd=REPO, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    ck = out / "runs" / "sphere-pass" / "seed0" / "checkpoints"
    deadline = time.time() + 600
    while time.time() < deadline and not list(ck.glob("ppo_*_steps.zip")):
        assert p.poll() is None, "the sweep ended before its first checkpoint"
        time.sleep(0.5)
    workers = [int(x) for x in subprocess.run(["pgrep", "-P", str(p.pid)], capture_output=True, text=True).stdout.split()]
    assert workers, "no worker process under the sweep driver"
    os.kill(p.pid, signal.SIGKILL)  # the driver alone, mid-training: its worker must not train on
    p.wait()

    def running(pid: int) -> bool:
        try:
            return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
        except OSError:
            return False

    gone = time.time() + 20
    while time.time() < gone and any(running(w) for w in workers):
        time.sleep(0.2)
    alive = [w for w in workers if running(w)]
    if alive:
        os.killpg(p.pid, signal.SIGKILL)
    assert not alive, f"sweep workers {alive} outlived their driver"
    assert not (ck.parent / RESULT).exists()
    res = sweep(["sphere-pass"], None, 1, 8192, Local(1), out, shared_cache, DataPaths(), **SMALL)
    assert res[0]["resumed_from_steps"] >= 2048 and res[0]["steps"] == 8192
    assert json.loads((ck.parent / "policy.json").read_text())["steps"] >= 8192


@pytest.mark.slow
def test_sweep_on_a_local_ray_and_on_submitit(tmp_path, shared_cache):
    pytest.importorskip("ray", reason="the 'scale' extra is not installed")
    pytest.importorskip("submitit", reason="the 'scale' extra is not installed")
    import ray

    try:  # one task, two seeds on two Ray workers (several tasks in one sweep: the local pool's test)
        res = sweep(["sphere-pass"], None, 2, 4096, make_launcher("ray", workers=2), tmp_path / "ray", shared_cache, DataPaths(), **SMALL)
    finally:
        ray.shutdown()
    assert sorted((r["task"], r["seed"]) for r in res) == [("sphere-pass", 0), ("sphere-pass", 1)]
    assert (tmp_path / "ray" / "summary.md").is_file()
    res2 = sweep(["sphere-pass"], None, 1, 4096, make_launcher("slurm-local", folder=tmp_path / "slurm"), tmp_path / "slurm", shared_cache, DataPaths(), **SMALL)
    assert res2[0]["seed"] == 0 and (tmp_path / "slurm" / "submitit").is_dir()
    # the same seed trains to the same policy wherever it runs
    assert res2[0]["success"] == next(r for r in res if r["seed"] == 0 and r["task"] == "sphere-pass")["success"]


@pytest.mark.slow
def test_compile_all_on_ray_writes_the_local_bundles_once_with_a_worker_killed(tmp_path, shared_cache):
    pytest.importorskip("ray", reason="the 'scale' extra is not installed")
    from task_compiler.bundle.reader import read_manifest
    from task_compiler.compile_all import compile_suite

    tasks = ["sphere-pass", "coffeecan-tilt", "crackerbox-lift"]
    keys = {}
    # one robot: a transfer onto another hand is one more stage in the same worker, nothing Ray-specific
    rows = compile_suite("tcdm30", "adroit", tmp_path / "local", shared_cache, jobs=2, tasks=tasks, progress=False)
    assert all(r.status in ("written", "up to date") for r in rows), rows
    for b in (tmp_path / "local").glob("*/*/v1"):
        keys[(b.parent.parent.name, b.parent.name)] = read_manifest(b)["build_key"]
    assert len(keys) == 3
    # Ray, in its own driver process: its first compile's worker is killed mid-task; Ray retries it
    code = (
        "import sys; from pathlib import Path; from task_compiler.compile_all import compile_suite; from task_compiler.launch import Ray\n"
        f"for robot in ('adroit',):\n"
        f"    rows = compile_suite('tcdm30', robot, Path({str(tmp_path / 'ray')!r}), Path({str(tmp_path / 'cold')!r}), tasks={tasks!r}, launcher=Ray(local_cpus=2), progress=False)\n"
        "    print([r.status for r in rows])\n"
    )
    p = subprocess.Popen([sys.executable, "-c", code], cwd=REPO, env={**os.environ, "TASK_COMPILER_PROGRESS": "0"}, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    killed, deadline = None, time.time() + 300
    while killed is None and time.time() < deadline and p.poll() is None:  # a cold cache: the compiles take seconds
        ps = subprocess.run(["pgrep", "-f", "ray::_one"], capture_output=True, text=True).stdout.split()
        if ps:
            time.sleep(1.0)
            killed = int(ps[0])
            os.kill(killed, signal.SIGKILL)
        time.sleep(0.2)
    log, _ = p.communicate(timeout=900)
    assert p.returncode == 0, log
    assert killed is not None, "no Ray worker seen to kill"
    assert log.count("'FAIL'") == 0, log
    for (task, robot), key in keys.items():
        versions = sorted((tmp_path / "ray" / task / robot).glob("v*"))
        assert [v.name for v in versions] == ["v1"], (task, robot, versions)  # written once
        assert read_manifest(versions[0])["build_key"] == key
    assert not list((tmp_path / "ray").rglob("*.tmp*"))  # no half-written bundle left


def test_launcher_without_its_extra_says_which_to_install(monkeypatch):
    import builtins

    real = builtins.__import__

    def no_ray(name, *a, **k):
        if name in ("ray", "submitit"):
            raise ImportError(name)
        return real(name, *a, **k)

    monkeypatch.setattr(builtins, "__import__", no_ray)
    with pytest.raises(TaskCompilerError, match=r"task-compiler\[scale\]"):
        make_launcher("ray")
    with pytest.raises(TaskCompilerError, match=r"task-compiler\[scale\]"):
        make_launcher("slurm")
    with pytest.raises(TaskCompilerError, match="local | ray | slurm"):
        make_launcher("kubernetes")


def _pid(_job) -> int:
    time.sleep(0.05)
    return os.getpid()


def _die(job) -> int:
    if job == "die":
        os._exit(3)
    return os.getpid()


def test_local_launcher_keeps_one_pool_and_recovers_from_a_dead_worker():
    from concurrent.futures.process import BrokenProcessPool

    with Local(2) as launcher:
        first = {pid for _, pid in launcher.run(_pid, list(range(6)))}
        second = {pid for _, pid in launcher.run(_pid, list(range(6)))}
        assert os.getpid() not in first and second <= first  # the same workers serve the next run
        with pytest.raises(BrokenProcessPool):
            list(launcher.run(_die, ["die", "ok"]))
        after = {pid for _, pid in launcher.run(_pid, list(range(4)))}
        assert after and not (after & first)  # a new pool
    assert launcher._pool is None
