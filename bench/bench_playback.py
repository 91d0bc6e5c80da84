"""Playback on an arm: each case's rollout solved onto the Franka Panda and the UR5 and replayed
in the composed scene; the figures go to bench/results/playback.json, the pictures to docs/img.

    python bench/bench_playback.py [--cases dmanus-crackerbox,...] [--work /tmp/pb] [--png]

Cases (each with the hold action, and with a kept policy where bench/results/learn has one):
- dmanus-crackerbox in the TCDM profile (TCDM's stored start, the hand already moving);
- dmanus-crackerbox in the compiler profile, planned (the approach played from rest);
- duck-lift on Adroit (TCDM profile);
- banana-pass1 onto LEAP (compiler profile, planned; needs HANDS_ROOT, e.g. ../shared/data/urdf_hands).
Every figure is the replay's own: TCDM's success and error on the arm beside the floating wrist's,
the wrist's tracking error against its target track, and the peak joint velocity and torque
(the servo's plus the gravity compensation) as shares of the arm's limits.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
RESULTS = REPO / "bench" / "results" / "playback.json"

#: case -> (task file stem, robot (None: its own), fidelity, plan, kept policy folder under bench/results/learn)
CASES = {
    "dmanus-crackerbox": ("dmanus_crackerbox", None, None, False, "fast-dmanus-crackerbox"),
    "dmanus-crackerbox-compiler": ("dmanus_crackerbox", None, "compiler", True, None),
    "duck-lift": ("duck_lift", None, None, False, "fast-duck-lift"),
    "banana-pass1-leap": ("banana_pass1", "leap", None, True, None),
}


def _bundle(case: str, work: Path):
    from task_compiler.pipeline import Cache, compile_task
    from task_compiler.plan.run import plan_bundle
    from task_compiler.sources.tcdm_data import shipped_root

    stem, robot, fidelity, plan, _ = CASES[case]
    root = shipped_root()
    b = compile_task(root / "trajectories" / f"{stem}.npz", robot, work / "out", Cache(work / "cache"), tcdm_root=root, fidelity=fidelity).bundle
    if plan:
        res = plan_bundle(b)
        b = res.bundle or b
    return b


def _policy(case: str) -> Path | None:
    kept = CASES[case][4]
    if kept is None:
        return None
    from task_compiler.train.ppo import checkpoint_steps

    ck = sorted((REPO / "bench" / "results" / "learn" / kept / "checkpoints").glob("ppo_*_steps.zip"), key=checkpoint_steps)
    return ck[-1] if ck else None


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--cases", default=",".join(CASES))
    ap.add_argument("--arms", default="franka,ur5")
    ap.add_argument("--work", default="/tmp/bench-playback")
    ap.add_argument("--track", default="reached", choices=["reached", "commanded"])
    ap.add_argument("--png", action="store_true", help="draw each case's Franka replay (the policy's where there is one) to docs/img/playback-<case>.png")
    args = ap.parse_args()
    os.environ.setdefault("MUJOCO_GL", "egl")
    from _common import header, write_json

    from task_compiler.bundle.reader import read_bundle
    from task_compiler.playback.run import playback

    rows = []
    for case in args.cases.split(","):
        if CASES[case][1] in ("leap", "allegro", "inspire") and not os.environ.get("HANDS_ROOT"):
            print(f"{case}: skipped (set HANDS_ROOT to the URDF hands, e.g. ../shared/data/urdf_hands)", flush=True)
            continue
        b = read_bundle(_bundle(case, Path(args.work)))
        for policy in [None] + ([p] if (p := _policy(case)) else []):
            for arm in args.arms.split(","):
                t0 = time.perf_counter()
                pb = playback(b, policy, arm, track=args.track)
                s = pb.summary()
                s.pop("randomization", None)
                r = s["replay"]
                row = {"case": case, "bundle": f"{b.task_id}/{b.robot}/{b.version}", "policy": str(policy.relative_to(REPO)) if policy else "hold", "seconds": round(time.perf_counter() - t0, 1), **s}
                rows.append(row)
                w = r["wrist_error"]
                print(
                    f"{case:28s} {arm:6s} {row['policy'][-40:]:40s} floating {100 * s['floating']['success']:5.1f} % / {s['floating']['error_mm']:6.2f} mm, "
                    f"arm {100 * r['success']:5.1f} % / {r['error_mm']:6.2f} mm, wrist {w['max_mm']:6.2f} mm {w['max_deg']:5.2f} deg (mean {w['mean_mm']:5.2f} mm), "
                    f"velocity {max(r['peak_velocity_of_limit']):.2f}, torque {max(r['peak_torque_of_limit']):.2f} ({r['torque_over_limit_s']:.2f} s over) of the limits; "
                    f"exceeded: {', '.join(s['limits_exceeded']) or 'none'}",
                    flush=True,
                )
                if args.png and arm == "franka" and (policy is not None or _policy(case) is None):
                    from task_compiler.playback.render import render_replay

                    print(f"  frames: {render_replay(pb, REPO / 'docs' / 'img' / f'playback-{case}.png')}", flush=True)
    # the rows run here (case, arm, policy) replace their old ones; the others stay, each with its date
    ran = {(r["case"], r["arm"], r["policy"]) for r in rows}
    kept = json.loads(RESULTS.read_text())["rows"] if RESULTS.is_file() else []
    for r in rows:
        r["date"] = time.strftime("%Y-%m-%d")
    rows = [r for r in kept if (r["case"], r["arm"], r["policy"]) not in ran] + rows
    write_json(RESULTS, {**header(), "track": args.track, "rows": rows})
    print(f"wrote {RESULTS}")


if __name__ == "__main__":
    main()
