"""Why hands sink into the table under exploring actions, and what stops it.

    python bench/bench_penetration.py [BUNDLE] [--steps 20000]

The stress benchmark's smooth random actions (bang-bang stretches, a restart from the pre-grasp
every 100 steps) on one bundle (default: sphere-pass onto Adroit, compiled into a temporary
folder), with the wrist servos' limits set in memory: unlimited (``wrist_arm = "none"``, the
compiled default, TCDM's wrist); each arm class of ``robots/wrist.WRIST_ARMS`` (``compile
--wrist-arm``), its targets' rate limit applied as ``TaskEnv.step`` does; franka's force and
torque limits alone (targets that jump: the model of schema 7); franka's and a stiffer table contact (solref time constant); franka's with the
hand's own wrist servos (joints between the mount and the palm: D'Hand's, Adroit's) limited to its
torque too. For each: the
deepest palm-table (a hand geom no finger joint moves) and finger-table penetration, the
object-table/floor penetration, the steps with the object above 10 m/s, and at the deepest
hand-table contact the contact's normal force, the wrist actuators' forces and torques and the geom.
"""

from __future__ import annotations

import argparse
import os
import tempfile
from pathlib import Path

import numpy as np
from _common import REPO, Results
from bench_stress import SPEED_MAX, palm_and_fingers  # the stress benchmark's blow-up speed and hand split

from task_compiler.robots.wrist import WRIST_ARMS, hand_wrist_joints

#: (name, arm class or None for unlimited, table solref time constant or None for the scene's,
#: the hand's own wrist servos (its joints between the mount and the palm) limited to the arm's torque too,
#: the wrist targets' rate limit (the arm's flange speed and turn))
VARIANTS = (
    ("wrist unlimited", None, None, False, False),
    *((f"wrist as {a}", a, None, False, True) for a in WRIST_ARMS),
    ("wrist as franka, force and torque limits alone", "franka", None, False, False),
    ("wrist as franka, table solref 0.008 s", "franka", 0.008, False, True),
    ("wrist and the hand's own wrist as franka", "franka", None, True, True),
)


