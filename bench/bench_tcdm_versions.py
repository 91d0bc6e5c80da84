"""TCDM's own env on whichever MuJoCo and dm_control this interpreter has: the same actions, side by side across versions.

    python bench/bench_tcdm_versions.py [--tasks hammer_use1,banana_pass1] [--steps 40]
    /path/to/other-venv/bin/python bench/bench_tcdm_versions.py ...      (another stack)

For each task file, TCDM's env (from ``TCDM_ROOT``, never copied; ``tcdm_reference``) from its
motion_planned start, stepped with the same actions (N(0, 0.3) in the normalised action space,
seed 0, clipped to the action spec): the reward summed over the steps, and the object's centre of
mass at the end. Each interpreter's row (keyed by its MuJoCo and dm_control versions) is merged
into ``bench/results/tcdm-versions.json``, so running it under two venvs puts them side by side.
The oldest MuJoCo with a wheel for CPython 3.11 is 2.3.1.post1 (with dm_control 1.0.9, its pin):
``pip install mujoco==2.3.1.post1 dm_control==1.0.9 'numpy<2' pyquaternion pyyaml gymnasium`` in
a venv of its own.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results" / "tcdm-versions.json"


def run(stem: str, steps: int) -> dict:
    import tcdm_reference

    env = tcdm_reference.load(stem, "motion_planned")
    env.reset()
    spec = env.action_spec()
    rng = np.random.default_rng(0)
    total = 0.0
    for _ in range(steps):
        ts = env.step(np.clip(rng.normal(0.0, 0.3, spec.shape), spec.minimum, spec.maximum))
        total += float(ts.reward or 0.0)
        if ts.last():
            break
    com = env.physics.named.data.xipos[env.task.reference_motion.object_name]
    return {"reward_sum": total, "object_com": [float(v) for v in com]}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--tasks", default="hammer_use1,banana_pass1")
    ap.add_argument("--steps", type=int, default=40)
    args = ap.parse_args()
    os.environ.setdefault("MUJOCO_GL", "egl")
    sys.path.insert(0, str(HERE))
    import tcdm_reference

    why = tcdm_reference.why_unavailable()
    if why:
        sys.exit(f"bench_tcdm_versions: {why}")
    from importlib.metadata import version

    key = f"mujoco {version('mujoco')}, dm_control {version('dm_control')}"
    rows = {stem: run(stem, args.steps) for stem in args.tasks.split(",")}
    for stem, r in rows.items():
        print(f"{key}: {stem}, {args.steps} steps: reward sum {r['reward_sum']:.6f}, object at {np.round(r['object_com'], 5).tolist()}")
    # merged here, not by _common.Results (whose header reads task_compiler's versions): another
    # venv need not hold this project's packages
    import platform
    import time

    from _common import commit, cpu_model

    rec = (
        json.loads(RESULTS.read_text())
        if RESULTS.is_file()
        else {"section": "The TCDM profile against TCDM's own env", "title": "TCDM's own env across MuJoCo versions, the same actions", "stacks": {}}
    )
    command = "python bench/bench_tcdm_versions.py " + " ".join(sys.argv[1:])
    rec.update(command=command.strip() + " (once per stack)", date=time.strftime("%Y-%m-%d"), machine=f"{platform.machine()}, {os.cpu_count()} cores", cpu=cpu_model(), commit=commit())
    rec["stacks"][key] = {
        "steps": args.steps,
        "mujoco": version("mujoco"),
        "dm_control": version("dm_control"),
        "python": sys.version.split()[0],
        "numpy": np.__version__,
        "date": rec["date"],
        "tasks": rows,
    }
    stacks = rec["stacks"].values()
    rec["versions"] = {k: " / ".join(dict.fromkeys(s.get(k) or "" for s in stacks)) for k in ("mujoco", "dm_control", "numpy", "python")}
    base = rec["stacks"].get(next(iter(rec["stacks"])))
    rec["figures"] = [
        {
            "figure": f"{k}: {stem}, {s['steps']} steps, reward sum",
            "value": round(t["reward_sum"], 6),
            "unit": "",
            "note": f"object {np.linalg.norm(np.subtract(t['object_com'], base['tasks'][stem]['object_com'])) * 1000:.2f} mm from the first stack's" if stem in base["tasks"] else "",
        }
        for k, s in rec["stacks"].items()
        for stem, t in s["tasks"].items()
    ]
    RESULTS.write_text(json.dumps(rec, indent=1) + "\n")
    print(f"figures: {RESULTS}")


if __name__ == "__main__":
    main()
