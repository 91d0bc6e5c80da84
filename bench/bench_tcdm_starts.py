"""Where TCDM's released start states put the object, measured in TCDM's own env.

    python bench/bench_tcdm_starts.py [--tasks banana_pass1,...]

For every task file of the TCDM clone (TCDM_ROOT / TASK_COMPILER_REFERENCE) and both start modes
(``initialized``, PGDM's ``motion_planned``): the object's centre of mass after TCDM's reset, its
distance from the reference's first tracked frame (TCDM's success metric compares step k with
frame k, from frame 1 on, and counts a step within 1 cm), and the nearest hand-object distance there.
A start more than 1 cm away counts its first step as a success only if the hand moves the resting
object by the excess within that first control step. For ``motion_planned`` also the velocity TCDM's
env starts with: every released file stores its planned positions in the velocity field too, so
the hand's joints and the object's start moving at qvel = qpos (``compile --tcdm-start-velocity
rest`` zeroes it).
"""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np
from _common import Results

THRESH = 0.01  # TCDM's success threshold [m]


def start_of(stem: str, mode: str) -> tuple[float, int, float, float, bool]:
    """(distance from frame 1 [m], tracked frames, nearest hand-object distance [m], the largest
    joint speed |qvel| [rad/s or m/s], whether qvel equals qpos) after TCDM's reset."""
    import mujoco
    import tcdm_reference

    env = tcdm_reference.load(stem, mode)
    env.reset()
    ref = env.task.reference_motion
    ph = env.physics
    com = ph.named.data.xipos[ref.object_name]
    d = float(np.linalg.norm(com - np.asarray(ref["object_translation"][1])))
    m, data = ph.model.ptr, ph.data.ptr
    obj_root = m.body(ref.object_name).rootid[0]
    geoms = range(m.ngeom)
    obj = [g for g in geoms if m.body_rootid[m.geom_bodyid[g]] == obj_root and (m.geom_contype[g] or m.geom_conaffinity[g])]
    robot = stem.split("_")[0] if stem.split("_")[0] in ("dhand", "dmanus") else "adroit"
    hand = [g for g in geoms if m.body(m.geom_bodyid[g]).name.startswith(f"{robot}/") and (m.geom_contype[g] or m.geom_conaffinity[g])]
    ft = np.zeros(6)
    near = min((mujoco.mj_geomDistance(m, data, h, o, 0.1, ft) for h in hand for o in obj), default=0.1)
    qpos, qvel = np.asarray(ph.data.qpos), np.asarray(ph.data.qvel)
    same = qpos.shape == qvel.shape and bool(np.array_equal(qpos, qvel))
    return d, len(ref["object_translation"]) - 1, float(near), float(np.abs(qvel).max()), same


def main() -> None:
    import tcdm_reference

    ap = argparse.ArgumentParser()
    ap.add_argument("--tasks", help="task file stems, comma-separated (default: all)")
    args = ap.parse_args()
    os.environ.setdefault("MUJOCO_GL", "egl")
    why = tcdm_reference.why_unavailable()
    if why:
        sys.exit(f"bench_tcdm_starts: {why}")
    root = tcdm_reference.tcdm_root()
    stems = args.tasks.split(",") if args.tasks else sorted(p.stem for p in (root / "trajectories").glob("*.npz") if p.stem != "dmanus_sim2real")
    print(f"{'task':24s} {'frames':>6s} {'initialized: mm from frame 1':>29s} {'motion_planned: mm':>19s} {'hand-object mm':>14s} {'max |qvel|':>10s} {'qvel = qpos':>11s}")
    far = {"initialized": [], "motion_planned": []}
    rows = {}
    for stem in stems:
        row = {}
        for mode in far:
            row[mode] = start_of(stem, mode)
            if row[mode][0] > THRESH:
                far[mode].append(stem)
        n = row["initialized"][1]
        mp = row["motion_planned"]
        print(f"{stem:24s} {n:6d} {row['initialized'][0] * 1000:29.1f} {mp[0] * 1000:19.1f} {mp[2] * 1000:14.1f} {mp[3]:10.2f} {'yes' if mp[4] else 'no':>11s}", flush=True)
        rows[stem] = {"frames": n, "initialized_mm": row["initialized"][0] * 1000, "motion_planned_mm": mp[0] * 1000, "hand_object_mm": mp[2] * 1000}
        rows[stem].update(motion_planned_max_qvel=mp[3], motion_planned_qvel_is_qpos=mp[4])
    res = Results("tcdm-starts" if not args.tasks else "tcdm-starts-some", "The TCDM profile against TCDM's own env", "Where TCDM's released start states put the object, in TCDM's own env")
    for mode, names in far.items():
        print(f"{mode}: {len(names)}/{len(stems)} tasks start the object more than {THRESH * 1000:g} mm from the first tracked frame" + (f": {', '.join(names)}" if names else ""))
        worst = sorted(names, key=lambda s: -rows[s][f"{mode}_mm"])[:3]
        res.add(f"{mode} starts more than {THRESH * 1000:g} mm from the first tracked frame", f"{len(names)}/{len(stems)}", "", ", ".join(f"{s} {rows[s][f'{mode}_mm']:.1f} mm" for s in worst))
    moving = [s for s in stems if rows[s]["motion_planned_qvel_is_qpos"]]
    speeds = np.array([rows[s]["motion_planned_max_qvel"] for s in stems])
    print(f"motion_planned: {len(moving)}/{len(stems)} tasks start with qvel = qpos; largest joint speed at the start: median {np.median(speeds):.2f}, max {speeds.max():.2f}")
    speed = f"largest joint speed at the start: median {np.median(speeds):.2f}, max {speeds.max():.2f} (rad/s or m/s)"
    res.add("motion_planned starts whose velocity equals their position (TCDM's env starts them moving)", f"{len(moving)}/{len(stems)}", "", speed)
    res.write(rows=rows)


if __name__ == "__main__":
    main()
