"""Playback on an arm: each case's rollout solved onto the Franka Panda and the UR5 and replayed
in the composed scene; the figures go to bench/results/playback.json, the pictures to docs/img.

    python bench/bench_playback.py [--cases dmanus-crackerbox,...] [--work /tmp/pb] [--png]

Cases (each with the hold action, and with a kept policy where bench/results/learn has one):
- dmanus-crackerbox in the TCDM profile (TCDM's stored start, the hand already moving);
- dmanus-crackerbox in the compiler profile, planned (the approach played from rest);
- dmanus-sim2real in the TCDM profile (the box its episode drew at seed 0), with the policy
  trained on it (its box drawn anew at every reset); and the same with the UR5's wrist limits on
  TCDM's model (``compile --fidelity tcdm --wrist-arm ur5``), with the policy trained on that,
  played on the UR5;
- duck-lift on Adroit (TCDM profile);
- dmanus-crackerbox in the compiler profile, planned, its wrist as a UR5 (``compile --wrist-arm ur5``:
  the UR5's force, torque and speed limits), with the policy trained on it, played on the UR5; and
  the same with its reference retimed for the UR5 (``compile --retime``); and the same at rest
  with the wrist servos as stiff as the UR5's flange (``compile --wrist-servo arm``);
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
from dataclasses import replace
from pathlib import Path
from typing import NamedTuple

from _common import REPO, tcdm_bundle

RESULTS = REPO / "bench" / "results" / "playback.json"


class Case(NamedTuple):
    stem: str  # the TCDM task file
    robot: str | None = None  # None: its own
    fidelity: str | None = None
    plan: bool = False
    kept: str | None = None  # the kept policy's folder under bench/results/learn
    wrist_arm: str | None = None  # the compiler profile's wrist arm (None: the task's, else TCDM's unlimited wrist)
    arms: tuple[str, ...] | None = None  # the arms it plays on (None: all)
    retime: bool = False  # the reference retimed for the wrist's arm (compile --retime)
    tcdm_start: str | None = None  # the TCDM profile's start velocity (compile --tcdm-start-velocity)
    wrist_servo: str | None = None  # compile --wrist-servo (arm: the wrist servos as stiff as its flange)


def _ur5_stiff(stem: str) -> Case:
    """TCDM's model at rest within the UR5's limits, its wrist servos as stiff and heavy as the
    UR5's flange, retimed, its policy trained under a curriculum from the task's unlimited one
    (10x to 1x over 1M steps, the wrist's speed and turning bounded apart: bundle schema 11),
    fine-tuned on the wrist's one budget (schema 12; 2x to 1x over 0.5M), then on its
    acceleration limit (schema 13; 2x to 1x over 0.5M, 1M steps)."""
    from bench_learn import Variant, run_name

    task = stem.replace("_", "-")
    v = Variant(wrist_arm="ur5", tcdm_start="rest", retime=True, wrist_servo="arm", curriculum=(10.0, 1_000_000), init_from=f"fast-{task}")
    for _ in range(2):  # the schema-12, then the schema-13 fine-tune, each from the one before
        v = replace(v, curriculum=(2.0, 500_000), init_from=run_name(task, "fast", v))
    run = run_name(task, "fast", v)
    return Case(stem, kept=run, wrist_arm="ur5", arms=("ur5",), retime=True, tcdm_start="rest", wrist_servo="arm")


def _franka_stiff(stem: str) -> Case:
    """The same as ``_ur5_stiff`` within the Panda's limits, stiffness and flange inertia, on
    bundle schema 14 from its first leg (the wrist's acceleration within the Panda's joint
    acceleration limits): trained under a curriculum (10x to 1x over 1M steps) from the task's
    unlimited policy."""
    from bench_learn import Variant, run_name

    task = stem.replace("_", "-")
    v = Variant(wrist_arm="franka", tcdm_start="rest", retime=True, wrist_servo="arm", curriculum=(10.0, 1_000_000), init_from=f"fast-{task}")
    return Case(stem, kept=run_name(task, "fast", v), wrist_arm="franka", arms=("franka",), retime=True, tcdm_start="rest", wrist_servo="arm")


CASES = {
    "dmanus-crackerbox": Case("dmanus_crackerbox", kept="fast-dmanus-crackerbox"),
    "dmanus-crackerbox-compiler": Case("dmanus_crackerbox", fidelity="compiler", plan=True, wrist_arm="franka"),
    "dmanus-crackerbox-compiler-ur5": Case("dmanus_crackerbox", fidelity="compiler", plan=True, kept="fast-dmanus-crackerbox-compiler-wrist-ur5", wrist_arm="ur5", arms=("ur5",)),
    "dmanus-crackerbox-compiler-ur5-retimed": Case(
        "dmanus_crackerbox", fidelity="compiler", plan=True, kept="fast-dmanus-crackerbox-compiler-wrist-ur5-retimed", wrist_arm="ur5", arms=("ur5",), retime=True
    ),
    "dmanus-sim2real": Case("dmanus_sim2real", kept="fast-dmanus-sim2real"),
    "dmanus-sim2real-ur5": Case("dmanus_sim2real", kept="fast-dmanus-sim2real-wrist-ur5", wrist_arm="ur5", arms=("ur5",)),
    "dmanus-sim2real-ur5-retimed": Case("dmanus_sim2real", kept="fast-dmanus-sim2real-wrist-ur5-retimed", wrist_arm="ur5", arms=("ur5",), retime=True),
    "dmanus-crackerbox-ur5-retimed": Case("dmanus_crackerbox", kept="fast-dmanus-crackerbox-wrist-ur5-retimed", wrist_arm="ur5", arms=("ur5",), retime=True),
    "dmanus-crackerbox-ur5-retimed-curriculum": Case(
        "dmanus_crackerbox", kept="fast-dmanus-crackerbox-wrist-ur5-retimed-curriculum-10x-1M-from-fast-dmanus-crackerbox", wrist_arm="ur5", arms=("ur5",), retime=True
    ),
    "dmanus-sim2real-ur5-retimed-curriculum": Case(
        "dmanus_sim2real", kept="fast-dmanus-sim2real-wrist-ur5-retimed-curriculum-10x-1M-from-fast-dmanus-sim2real", wrist_arm="ur5", arms=("ur5",), retime=True
    ),
    "dmanus-crackerbox-ur5-stiff-curriculum": _ur5_stiff("dmanus_crackerbox"),
    "dmanus-sim2real-ur5-stiff-curriculum": _ur5_stiff("dmanus_sim2real"),
    "dmanus-crackerbox-franka-stiff-curriculum": _franka_stiff("dmanus_crackerbox"),
    "dmanus-sim2real-franka-stiff-curriculum": _franka_stiff("dmanus_sim2real"),
    "duck-lift": Case("duck_lift", kept="fast-fixedlr-duck-lift"),
    "banana-pass1-leap": Case("banana_pass1", robot="leap", plan=True, wrist_arm="franka"),
}


def _bundle(case: str, work: Path):
    c = CASES[case]
    return tcdm_bundle(c.stem, work, c.robot, c.fidelity, c.plan, wrist_arm=c.wrist_arm, tcdm_start=c.tcdm_start, retime=c.retime, wrist_servo=c.wrist_servo)


def _policy(case: str) -> Path | None:
    kept = CASES[case].kept
    if kept is None:
        return None
    from task_compiler.train.ppo import checkpoint_steps

    ck = sorted((REPO / "bench" / "results" / "learn" / kept / "checkpoints").glob("ppo_*_steps.zip"), key=checkpoint_steps)
    return ck[-1] if ck else None


def write(rows: list[dict], track: str) -> None:
    """The rows with their figures (one per case, arm and policy) to bench/results/playback.json."""
    from _common import Results

    which = "each row's track: the servo targets where the wrist servos are the arm's, else where the wrist went" if track == "auto" else f"the {track} track"
    title = f"Playback on an arm: the floating-wrist rollout tracked by the arm (mink IK, {which}) and replayed in the composed scene"
    res = Results("playback", "Playback on an arm", title)
    for r in rows:
        rp, w = r["replay"], r["replay"]["wrist_error"]
        policy = "hold action" if r["policy"] == "hold" else "policy " + Path(r["policy"]).name
        over = ", ".join(r["limits_exceeded"]) or "none"
        res.add(
            f"{r['case']} on {r['arm']}, {policy}: success on the arm / floating",
            f"{100 * rp['success']:.1f} / {100 * r['floating']['success']:.1f}",
            "%",
            f"error {rp['error_mm']:.2f} / {r['floating']['error_mm']:.2f} mm; wrist max {w['max_mm']:.2f} mm {w['max_deg']:.2f} deg, mean {w['mean_mm']:.2f} mm; "
            f"peak velocity {max(rp['peak_velocity_of_limit']):.2f}, torque {max(rp['peak_torque_of_limit']):.2f} of the limits "
            f"({rp['torque_over_limit_s']:.2f} s over); exceeded: {over}; {r.get('date', '')}",
        )
    res.write(track=track, rows=rows)


LABELS = {
    "dmanus-crackerbox": "dmanus-crackerbox (TCDM profile)",
    "dmanus-crackerbox-compiler": "dmanus-crackerbox (compiler profile, planned, wrist as franka)",
    "dmanus-crackerbox-compiler-ur5": "dmanus-crackerbox (compiler profile, planned, the wrist as `ur5`)",
    "dmanus-crackerbox-compiler-ur5-retimed": "dmanus-crackerbox (compiler profile, planned, the wrist as `ur5`, the reference retimed for it)",
    "dmanus-sim2real": "dmanus-sim2real (TCDM profile, the box drawn at seed 0)",
    "dmanus-sim2real-ur5": "dmanus-sim2real (TCDM's model, the wrist within the UR5's limits)",
    "dmanus-sim2real-ur5-retimed": "dmanus-sim2real (TCDM's model, the wrist within the UR5's limits, the reference retimed)",
    "dmanus-crackerbox-ur5-retimed": "dmanus-crackerbox (TCDM's model, the wrist within the UR5's limits, the reference retimed)",
    "dmanus-crackerbox-ur5-retimed-curriculum": "the same, its policy trained under a curriculum",
    "dmanus-sim2real-ur5-retimed-curriculum": "dmanus-sim2real (the same, under a curriculum)",
    "dmanus-crackerbox-ur5-stiff-curriculum": (
        "dmanus-crackerbox (TCDM's model at rest, the wrist within the UR5's limits, its speed and turning from one budget, "
        "speeding up within what the UR5 gives the hand, as stiff and heavy as its flange, retimed, curriculum)"
    ),
    "dmanus-sim2real-ur5-stiff-curriculum": "dmanus-sim2real (the same)",
    "dmanus-crackerbox-franka-stiff-curriculum": "dmanus-crackerbox (the same within the Panda's limits, stiffness and flange inertia, schema 14 from the first leg)",
    "dmanus-sim2real-franka-stiff-curriculum": "dmanus-sim2real (the same within the Panda's limits, stiffness and flange inertia, schema 14 from the first leg)",
    "duck-lift": "duck-lift (Adroit)",
    "banana-pass1-leap": "banana-pass1 onto LEAP (compiler profile, planned, palm-back)",
}


def _stop(rp: dict) -> str:
    """The torque cell's note on the stop after the episode (replays that have one)."""
    st = rp.get("stop")
    return f"; stop {max(st['peak_torque_of_limit']):.2f} ({st['torque_over_limit_s']:.2f} s)" if st else ""


def table(rows: list[dict]) -> str:
    """docs/playback.md's table of the rows (bench/results/playback.json), in CASES order."""
    from task_compiler.train.ppo import checkpoint_steps

    order = {c: i for i, c in enumerate(CASES)}
    out = ["| case | arm | policy | floating | on the arm | wrist error | velocity | torque | limits exceeded |", "|---|---|---|---|---|---|---|---|---|"]
    for r in sorted(rows, key=lambda r: (order.get(r["case"], len(order)), r["policy"] != "hold", r["arm"] != "franka")):
        rp, w, f = r["replay"], r["replay"]["wrist_error"], r["floating"]
        pol = "hold" if r["policy"] == "hold" else f"`{Path(r['policy']).parts[-3]}` at {checkpoint_steps(Path(r['policy'])) / 1e6:.2f}M"
        vel = max(max(rp["peak_velocity_of_limit"]), max(r["trajectory"]["velocity_of_limit"]))
        out.append(
            f"| {LABELS.get(r['case'], r['case'])} | {r['arm']}{' (commanded track)' if r.get('track') == 'commanded' else ''} "
            f"| {pol} | {100 * f['success']:.1f} % / {f['error_mm']:.1f} mm | {100 * rp['success']:.1f} % / {rp['error_mm']:.1f} mm "
            f"| {w['max_mm']:.1f} mm / {w['max_deg']:.1f} deg ({w['mean_mm']:.1f} / {w['mean_deg']:.1f}) | {vel:.2f} "
            f"| {max(rp['peak_torque_of_limit']):.2f} ({rp['torque_over_limit_s']:.2f} s){_stop(rp)} "
            f"| {', '.join(r['limits_exceeded']) or 'none'} |"
        )
    return "\n".join(out)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--cases", default=",".join(CASES))
    ap.add_argument("--arms", default="franka,ur5")
    ap.add_argument("--work", default="/tmp/bench-playback")
    ap.add_argument("--track", default="auto", choices=["auto", "reached", "commanded"])
    ap.add_argument("--refigure", action="store_true", help="redo the figures of bench/results/playback.json from its rows, running nothing")
    ap.add_argument("--table", action="store_true", help="print docs/playback.md's table from bench/results/playback.json, running nothing")
    ap.add_argument("--png", action="store_true", help="draw each case's Franka replay (the policy's where there is one) to docs/img/playback-<case>.png")
    args = ap.parse_args()
    if args.refigure:
        return write(json.loads(RESULTS.read_text())["rows"], args.track)
    if args.table:
        return print(table(json.loads(RESULTS.read_text())["rows"]))
    os.environ.setdefault("MUJOCO_GL", "egl")

    from task_compiler.bundle.reader import read_bundle
    from task_compiler.playback.run import playback

    rows = []
    for case in args.cases.split(","):
        if CASES[case].robot in ("leap", "allegro", "inspire") and not os.environ.get("HANDS_ROOT"):
            print(f"{case}: skipped (set HANDS_ROOT to the URDF hands, e.g. ../shared/data/urdf_hands)", flush=True)
            continue
        b = read_bundle(_bundle(case, Path(args.work)))
        arms = [a for a in args.arms.split(",") if CASES[case].arms is None or a in CASES[case].arms]
        for policy in [None] + ([p] if (p := _policy(case)) else []):
            for arm in arms:
                t0 = time.perf_counter()
                pb = playback(b, policy, arm, track=args.track)
                s = pb.summary()
                s.pop("randomization", None)
                r = s["replay"]
                row = {"case": case, "bundle": f"{b.task_id}/{b.robot}/{b.version}", **s, "policy": str(policy.relative_to(REPO)) if policy else "hold", "seconds": round(time.perf_counter() - t0, 1)}
                rows.append(row)
                w = r["wrist_error"]
                print(
                    f"{case:28s} {arm:6s} {row['policy'][-40:]:40s} floating {100 * s['floating']['success']:5.1f} % / {s['floating']['error_mm']:6.2f} mm, "
                    f"arm {100 * r['success']:5.1f} % / {r['error_mm']:6.2f} mm, wrist {w['max_mm']:6.2f} mm {w['max_deg']:5.2f} deg (mean {w['mean_mm']:5.2f} mm), "
                    f"velocity {max(r['peak_velocity_of_limit']):.2f}, torque {max(r['peak_torque_of_limit']):.2f} ({r['torque_over_limit_s']:.2f} s over){_stop(r)} of the limits; "
                    f"exceeded: {', '.join(s['limits_exceeded']) or 'none'}",
                    flush=True,
                )
                if args.png and arm == arms[0] and (policy is not None or _policy(case) is None):
                    from task_compiler.playback.render import render_replay

                    print(f"  frames: {render_replay(pb, REPO / 'docs' / 'img' / f'playback-{case}.png')}", flush=True)
    # the rows run here replace every old row of their (case, arm), whichever policy it had; the
    # others stay, each with its date
    ran = {(r["case"], r["arm"]) for r in rows}
    kept = json.loads(RESULTS.read_text())["rows"] if RESULTS.is_file() else []
    for r in rows:
        r["date"] = time.strftime("%Y-%m-%d")
    rows = [r for r in kept if (r["case"], r["arm"]) not in ran] + rows
    write(rows, args.track)


if __name__ == "__main__":
    main()
