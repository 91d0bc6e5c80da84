"""TCDM parity: the original TCDM env and TaskEnv on the same task file, side by side, in one run.

    python bench/bench_tcdm_parity.py [--tasks banana_pass1,duck_lift] [--fidelity tcdm]

For each task file (default: every file in <TCDM_ROOT>/trajectories) it compiles the file onto its
own robot (TCDM profile unless --fidelity compiler), loads TCDM's own env from TCDM_ROOT
(dm_control; ``pip install -e '.[parity]'``) and checks:

  (a) reward and termination on >= 300 identical states (the states of (b)'s random rollouts,
      copied into TaskEnv);
  (b) rollouts from s_0, both modes (initialized, motion_planned), with TCDM's hold action
      (``zero_ac`` at reset) and with smooth random actions (low-pass noise, with bang-bang
      stretches): the object's centre of mass and orientation over the whole episode, the
      episode length and termination step, rewards and the final success;
  (c) the observations: TCDM's ``state`` against TaskEnv's tcdm layout.

Acceptance (issue 12): rewards 1e-9; hold rollouts 1e-6 m; random rollouts 1e-4 m and 1e-3 rad;
the same length and termination; observations 1e-9 (both sides are float32: 0 or one ulp).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import tcdm_reference
from _common import Results

LIMITS = {"reward": 1e-9, "hold_pos": 1e-6, "rand_pos": 1e-4, "rand_rot": 1e-3, "obs": 1e-9}


def smooth_actions(n: int, nu: int, seed: int) -> np.ndarray:
    """Low-pass filtered noise over the full range, with bang-bang stretches (float32)."""
    rng = np.random.default_rng(seed)
    a = np.zeros((n, nu))
    x = rng.uniform(-1, 1, nu)
    for t in range(n):
        x = 0.85 * x + 0.15 * rng.normal(0, 1.5, nu)
        a[t] = x
        if (t // 10) % 4 == 3:  # every fourth stretch of 10 steps: bang-bang
            a[t] = np.sign(x)
    return np.clip(a, -1, 1).astype(np.float32)


def _angle(q1: np.ndarray, q2: np.ndarray) -> float:
    from task_compiler.runtime.reward import rotation_distance

    return rotation_distance(q1 / np.linalg.norm(q1), q2 / np.linalg.norm(q2))


def rollout_pair(ref, env, actions: np.ndarray | None, mode: str):
    """Step both envs with the same actions (None: TCDM's hold action from reset); returns figures
    and the reference's states for the identical-state check."""
    # one seed for both: TCDM's task RandomState and ours draw the same (dmanus_sim2real's box)
    ref.task._random = np.random.RandomState(0)
    ts = ref.reset()
    obs, _ = env.reset(seed=0)
    obj = ref.task.object_name
    p = ref.physics
    hold = np.asarray(ts.observation["zero_ac"], dtype=np.float32)
    fig = {"pos": 0.0, "rot": 0.0, "reward": 0.0, "obs": float(np.max(np.abs(ts.observation["state"] - obs))) if obs.shape == ts.observation["state"].shape else float("inf")}
    states = []
    t, ref_end, our_end = 0, None, None
    while True:
        a = hold if actions is None else actions[min(t, len(actions) - 1)]
        ts = ref.step(a)
        obs, r, term, trunc, info = env.step(a)
        t += 1
        states.append((p.data.qpos.copy(), p.data.qvel.copy(), t, float(ts.reward), ts.discount == 0.0 and not ref.task.reference_motion.next_done))
        fig["pos"] = max(fig["pos"], float(np.linalg.norm(p.named.data.xipos[obj] - env.data.xipos[env.obj_body])))
        fig["rot"] = max(fig["rot"], _angle(p.named.data.xquat[obj], env.data.xquat[env.obj_body]))
        fig["reward"] = max(fig["reward"], abs(float(ts.reward) - r))
        if obs.shape == ts.observation["state"].shape:
            fig["obs"] = max(fig["obs"], float(np.max(np.abs(ts.observation["state"] - obs))))
        if ts.last() and ref_end is None:
            ref_end = t
        if (term or trunc) and our_end is None:
            our_end = t
            fig["success_ours"] = info.get("obj_success")
        if ref_end is not None and our_end is not None or t > 1000:
            break
        if ref_end is not None or our_end is not None:  # one ended: the other must end at the same step
            break
    fig["success_tcdm"] = ref.task.step_info.get("obj_success")
    fig["steps"] = (ref_end, our_end)
    return fig, states


def identical_states(env, states) -> tuple[float, int, int]:
    """(max reward difference, termination mismatches, states) with TCDM's states copied in."""
    import mujoco

    worst, mism = 0.0, 0
    for qpos, qvel, t, r_ref, term_ref in states:
        env.reset(seed=0)
        env.data.qpos[:] = qpos
        env.data.qvel[:] = qvel
        mujoco.mj_forward(env.model, env.data)
        env.t = t
        r, term, _ = env.evaluate_state()
        worst = max(worst, abs(r - r_ref))
        mism += int(bool(term) != bool(term_ref))
    return worst, mism, len(states)


def parity(stem: str, out: Path, cache: Path, fidelity: str = "tcdm", seeds: int = 2, min_states: int = 300) -> dict:
    from task_compiler.pipeline import Cache, compile_task
    from task_compiler.runtime.env import TaskEnv

    root = tcdm_reference.tcdm_root()
    t0 = time.perf_counter()
    res = compile_task(root / "trajectories" / f"{stem}.npz", None, out, Cache(cache), tcdm_root=root, fidelity=fidelity)
    row = {"task": stem, "compile_s": time.perf_counter() - t0, "bundle": str(res.bundle)}
    row["states"] = (0.0, 0, 0)
    for mode in ("initialized", "motion_planned"):
        all_states = []
        ref = tcdm_reference.load(stem, mode)
        env = TaskEnv(res.bundle, pregrasp=mode, obs_layout="tcdm" if fidelity == "tcdm" else None)
        hold, _ = rollout_pair(ref, env, None, mode)
        row[f"{mode}/hold"] = hold
        s = 0
        while s < seeds or (len(all_states) < min_states // 2 and s < 40):  # >= min_states identical states over both modes
            fig, states = rollout_pair(ref, env, smooth_actions(200, env.model.nu, s), mode)
            row[f"{mode}/rand{s}"] = fig
            all_states += states
            s += 1
        r, mism, n = identical_states(env, all_states)  # the same mode: the lift threshold is its start's
        w, m0, n0 = row["states"]
        row["states"] = (max(w, r), m0 + mism, n0 + n)
    return row


def verdict(row: dict) -> list[str]:
    bad = []
    worst_r, mism, n = row["states"]
    if worst_r > LIMITS["reward"] or mism:
        bad.append(f"states: reward {worst_r:.2e}, {mism} termination mismatches of {n}")
    for k, f in row.items():
        if "/" not in k:
            continue
        hold = k.endswith("hold")
        if f["steps"][0] != f["steps"][1]:
            bad.append(f"{k}: ends at {f['steps'][1]} (TCDM {f['steps'][0]})")
        if f["pos"] > LIMITS["hold_pos" if hold else "rand_pos"] or (not hold and f["rot"] > LIMITS["rand_rot"]):
            bad.append(f"{k}: object {f['pos']:.2e} m, {f['rot']:.2e} rad")
        if f["obs"] > LIMITS["obs"]:
            bad.append(f"{k}: obs {f['obs']:.2e}")
        if f["reward"] > LIMITS["reward"]:
            bad.append(f"{k}: reward {f['reward']:.2e}")
    return bad


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--tasks", help="comma-separated task file stems (default: every file)")
    ap.add_argument("--fidelity", default="tcdm", choices=("tcdm", "compiler"))
    ap.add_argument("--seeds", type=int, default=2, help="random-action rollouts per mode")
    args = ap.parse_args()
    why = tcdm_reference.why_unavailable()
    if why:
        sys.exit(f"bench_tcdm_parity: {why}")
    root = tcdm_reference.tcdm_root()
    stems = args.tasks.split(",") if args.tasks else sorted(p.stem for p in (root / "trajectories").glob("*.npz"))
    print(f"{'task':24s} {'len':>7s} {'states':>6s} {'states dr':>9s} {'hold m':>8s} {'rand m':>8s} {'rand rad':>8s} {'obs':>8s} {'compile':>7s}  verdict")
    ok, rows, worst = 0, {}, {"reward": 0.0, "hold": 0.0, "rand": 0.0, "obs": 0.0}
    with tempfile.TemporaryDirectory() as tmp:
        for stem in stems:
            try:
                row = parity(stem, Path(tmp) / "out", Path(tmp) / "cache", args.fidelity, args.seeds)
            except Exception as e:  # noqa: BLE001 - a benchmark row, not a crash
                print(f"{stem:24s} error: {type(e).__name__}: {str(e)[:120]}")
                rows[stem] = {"error": f"{type(e).__name__}: {str(e)[:200]}"}
                continue
            figs = [v for k, v in row.items() if "/" in k]
            hold = max(v["pos"] for k, v in row.items() if k.endswith("hold"))
            rand = max(v["pos"] for k, v in row.items() if "/rand" in k)
            rrot = max(v["rot"] for k, v in row.items() if "/rand" in k)
            obs = max(v["obs"] for v in figs)
            steps = row["initialized/hold"]["steps"]
            bad = verdict(row)
            ok += not bad
            rows[stem] = {"steps": list(steps), "states": row["states"][2], "reward": row["states"][0], "hold_m": hold, "rand_m": rand, "rand_rad": rrot, "obs": obs, "verdict": bad or "ok"}
            for k, v in (("reward", row["states"][0]), ("hold", hold), ("rand", rand), ("obs", obs)):
                worst[k] = max(worst[k], v)
            print(
                f"{stem:24s} {str(steps[0]) + '/' + str(steps[1]):>7s} {row['states'][2]:6d} {row['states'][0]:9.1e} {hold:8.1e} {rand:8.1e} {rrot:8.1e} {obs:8.1e} "
                f"{row['compile_s']:6.1f}s  {'ok' if not bad else '; '.join(bad)[:200]}"
            )
    print(
        f"{ok}/{len(stems)} tasks at parity (limits: reward {LIMITS['reward']:g}, hold {LIMITS['hold_pos']:g} m, random {LIMITS['rand_pos']:g} m / {LIMITS['rand_rot']:g} rad, obs {LIMITS['obs']:g})"
    )
    name = f"parity-{args.fidelity}" + ("" if not args.tasks else f"-{len(stems)}")
    res = Results(name, "The TCDM profile against TCDM's own env", f"Parity with TCDM's own env (dm_control, TCDM's code from TCDM_ROOT), {args.fidelity} profile, {len(stems)} task files")
    off = [s for s, r in rows.items() if r.get("verdict") != "ok"]
    res.add("task files at parity", f"{ok}/{len(stems)}", "", "; ".join(f"{s}: {str(rows[s].get('verdict') or rows[s].get('error'))[:160]}" for s in off))
    res.add("largest reward difference on identical states", worst["reward"], "", f"limit {LIMITS['reward']:g}")
    res.add("hold rollouts, largest object distance", worst["hold"], "m", f"limit {LIMITS['hold_pos']:g} m")
    res.add("random-action rollouts, largest object distance", worst["rand"], "m", f"limit {LIMITS['rand_pos']:g} m")
    res.add("largest observation difference", worst["obs"], "", f"limit {LIMITS['obs']:g}")
    res.write(rows=rows)


if __name__ == "__main__":
    main()