def probe(bundle: str, steps: int, arm: str | None, timeconst: float | None, hand_wrist: bool = False, rate: bool = True, seed: int = 0) -> dict:
    import mujoco

    from task_compiler.runtime.env import TaskEnv
    from task_compiler.runtime.kernels import rate_limit, wrist_rate_groups

    env = TaskEnv(bundle)
    m = env.model
    mount = {m.joint(n).id for n in env.bundle.manifest["robot"]["wrist_joints"]}  # the robot table's 6 mount joints
    wrist = [i for i in range(m.nu) if m.actuator_trnid[i, 0] in mount]
    m.actuator_forcelimited[wrist] = arm is not None
    if arm is not None:
        lim = WRIST_ARMS[arm]
        for i in wrist:
            cap = lim.cap(m.jnt_type[m.actuator_trnid[i, 0]] == mujoco.mjtJoint.mjJNT_SLIDE)
            m.actuator_forcerange[i] = [-cap, cap]
    limits = {"robot": {"wrist_joints": env.bundle.manifest["robot"]["wrist_joints"], "wrist_limits": WRIST_ARMS[arm].to_dict()}} if arm is not None and rate else {"robot": {}}
    groups = wrist_rate_groups(m, limits, m.opt.timestep * env.substeps)
    robot = env.bundle.manifest["robot"]
    own_joints = set(hand_wrist_joints(m, robot["wrist_joints"], [g for _, g in robot["fingertips"].values()]))
    own = [i for i in range(m.nu) if m.joint(int(m.actuator_trnid[i, 0])).name in own_joints]
    if hand_wrist and arm is not None:
        m.actuator_forcelimited[own] = 1
        m.actuator_forcerange[own] = [-WRIST_ARMS[arm].torque, WRIST_ARMS[arm].torque]
    palm, finger = palm_and_fingers(env)
    table = env.index.table_geom
    floors = [g for g in range(m.ngeom) if m.geom(g).name == "floor"]
    if timeconst is not None:
        m.geom_solref[[table, *floors]] = [timeconst, 1.0]
    hand = env.index.hand_geoms(m)
    obj = set(env.obj_geoms.tolist())
    rng = np.random.default_rng(seed)
    x = rng.uniform(-1, 1, m.nu)
    f6 = np.zeros(6)
    out = {"hand_table": 0.0, "palm_table": 0.0, "finger_table": 0.0, "object_support": 0.0, "at": None, "fast": 0}
    vel = np.zeros(6)
    for k in range(steps):
        if k % 100 == 0:
            env.reset(seed=int(rng.integers(1 << 30)))
        x = 0.85 * x + 0.15 * rng.normal(0, 1.5, m.nu)
        a = np.sign(x) if (k // 10) % 4 == 3 else np.clip(x, -1, 1)
        d = env.data
        prev = d.ctrl.copy()
        d.ctrl[:] = env.ctrl_mid + a * env.ctrl_half
        if groups:
            rate_limit(d.ctrl, prev, groups)
        env._physics(prev)
        mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_BODY, env.obj_body, vel, 0)
        out["fast"] += bool(np.linalg.norm(vel[3:]) > SPEED_MAX)
        for i in range(d.ncon):
            c = d.contact[i]
            g1, g2 = int(c.geom1), int(c.geom2)
            if (g1 == table and g2 in hand) or (g2 == table and g1 in hand):
                part = "palm_table" if (g2 if g1 == table else g1) in palm else "finger_table"
                out[part] = max(out[part], -c.dist)
                if -c.dist > out["hand_table"]:
                    mujoco.mj_contactForce(m, d, i, f6)
                    out["hand_table"] = -c.dist
                    out["at"] = (m.geom(g2 if g1 == table else g1).name, float(f6[0]), d.actuator_force[wrist].round(1).tolist())
            if ((g1 == table or g1 in floors) and g2 in obj) or ((g2 == table or g2 in floors) and g1 in obj):
                out["object_support"] = max(out["object_support"], -c.dist)
    out["wrist"] = [m.actuator(i).name for i in wrist]
    out["hand_wrist"] = [m.actuator(i).name for i in own]
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("bundle", nargs="?")
    ap.add_argument("--steps", type=int, default=20000)
    args = ap.parse_args()
    os.environ.setdefault("MUJOCO_GL", "egl")
    with tempfile.TemporaryDirectory() as tmp:
        bundle = args.bundle
        if bundle is None:
            from task_compiler.pipeline import Cache, compile_task

            bundle = str(compile_task(REPO / "raw_data" / "tasks" / "sphere-pass.toml", "adroit", Path(tmp) / "out", Cache(Path(tmp) / "cache")).bundle)
        print(f"{bundle}: {args.steps} smooth random control steps per variant")
        label = "sphere-pass-adroit" if args.bundle is None else f"{Path(bundle).parent.parent.name}-{Path(bundle).parent.name}"
        res = Results(f"penetration-{label}", "Stress", f"Hand-table penetration under {args.steps} smooth random control steps, {label}, with the model changed in memory")
        rows = []
        for name, arm, tc, hand_wrist, rate in VARIANTS:
            r = probe(bundle, args.steps, arm, tc, hand_wrist, rate)
            geom, force, acts = r["at"] or ("-", 0.0, [])
            rows.append({"variant": name, **{k: v for k, v in r.items() if k != "at"}, "deepest_geom": geom, "normal_force_n": force, "wrist_forces": acts})
            res.add(f"{name}: deepest palm-table penetration", r["palm_table"] * 1000, "mm", f"fingers {r['finger_table'] * 1000:.1f} mm")
            res.add(f"{name}: deepest hand-table penetration", r["hand_table"] * 1000, "mm", f"normal force {force:.0f} N on {geom}; object above {SPEED_MAX:g} m/s on {r['fast']} steps")
            print(
                f"{name:38s} palm-table {r['palm_table'] * 1000:6.1f} mm, finger-table {r['finger_table'] * 1000:6.1f} mm, "
                f"object-table/floor {r['object_support'] * 1000:6.1f} mm, object above {SPEED_MAX:g} m/s on {r['fast']} steps; "
                f"deepest: {geom}, normal force {force:7.0f} N, wrist actuators {dict(zip(r['wrist'], acts))}",
                flush=True,
            )
        res.write(bundle=str(bundle), steps=args.steps, rows=rows)


if __name__ == "__main__":
    main()
