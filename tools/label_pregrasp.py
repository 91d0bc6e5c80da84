"""Developer tool: how the embedded tasks' pre-grasp labels were authored.

Solves fingertip targets (offsets from the object start position, task-frame axes) for the Adroit
hand with mink, with collision avoidance between the hand and the object and table,
then prints a [pregrasp.joints] table to paste into the task file. The compiler
itself reads only the joint values; this tool uses mink
(installed with the package).

    python tools/label_pregrasp.py raw_data/tasks/crackerbox-lift.toml \
        --tip th=0,-0.047,0.16 --tip ff=-0.03,0.047,0.16 ... [--png out.png]
"""

from __future__ import annotations

import argparse
import os

import mink
import mujoco
import numpy as np

from task_compiler.bundle.scene import OBJECT_BODY, OBJECT_JOINT, TABLE_GEOM, build_scene
from task_compiler.objects import stage as objects_stage
from task_compiler.paths import cache_dir
from task_compiler.pipeline import STAGES, Cache, context
from task_compiler.robots import get_robot
from task_compiler.sources import stage as source_stage
from task_compiler.taskspec import load_task_file


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("task")
    ap.add_argument("--tip", action="append", default=[], help="finger=dx,dy,dz from the object start position, task axes [m]")
    ap.add_argument("--init", action="append", default=[], help="joint=value initial guess")
    ap.add_argument("--clearance", type=float, default=0.004)
    ap.add_argument("--iters", type=int, default=1500)
    ap.add_argument("--approach", default="0,0,0.06", help="phase-1 offset of every target, solved without collisions [m]")
    ap.add_argument("--png")
    args = ap.parse_args()

    spec = load_task_file(args.task)
    robot = get_robot(spec.robot)
    cache = Cache(cache_dir())
    ctx = context(spec, robot)
    for name in ("source", "objects"):
        ctx.dirs[name], _ = cache.run(ctx.keys[name], lambda o, name=name: dict(STAGES)[name].run(ctx, o))
    src, objd = ctx.dirs["source"], ctx.dirs["objects"]
    demo, obj = source_stage.load(src), objects_stage.load(objd)
    p0, q0 = demo.trajectory.position[0], demo.trajectory.quaternion[0]
    sspec, _ = build_scene(robot, obj, objd, spec.control, np.zeros(robot.nq), np.concatenate([p0, q0]))
    # weld the object at its start pose for IK
    sspec.delete(sspec.joint(OBJECT_JOINT))
    sspec.body(OBJECT_BODY).pos = p0
    sspec.body(OBJECT_BODY).quat = q0
    model = sspec.compile()
    cfg = mink.Configuration(model)
    for kv in args.init:
        k, v = kv.split("=")
        cfg.data.qpos[model.joint(k).qposadr[0]] = float(v)
    cfg.update()
    tasks, targets = [], []
    for t in args.tip:
        finger, xyz = t.split("=")
        targets.append(p0 + np.array([float(x) for x in xyz.split(",")]))
        tasks.append(mink.FrameTask(robot.fingertips[finger][0], "site", position_cost=1.0, orientation_cost=0.0))
    approach = np.array([float(x) for x in args.approach.split(",")])
    posture = mink.PostureTask(model, cost=1e-3)
    posture.set_target_from_configuration(cfg)
    tasks.append(posture)
    hand_geoms = [model.geom(g).name for g in range(model.ngeom) if model.geom_contype[g] and model.body(model.geom_bodyid[g]).name not in (OBJECT_BODY, "table", "world")]
    obj_geoms = [model.geom(g).name for g in range(model.ngeom) if model.body(model.geom_bodyid[g]).name == OBJECT_BODY and model.geom_contype[g]]
    limits = [
        mink.ConfigurationLimit(model),
        # bounded steps, so no step jumps past the collision detection distance
        mink.VelocityLimit(model, {n: (0.5 if n.startswith("ART") else 2.0) for n in robot.joints}),
        mink.CollisionAvoidanceLimit(model, [(hand_geoms, obj_geoms + [TABLE_GEOM])], minimum_distance_from_collisions=args.clearance, collision_detection_distance=0.05),
    ]
    dt = 0.02
    # phase 1: targets offset away from the object, no collision limit (gets the hand over the object)
    for task, target in zip(tasks, targets):
        task.set_target(mink.SE3.from_translation(target + approach))
    for _ in range(args.iters // 3):
        cfg.integrate_inplace(mink.solve_ik(cfg, tasks, dt, "daqp", damping=1e-3, limits=limits[:2]), dt)
    # phase 2: the real targets, hand-object/table clearance as a penalty (recovers from penetration)
    from scipy.optimize import least_squares

    qadr = np.array([model.joint(n).qposadr[0] for n in robot.joints])
    lo = np.array([model.jnt_range[model.joint(n).id][0] for n in robot.joints])
    hi = np.array([model.jnt_range[model.joint(n).id][1] for n in robot.joints])
    sites = [model.site(robot.fingertips[t.split("=")[0]][0]).id for t in args.tip]
    pairs = [(model.geom(a).id, model.geom(b).id) for a in hand_geoms for b in obj_geoms + [TABLE_GEOM]]
    pairs += [(int(a), int(b)) for a, b in zip(model.pair_geom1, model.pair_geom2)]  # finger-finger pairs
    data = cfg.data
    q_start = data.qpos[qadr].copy()
    fromto = np.zeros(6)

    limited = np.nonzero(model.tendon_limited)[0]
    t_lo, t_hi = model.tendon_range[limited, 0], model.tendon_range[limited, 1]

    def residual(q):
        data.qpos[qadr] = q
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        mujoco.mj_tendon(model, data)
        r = [(data.site_xpos[s] - t) for s, t in zip(sites, targets)]
        pen = [max(0.0, args.clearance - mujoco.mj_geomDistance(model, data, a, b, 0.05, fromto)) * 10.0 for a, b in pairs]
        length = data.ten_length[limited]
        ten = 100.0 * (np.maximum(0.0, t_lo - length) + np.maximum(0.0, length - t_hi))  # coupled finger joints
        return np.concatenate([np.ravel(r), pen, ten, 1e-3 * (q - q_start)])

    sol = least_squares(residual, np.clip(q_start, lo, hi), bounds=(lo, hi), diff_step=1e-4, max_nfev=args.iters)
    residual(sol.x)
    cfg.update(data.qpos)
    for t, task in zip(args.tip, tasks):
        err = np.linalg.norm(task.compute_error(cfg)[:3])
        print(f"# {t.split('=')[0]}: residual {err * 1000:.1f} mm")
    print("[pregrasp.joints]")
    for name in robot.joints:
        print(f"{name} = {cfg.data.qpos[model.joint(name).qposadr[0]]:.4f}")
    if args.png:
        os.environ.setdefault("MUJOCO_GL", "egl")
        from PIL import Image

        mujoco.mj_forward(model, cfg.data)
        with mujoco.Renderer(model, 480, 640) as r:
            imgs = []
            for cam in ("front", "side", "top"):
                r.update_scene(cfg.data, camera=cam)
                imgs.append(r.render())
        Image.fromarray(np.concatenate(imgs, axis=1)).save(args.png)


if __name__ == "__main__":
    main()
