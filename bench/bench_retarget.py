"""Retargeting self-consistency and throughput, per robot, one thread.

    python bench/bench_retarget.py [--frames 120] [--clips 5] [--robots adroit,leap,allegro,inspire] [--ik mink,pink,placo]

Random smooth joint trajectories (cubic through 5 random poses in the middle 60 % of each
joint's range) -> forward kinematics -> the robot's own keypoints -> retarget -> fingertip
residuals. Targets: median <= 1 mm, p95 <= 3 mm; Adroit >= 1500 frames/s. With several --ik
backends: each one's figures, joint-limit violations (frames x joints outside a range), and the
fingertip distance between its solution and the first backend's (goal: median <= 0.5 mm).
"""

from __future__ import annotations

import argparse
import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402 - after the thread settings
from _common import Results  # noqa: E402
from scipy.interpolate import CubicSpline  # noqa: E402

from task_compiler.retarget.ik import RetargetConfig, Retargeter, fk_keypoints  # noqa: E402
from task_compiler.retarget.keypoints import KeypointTrajectory  # noqa: E402
from task_compiler.robots import BUILTIN, get_robot  # noqa: E402


def smooth_trajectory(robot, frames: int, rng) -> np.ndarray:
    m = robot.build().compile()
    lo, hi = m.jnt_range[[m.joint(n).id for n in robot.joints]].T
    keys = rng.uniform(lo + 0.2 * (hi - lo), hi - 0.2 * (hi - lo), size=(5, robot.nq))
    return np.clip(CubicSpline(np.linspace(0, frames - 1, 5), keys, axis=0)(np.arange(frames)), lo, hi)


def _tips(robot, qpos: np.ndarray) -> np.ndarray:
    kp, names = fk_keypoints(robot, qpos)
    return kp[:, [names.index(k[0]) for k in robot.keypoints if k[0].endswith("_tip")]]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=120)
    ap.add_argument("--clips", type=int, default=5)
    ap.add_argument("--robots", default=",".join(BUILTIN), help="comma-separated; allegro, leap, inspire need HANDS_ROOT")
    ap.add_argument("--ik", default="mink", help="comma-separated backends: mink, pink, placo (the first is the one the others are compared with)")
    args = ap.parse_args()
    backends = args.ik.split(",")
    title = f"Retargeting self-consistency: {args.clips} clips x {args.frames} frames of random smooth joint motion -> FK -> IK, one thread"
    out = Results("retarget" if backends == ["mink"] else "retarget-" + "-".join(backends), "Retargeting and planning", title)
    rows = []
    print(f"{args.clips} clips x {args.frames} frames per robot, 1 mm iteration tolerance; 'vs {backends[0]}': fingertip distance between the two backends' solutions")
    print(f"{'robot':8s} {'ik':6s} {'median mm':>10s} {'p95 mm':>8s} {'max mm':>8s} {'over 3mm':>9s} {'iters':>6s} {'frames/s':>9s} {'limit viol':>10s} {'vs ' + backends[0] + ' med/p95 mm':>20s}")
    for name in args.robots.split(","):
        robot = get_robot(name)
        m = robot.build().compile()
        lo, hi = m.jnt_range[[m.joint(n).id for n in robot.joints]].T
        clips = []
        rng = np.random.default_rng(0)
        for _ in range(args.clips):
            q = smooth_trajectory(robot, args.frames, rng)
            clips.append(fk_keypoints(robot, q) + (q,))
        first = None
        for ik in backends:
            rt = Retargeter(robot, source=robot, config=RetargetConfig(table=False, ik=ik))
            res, secs, iters, over, viol, sols = [], 0.0, [], 0, 0, []
            for kp, names, q in clips:
                r = rt.trajectory(KeypointTrajectory(kp, names, 30.0), q0=q[0])
                res.append(r.residuals.ravel())
                secs += r.seconds
                iters.append(r.iterations.mean())
                over += len(r.frames_over)
                viol += int(np.sum((r.qpos < lo - 1e-9) | (r.qpos > hi + 1e-9)))
                sols.append(r.qpos)
            tips = np.concatenate([_tips(robot, s) for s in sols])
            if first is None:
                first, vs = tips, "-"
            else:
                gap = np.linalg.norm(tips - first, axis=-1)
                vs = f"{np.median(gap) * 1e3:.4f} / {np.percentile(gap, 95) * 1e3:.4f}"
            res = np.concatenate(res)
            fps = args.clips * args.frames / secs
            print(
                f"{name:8s} {ik:6s} {np.median(res) * 1e3:10.3f} {np.percentile(res, 95) * 1e3:8.3f} {res.max() * 1e3:8.3f} {over:9d} {np.mean(iters):6.2f} {fps:9.0f} {viol:10d} {vs:>20s}", flush=True
            )
            med, p95 = float(np.median(res) * 1e3), float(np.percentile(res, 95) * 1e3)
            rows.append({"robot": name, "ik": ik, "median_mm": med, "p95_mm": p95, "max_mm": float(res.max() * 1e3), "over_3mm": over, "frames_per_s": fps, "limit_violations": viol, "vs_first": vs})
            note = f"max {res.max() * 1e3:.3f} mm, {over} frames over 3 mm, {fps:.0f} frames/s"
            note += (f", {viol} limit violations" if viol else "") + (f", {vs} mm from {backends[0]}" if vs != "-" else "")
            out.add(f"{name}, {ik}: fingertip residual median / p95", f"{med:.3f} / {p95:.3f}", "mm", note)
    out.write(rows=rows)


if __name__ == "__main__":
    main()
