"""TaskEnv throughput vs the raw physics ceiling on the same compiled scene, single-threaded.

    python bench/bench_env.py [BUNDLE] [--steps 3000]
    python bench/bench_env.py --tcdm banana_pass1,duck_lift,dhand_cup,dmanus_crackerbox

Raw: mj_step x substeps with a fixed ctrl (no observation, reward or bookkeeping).
Env: TaskEnv.step with the hold-the-pre-grasp action, resetting at episode ends.
--tcdm: each TCDM task file compiled in the TCDM profile, and the original TCDM env (dm_control,
from TCDM_ROOT) stepped with the same action beside TaskEnv and raw mj_step on the same model.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import mujoco
import numpy as np
from _common import REPO, Results

from task_compiler.runtime.env import TaskEnv


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("bundle", nargs="?", help="a bundle folder (default: compile the embedded sphere-pass)")
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--tcdm", help="comma-separated TCDM task file stems: TaskEnv vs the original env vs raw mj_step")
    ap.add_argument("--fidelity", default="tcdm", choices=("tcdm", "compiler"), help="with --tcdm: the profile the files are compiled in")
    args = ap.parse_args()
    if args.tcdm:
        return tcdm_side_by_side(args.tcdm.split(","), args.steps, args.repeat, args.fidelity)
    if args.bundle is None:
        from task_compiler.paths import cache_dir
        from task_compiler.pipeline import Cache, compile_task

        args.bundle = compile_task(REPO / "raw_data" / "tasks" / "sphere-pass.toml", None, REPO / "compiled_tasks", Cache(cache_dir())).bundle
    env = TaskEnv(args.bundle)
    model, substeps = env.model, env.substeps
    raw_rates, env_rates = [], []
    for _ in range(args.repeat):
        data = mujoco.MjData(model)
        mujoco.mj_resetDataKeyframe(model, data, model.key("pregrasp").id)
        t0 = time.perf_counter()
        for _ in range(args.steps):
            mujoco.mj_step(model, data, nstep=substeps)
        raw_rates.append(args.steps / (time.perf_counter() - t0))

        env.reset(seed=0)
        a = env.zero_action()
        t0 = time.perf_counter()
        for _ in range(args.steps):
            _, _, term, trunc, _ = env.step(a)
            if term or trunc:
                env.reset()
        env_rates.append(args.steps / (time.perf_counter() - t0))
    raw, envr = float(np.median(raw_rates)), float(np.median(env_rates))
    print(f"bundle {env.bundle.task_id}/{env.bundle.robot}, {substeps} substeps of {model.opt.timestep} s, nq {model.nq}")
    print(f"  raw mj_step x {substeps}: {raw:8.0f} control steps/s")
    print(f"  TaskEnv.step:        {envr:8.0f} env steps/s   ({100 * envr / raw:.1f} % of raw; resets included)")
    task = f"{env.bundle.task_id}/{env.bundle.robot}"
    res = Results(f"env-{env.bundle.task_id}", "Runtime and training throughput", f"TaskEnv.step against raw mj_step x {substeps} on {task}, one thread")
    res.add("raw mj_step", raw, "control steps/s", f"median of {args.repeat} x {args.steps} steps")
    res.add("TaskEnv.step, hold action, resets included", envr, "env steps/s")
    res.add("TaskEnv's share of the raw rate", 100 * envr / raw, "%")
    res.write(bundle=task, steps=args.steps, repeat=args.repeat, raw_rates=raw_rates, env_rates=env_rates)


def tcdm_side_by_side(stems: list[str], steps: int, repeat: int, fidelity: str = "tcdm") -> None:
    """Per task: TaskEnv.step and the original env's step with TCDM's hold action, same episodes
    (both end where TCDM ends them); "physics" is the time TaskEnv spent in its physics call
    (the bundle's stepping and gravity compensation) within the same run: the raw ceiling of
    this scene on these states."""
    import tempfile

    import tcdm_reference

    from task_compiler.pipeline import Cache, compile_task

    why = tcdm_reference.why_unavailable()
    if why:
        sys.exit(f"bench_env --tcdm: {why}")
    root = tcdm_reference.tcdm_root()
    res = Results(f"env-tcdm-{fidelity}", "The TCDM profile against TCDM's own env", f"TaskEnv against TCDM's env ({fidelity} profile), the hold action, one thread, control steps/s")
    rows = {}
    print(f"profile: {fidelity}")
    print(f"{'task':20s} {'physics':>8s} {'TaskEnv':>8s} {'TCDM env':>8s}  TaskEnv/TCDM  TaskEnv/physics   (control steps/s, one thread, median of {repeat})")
    with tempfile.TemporaryDirectory() as tmp:
        for stem in stems:
            b = compile_task(root / "trajectories" / f"{stem}.npz", None, Path(tmp) / "out", Cache(Path(tmp) / "cache"), tcdm_root=root, fidelity=fidelity).bundle
            env = TaskEnv(b)
            ref = tcdm_reference.load(stem)
            hold = np.asarray(ref.reset().observation["zero_ac"], dtype=np.float32) if fidelity == "tcdm" else None
            physics = env._physics
            spent = [0.0]

            def timed(physics=physics, spent=spent):
                t = time.perf_counter()
                physics()
                spent[0] += time.perf_counter() - t

            rates = {k: [] for k in ("physics", "env", "ref")}
            for _ in range(repeat):
                env._physics = timed
                spent[0] = 0.0
                env.reset(seed=0)
                ours = hold if hold is not None else env.zero_action()  # the compiler profile's own hold action
                t0 = time.perf_counter()
                for _ in range(steps):
                    _, _, term, trunc, _ = env.step(ours)
                    if term or trunc:
                        env.reset(seed=0)
                wall = time.perf_counter() - t0
                rates["env"].append(steps / wall)
                rates["physics"].append(steps / spent[0])
                ref.reset()
                t0 = time.perf_counter()
                ref_hold = hold if hold is not None else np.asarray(ref.reset().observation["zero_ac"], dtype=np.float32)
                for _ in range(steps):
                    if ref.step(ref_hold).last():
                        ref.reset()
                rates["ref"].append(steps / (time.perf_counter() - t0))
            r = {k: float(np.median(v)) for k, v in rates.items()}
            print(f"{stem:20s} {r['physics']:8.0f} {r['env']:8.0f} {r['ref']:8.0f}  {r['env'] / r['ref']:11.2f}x  {100 * r['env'] / r['physics']:14.1f} %")
            rows[stem] = r
            res.add(f"{stem}: TaskEnv against TCDM's env", r["env"] / r["ref"], "x", f"{r['env']:.0f} against {r['ref']:.0f} steps/s; {100 * r['env'] / r['physics']:.1f} % of its own physics time")
    res.write(steps=steps, repeat=repeat, rates=rows)


if __name__ == "__main__":
    main()
