"""A dmanus-sim2real policy on fixed boxes across the range it trained on (PGDM's App. E).

    python bench/bench_sim2real_boxes.py POLICY [--widths 15,19.5,24,28.5,33] [--frictions 0.3,0.5,0.7] [--work DIR]

TCDM's dmanus_sim2real draws the cracker box's contact half-width from U(15, 33) mm and its
sliding friction from U(0.3, 0.7) at every reset (``runtime/randomize.TaskDraws``). This holds
one box at a time instead (``eval --box``: the torsional and rolling friction at their ranges'
middles) and gives the deterministic policy's TCDM success and error on each box of the grid, one
episode each (the env and the policy are deterministic). POLICY is a ``policy.zip`` or a
checkpoint trained on dmanus-sim2real, or ``hold`` (the start held: the floor). The figures go to
``bench/results/sim2real-boxes.json``.
"""

from __future__ import annotations

import argparse
import os
import tempfile
from pathlib import Path

import numpy as np
from _common import Results, tcdm_bundle


def _floats(text: str) -> list[float]:
    return [float(v) for v in text.split(",")]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("policy", help="policy.zip or a checkpoint trained on dmanus-sim2real, or 'hold'")
    ap.add_argument("--widths", type=_floats, default=[15, 19.5, 24, 28.5, 33], help="box half-widths [mm]")
    ap.add_argument("--frictions", type=_floats, default=[0.3, 0.5, 0.7], help="sliding friction")
    ap.add_argument("--work", help="folder for the compiled bundle (default: a temporary one)")
    args = ap.parse_args()
    os.environ.setdefault("MUJOCO_GL", "egl")
    from task_compiler.train.evaluate import evaluate

    policy = None if args.policy == "hold" else Path(args.policy)
    with tempfile.TemporaryDirectory() as tmp:
        bundle = tcdm_bundle("dmanus-sim2real", Path(args.work or tmp))
        rows = []
        print(f"{'half-width mm':>13s} " + " ".join(f"{'friction ' + format(f, 'g'):>22s}" for f in args.frictions))
        for w in args.widths:
            cells = []
            for f in args.frictions:
                r = evaluate(bundle, policy, episodes=1, box=(w / 1000.0, f))
                rows.append({"half_width_mm": w, "friction": f, "success_pct": round(100 * r.success_mean, 2), "error_mm": round(1000 * r.err_mean, 3)})
                cells.append(f"{100 * r.success_mean:6.1f} % / {1000 * r.err_mean:6.2f} mm")
            print(f"{w:13g} " + " ".join(f"{c:>22s}" for c in cells), flush=True)
    succ = np.array([r["success_pct"] for r in rows])
    who = "the hold action" if policy is None else f"policy {policy.name}"
    res = Results("sim2real-boxes", "Playback on an arm", f"dmanus-sim2real on fixed boxes across its range, {who}, one deterministic episode per box")
    res.add("success over the grid: mean / worst box", f"{succ.mean():.1f} / {succ.min():.1f}", "%", f"{len(rows)} boxes: half-widths {args.widths} mm x sliding friction {args.frictions}")
    for r in rows:
        res.add(f"half-width {r['half_width_mm']:g} mm, friction {r['friction']:g}", r["success_pct"], "%", f"error {r['error_mm']:.2f} mm")
    res.write(policy=str(policy) if policy else "hold", rows=rows)


if __name__ == "__main__":
    main()
