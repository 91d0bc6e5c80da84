"""Command line: thin commands over library functions. Errors are one line; --debug shows the traceback."""

from __future__ import annotations

import json
import logging
import os
import sys
from pathlib import Path

from task_compiler.cli_args import build_parser
from task_compiler.errors import TaskCompilerError


def _cache(args):
    from task_compiler.paths import cache_dir
    from task_compiler.pipeline import Cache

    return Cache(cache_dir(args.cache))


def _task_file(args):
    """A task file path, or a TaskSpec for tasks compiled from data (ADROIT demonstrations, GRAB)."""
    from task_compiler import resolve
    from task_compiler.sources import adroit
    from task_compiler.types import TaskId

    p = Path(args.task)
    if p.suffix not in (".toml", ".npz") and not p.is_file():
        tid = str(TaskId.parse(args.task))
        if getattr(args, "adroit_env", None) or (tid in adroit.TASKS and args.adroit_data):
            return adroit.task_spec(tid, args.adroit_data, args.adroit_env, args.demo, args.max_seconds)
    paths = resolve.DataPaths(args.tcdm_root, args.adroit_data, args.grab_root, args.mano_dir, args.grab_sequence)
    return resolve.task_target(args.task, paths, args.raw_data, args.demo, args.max_seconds)


def cmd_compile(args) -> int:
    from task_compiler.paths import output_dir
    from task_compiler.pipeline import compile_task, load_spec

    task = load_spec(_task_file(args), args.tcdm_root, args.tcdm_decompose, allow_outside=args.allow_outside)
    if args.grasp:  # a Learned pre-grasp from GrabNet predictions
        from task_compiler.sources import grabnet

        task = grabnet.with_grasps(task, args.grasp, args.mano_dir, args.grasp_index)
    res = compile_task(
        task,
        args.robot,
        output_dir(args.out),
        _cache(args),
        allow_warnings=not args.strict,
        tcdm_root=args.tcdm_root,
        fidelity=args.fidelity,
        hand_spec=args.hand_spec,
        wrist_arm=args.wrist_arm,
        tcdm_start=args.tcdm_start_velocity,
        retime=args.retime,
        pregrasp_clearance=args.pregrasp_clearance,
        wrist_servo=args.wrist_servo,
    )
    hits = ", ".join(f"{k} {'cached' if v else 'ran'}" for k, v in res.hits.items())
    if res.report_table:
        print(res.report_table)
    print(f"{res.status}: {res.bundle}  ({res.seconds:.2f} s; {hits})")
    for w in res.warnings:
        print(f"warning: {w}", file=sys.stderr)
    if args.plan:
        return _plan_after_compile(res.bundle, args.strict)
    return 0


def _plan_after_compile(bundle: Path, strict: bool) -> int:
    """Plan the approach of a freshly validated bundle (skipped when it already has one). A plan
    that does not verify is a warning (the bundle still runs with pregrasp='initialized'), an
    error with --strict."""
    from task_compiler.bundle.reader import read_bundle
    from task_compiler.plan.run import plan_bundle

    b = read_bundle(bundle)
    if "planned_qpos" in b.arrays:
        print("approach: TCDM profile: motion_planned starts from the TCDM file's planned state (TCDM's own), no planning")
        return 0
    if "approach_actions" in b.arrays:
        print(f"approach: already planned ({b.manifest.get('approach', {}).get('verification', {}).get('phase_failed') or 'verified'})")
        return 0
    res = plan_bundle(bundle)
    if res.up_to_date:
        print(f"approach: up to date: {res.bundle} (planned from {b.version} with these settings)")
        return 0
    print(f"{res.verification.line()}  ({res.seconds:.1f} s)")
    if res.bundle is not None:
        print(f"written: {res.bundle}  (the approach, as a new version)")
        return 0
    msg = f"{bundle}: the approach to the pre-grasp was not verified (failed in {res.verification.phase_failed}); the bundle runs with pregrasp='initialized'"
    if strict:
        print(f"error: {msg}; drop --strict to keep it, or check the pre-grasp (task-compiler show --png)", file=sys.stderr)
        return 1
    print(f"warning: {msg}", file=sys.stderr)
    return 0


def cmd_compile_all(args) -> int:
    import time

    from task_compiler import resolve
    from task_compiler.compile_all import compile_suite, summary
    from task_compiler.paths import cache_dir, output_dir

    data = resolve.DataPaths(args.tcdm_root, args.adroit_data, args.grab_root, args.mano_dir)
    t0 = time.perf_counter()
    launcher = None if args.launcher == "local" else _launcher(args, output_dir(args.out))
    tasks = args.tasks.split(",") if args.tasks else None
    from tqdm import tqdm

    from task_compiler.compile_all import row_line

    rows = compile_suite(args.suite, args.robot, output_dir(args.out), cache_dir(args.cache), args.jobs, data, launcher=launcher, tasks=tasks, on_row=lambda r: tqdm.write(row_line(r)))
    print(summary(rows, time.perf_counter() - t0))
    return 1 if any(r.status == "FAIL" for r in rows) else 0


def _launcher(args, folder: Path):
    from task_compiler.launch import make_launcher

    return make_launcher(args.launcher, workers=args.jobs, address=args.address, num_cpus=getattr(args, "cpus_per_run", 1.0), folder=folder, partition=args.partition, time_min=args.time_min)


def cmd_sweep(args) -> int:
    from task_compiler import resolve
    from task_compiler.paths import cache_dir
    from task_compiler.train.sweep import expand_tasks, summarise, sweep

    data = resolve.DataPaths(args.tcdm_root, args.adroit_data, args.grab_root, args.mano_dir)
    out = Path(args.out)
    results = sweep(expand_tasks(args.tasks), args.robot, args.seeds, args.steps, _launcher(args, out), out, cache_dir(args.cache), data, args.n_envs, args.checkpoint_every, args.eval_episodes)
    for r in summarise(results):
        paper = "" if r["paper_success"] is None else f"  (paper: {100 * r['paper_success']:.0f} %, {1000 * r['paper_error_m']:.2f} mm)"
        print(f"{r['task']:24s} {r['seeds']} seeds x {r['steps']} steps: success {100 * r['success_mean']:.1f} ± {100 * r['success_std']:.1f} %, error {1000 * r['error_mean_m']:.2f} mm{paper}")
    print(f"summary: {out / 'summary.md'}, {out / 'summary.csv'}, {out / 'summary.png'}")
    return 0


def cmd_list(args) -> int:
    from task_compiler.bundle.reader import read_manifest
    from task_compiler.bundle.store import list_versions
    from task_compiler.paths import output_dir, raw_data_dir
    from task_compiler.taskspec import embedded_tasks, load_task_file

    if args.catalog:
        from task_compiler import catalog

        print(catalog.table())
        return 0
    if args.embedded:
        for f in embedded_tasks(raw_data_dir(args.raw_data)):
            spec = load_task_file(f)
            print(f"{str(spec.task_id):24s} {spec.robot:8s} {spec.object.shape:9s} {spec.description}")
        return 0
    root = output_dir(args.out)
    rows = []
    for home in sorted(p for p in root.glob("*/*") if p.is_dir()):
        latest = (home / "LATEST").read_text(errors="replace").strip() if (home / "LATEST").is_file() else ""
        for v in list_versions(home):
            m = read_manifest(v)
            rows.append((m["task_id"], m["robot"]["name"], v.name + (" *" if v.name == latest else ""), m["created"], m["build_key"][:12], str(v)))
    if not rows:
        print(f"no bundles under {root} (compile one: task-compiler compile crackerbox-lift)")
        return 0
    head = ("task", "robot", "version", "created", "build key", "path")
    w = [max(len(r[i]) for r in rows + [head]) for i in range(6)]
    for r in [head] + rows:
        print("  ".join(c.ljust(w[i]) for i, c in enumerate(r)))
    print("* = LATEST")
    return 0


def cmd_status(args) -> int:
    from task_compiler.paths import output_dir
    from task_compiler.pipeline import status

    for st in status(_task_file(args), args.robot, output_dir(args.out), _cache(args), tcdm_root=args.tcdm_root, hand_spec=args.hand_spec):
        if st.fresh:
            print(f"{st.stage:8s} fresh")
        else:
            print(f"{st.stage:8s} stale: {'; '.join(st.reasons)}")
    return 0


def cmd_cache(args) -> int:
    """``cache verify``: damaged entries and stale temporary folders; ``cache clean``: remove them."""
    cache = _cache(args)
    damaged, stale = cache.verify()
    for entry, why in damaged:
        print(f"damaged  {entry.relative_to(cache.root)}: {why}")
    for d in stale:
        print(f"stale    {d.relative_to(cache.root)}: temporary folder of a writer that is gone")
    if args.action == "clean":
        n_d, n_s = cache.clean()
        print(f"removed {n_d} damaged entries and {n_s} stale temporary folders from {cache.root}")
    elif not damaged and not stale:
        print(f"{cache.root}: every entry intact, no stale temporary folders")
    return 0


def cmd_validate(args) -> int:
    from task_compiler.bundle.reader import read_bundle
    from task_compiler.bundle.validate import validate
    from task_compiler.plan.run import stored_approach_check

    b = read_bundle(args.bundle, verify=True)
    rep = validate(b.path, b.manifest, dict(b.arrays), extra_checks=[stored_approach_check])
    print(f"{b.path}: hashes ok ({len(b.manifest['files'])} files)")
    print(rep.table())
    if not rep.ok:
        f = rep.failures[0]
        print(f"error: {b.path}: validation failed: {f.name} ({f.value}; limit {f.limit}); recompile after fixing the task file", file=sys.stderr)
        return 1
    if rep.warnings and args.strict:
        print(f"error: {b.path}: {len(rep.warnings)} warning(s) in strict mode", file=sys.stderr)
        return 1
    print("valid" + (f" with {len(rep.warnings)} warning(s)" if rep.warnings else ""))
    return 0


def cmd_show(args) -> int:
    from task_compiler.bundle.reader import read_bundle

    b = read_bundle(args.bundle, verify=True)
    m = b.manifest
    o = m["object"]
    mp = o["mass_properties"]
    print(f"{m['task_id']} on {m['robot']['name']}  {b.version}  (schema {m['schema_version']}, task-compiler {m['compiler']['version']})")
    print(f"  path       {b.path}")
    print(f"  length     {m['length']} control steps of {m['control']['control_dt']:g} s ({m['control']['timestep']:g} s x {m['control']['substeps']})")
    print(f"  object     {o['name']} ({o['shape']}): {mp['mass'] * 1000:.1f} g ({o['mass_source']}, from {o['mass_from']}), {len(o['parts'])} convex parts")
    pos = b.arrays["object_pos"]
    print(f"  motion     start {pos[0].round(3).tolist()} -> end {pos[-1].round(3).tolist()}, max height {pos[:, 2].max():.3f} m")
    if "wrist_limits" in m["robot"]:
        w = m["robot"]["wrist_limits"]
        speed = f"; targets <= {w['speed_m_s']:g} m/s, {w['turn_rad_s']:g} rad/s" if w and w.get("speed_m_s") is not None else ""
        if w and w.get("twist") == "shared":
            speed = f"; targets within {w['velocity_share']:g} of {w['speed_m_s']:g} m/s and {w['turn_rad_s']:g} rad/s, one budget for both"
        if w and w.get("accel_m_s2") is not None:
            speed += f", speeding up within {w['accel_share']:g} of {w['accel_m_s2']:g} m/s^2 and {w['angular_accel_rad_s2']:g} rad/s^2"
        print(f"  wrist      as {w['arm']}: slides <= {w['force_n']:g} N, hinges <= {w['torque_nm']:g} N m{speed}" if w else "  wrist      unlimited servos (wrist_arm none)")
    if "wrist_servo" in m["robot"]:
        s = m["robot"]["wrist_servo"]
        ramp = ", targets ramped over each step" if s.get("targets") == "ramp" else ""
        print(f"  wrist      servos as the {s['arm']}'s flange: slides {s['kp_slide_n_m']:g} N/m, hinges {s['kp_hinge_nm_rad']:g} N m/rad, critically damped{ramp}")
    print("  arrays     " + ", ".join(f"{k} {list(v.shape)}" for k, v in b.arrays.items()))
    for s in m["sources"]:
        print(f"  source     {s['role']}: {s['path']} ({s['licence']}) {s['sha256'][:12]}")
    if args.json:
        print(json.dumps(m, indent=2))
    if args.png:
        from task_compiler.runtime.render import render_pregrasp

        out = render_pregrasp(b, Path(args.png), camera=args.camera)
        print(f"  rendered   {out}")
    return 0


def cmd_render(args) -> int:
    from task_compiler.bundle.reader import read_bundle
    from task_compiler.runtime.render import render_goal, render_pregrasp

    b = read_bundle(args.bundle)
    out = Path(args.out or f"renders/{b.task_id}-{b.robot}-{b.version}")
    png = render_pregrasp(b, out.with_name(out.name + "-pregrasp.png"), camera=args.camera, width=args.width, height=args.height)
    print(f"pre-grasp  {png}")
    if not args.no_video:
        vid = render_goal(b, out.with_name(out.name + f"-goal.{args.format}"), camera=args.camera, width=args.width, height=args.height)
        print(f"goal       {vid}  ({len(b.arrays['time'])} frames)")
    return 0


def cmd_train(args) -> int:
    from dataclasses import replace

    from task_compiler.errors import TaskCompilerError
    from task_compiler.train.ppo import TrainConfig, ppo_config, train

    overrides = {}
    for item in args.ppo_set:
        key, eq, value = item.partition("=")
        if not eq or not key:
            raise TaskCompilerError(f"--set {item!r} is not KEY=VALUE", fix="e.g. --set learning_rate=3e-4")
        overrides[key.strip()] = value.strip()
    ppo = replace(ppo_config(args.preset, overrides), **({"warm_start": False} if args.no_warm_start else {}))

    cfg = TrainConfig(
        bundle=args.bundle,
        steps=args.steps,
        seed=args.seed,
        out=args.out,
        n_envs=args.n_envs,
        baseline=args.baseline,
        pregrasp=args.pregrasp,
        eval_every=args.eval_every,
        checkpoint_every=args.checkpoint_every,
        resume=args.resume,
        overwrite=args.overwrite,
        init_policy=args.init_policy,
        wrist_curriculum=args.wrist_curriculum,
        vec_env=args.vec_env,
        ppo=ppo,
    )
    path = train(cfg)
    print(f"policy: {path}  (TensorBoard: tensorboard --logdir {Path(args.out) / 'tb'})")
    if args.plot:
        from task_compiler.train.plot import plot_learning_curves

        print(f"curves: {plot_learning_curves(Path(args.out), Path(args.out) / 'learning_curves.png', title=str(args.bundle))}")
    return 0


def cmd_eval(args) -> int:
    from task_compiler.train.evaluate import evaluate

    if args.png and not args.diagnose:
        raise TaskCompilerError("--png draws the traced episode", fix="add --diagnose")
    policy = None if args.policy == "hold" else args.policy
    res = evaluate(args.bundle, policy, episodes=args.episodes, seed=args.seed, video=args.video, pregrasp=args.pregrasp, box=args.box)
    print(res.line())
    from task_compiler import catalog
    from task_compiler.bundle.reader import read_manifest, resolve_bundle

    t = catalog.CATALOG.get(read_manifest(resolve_bundle(args.bundle))["task_id"])
    if t is not None and t.paper is not None:
        print(f"paper (PGDM Table 4, 3 seeds, 50M steps): success {t.paper[0]:g} %, error {t.paper[1] * 1000:.2f} mm")
    if args.video:
        print(f"video: {args.video}")
    if args.diagnose:
        from task_compiler.train.diagnose import render_strip, trace_episode

        tr = trace_episode(args.bundle, policy, pregrasp=args.pregrasp, seed=args.seed)
        print("\n".join(tr.summary()))
        if args.png:
            print(f"frames: {render_strip(args.bundle, tr, Path(args.png))}")
    return 0


def cmd_retarget(args) -> int:
    from task_compiler.retarget.run import retarget_input, write_output
    from task_compiler.robots import get_robot

    robot = get_robot(args.robot, args.robot_model, args.hand_spec)
    res = retarget_input(args.input, robot, source=args.source, tcdm_root=args.tcdm_root, clearance=args.clearance, ik=args.ik)
    npz, rep = write_output(Path(args.out), robot, res)
    print(f"{robot.name}: {res.line}")
    print(f"wrote {npz} ({', '.join(res.arrays)}) and {rep}")
    return 0


def cmd_plan(args) -> int:
    from task_compiler.plan.run import plan_bundle

    res = plan_bundle(args.bundle, steps=args.steps, seed=args.seed, iterations=args.iterations, population=args.population)
    if res.up_to_date:
        print(f"up to date: {res.bundle} (this plan, verified: {res.verification.line()})")
        return 0
    print(res.verification.line() + f"  ({res.seconds:.1f} s)")
    if res.bundle is None:
        print(
            f"error: {args.bundle}: the planner could not reach the pre-grasp: it failed in {res.verification.phase_failed}; check the pre-grasp (task-compiler show --png) or raise --iterations",
            file=sys.stderr,
        )
        return 1
    print(f"written: {res.bundle}  (approach_start_qpos, approach_actions {list(res.actions_shape)})")
    return 0


def cmd_plot(args) -> int:
    from task_compiler.train.plot import plot_learning_curves

    print(plot_learning_curves(Path(args.run), Path(args.png or Path(args.run) / "learning_curves.png"), title=args.title or ""))
    return 0


def cmd_playback(args) -> int:
    from task_compiler.bundle.reader import read_bundle
    from task_compiler.playback.run import playback, write
    from task_compiler.playback.scene import Base

    try:
        base = Base.parse(args.base) if args.base else None
    except ValueError as e:
        raise TaskCompilerError(str(e), fix="e.g. --base 0.6,-0.2,0,3.14") from None
    b = read_bundle(args.bundle)
    for k in range(args.episodes):
        out = Path(args.out) if args.episodes == 1 else Path(args.out) / f"episode{k}"
        pb = playback(b, None if args.policy == "hold" else args.policy, args.arm, base, args.track, args.pregrasp, args.seed + k, adapter=args.adapter, mount=args.mount)
        s = write(pb, out, b)
        _say_playback(s, base, out)
        if args.png:
            from task_compiler.playback.render import render_replay

            png = Path(args.png) if args.episodes == 1 else Path(args.png).with_name(f"{Path(args.png).stem}-episode{k}.png")
            print(f"frames: {render_replay(pb, png)}")
    return 0


def _say_playback(s: dict, base, out: Path) -> None:
    r = s["replay"]
    mounted = (f"a {1000 * s['adapter_m']:.0f} mm spacer" if s.get("adapter_m") else "the flange") + (", on the back of its palm" if s.get("mount") == "palm-back" else "")
    drew = f"; the box drawn: half-width {1000 * s['task_draw']['half_width']:.1f} mm, friction {s['task_draw']['friction'][0]:.2f}" if s.get("task_draw") else ""
    print(
        f"{s['arm']} at base {', '.join(f'{v:.3f}' for v in s['base'])} ({'given' if base else 'placed'}), the hand on {mounted}, "
        f"{s['steps']} steps of {s['control_dt'] * 1000:.0f} ms after a lead-in of {s.get('lead_steps', 0)}, following the {s['track']} wrist track{drew}"
    )
    print(f"floating wrist: success {100 * s['floating']['success']:.1f} %, error {s['floating']['error_mm']:.2f} mm; on the arm: success {100 * r['success']:.1f} %, error {r['error_mm']:.2f} mm")
    w = r["wrist_error"]
    print(
        f"wrist tracking: max {w['max_mm']:.2f} mm / {w['max_deg']:.2f} deg, mean {w['mean_mm']:.2f} mm / {w['mean_deg']:.2f} deg; "
        f"IK {s['ik']['max_pos_err_mm']:.3f} mm, joint margin {s['ik']['joint_margin_rad']:.2f} rad"
    )
    print(
        f"peak share of the arm's limits: velocity {max(r['peak_velocity_of_limit']):.2f}, torque {max(r['peak_torque_of_limit']):.2f}"
        + (f", trajectory acceleration {max(s['trajectory']['acceleration_of_limit']):.2f}" if s["trajectory"]["acceleration_of_limit"] else "")
        + (f"; the stop after the episode ({s['stop_steps']} steps): velocity {max(st['peak_velocity_of_limit']):.2f}, torque {max(st['peak_torque_of_limit']):.2f}" if (st := r.get("stop")) else "")
    )
    print("limits exceeded: " + (", ".join(s["limits_exceeded"]) if s["limits_exceeded"] else "none"))
    print(f"wrote {out}: trajectory.npz, trajectory.json, report.json, scene.xml")


#: command name -> its function
COMMANDS = {
    "compile": cmd_compile,
    "compile-all": cmd_compile_all,
    "list": cmd_list,
    "status": cmd_status,
    "cache": cmd_cache,
    "validate": cmd_validate,
    "show": cmd_show,
    "render": cmd_render,
    "train": cmd_train,
    "eval": cmd_eval,
    "retarget": cmd_retarget,
    "plan": cmd_plan,
    "plot": cmd_plot,
    "sweep": cmd_sweep,
    "playback": cmd_playback,
}


def _train_interrupted(args) -> str:
    """What a stopped training run leaves: its newest checkpoint, or none yet."""
    from task_compiler.train.ppo import CHECKPOINTS, checkpoint_steps

    folder = Path(getattr(args, "out", "") or ".") / CHECKPOINTS
    zips = sorted(folder.glob("ppo_*_steps.zip"), key=checkpoint_steps) if folder.is_dir() else []
    if zips:
        return f"interrupted: {folder.parent} keeps its checkpoint at {checkpoint_steps(zips[-1])} steps (train ... --resume continues from it)"
    return f"interrupted before the first checkpoint: {folder.parent} holds no policy yet (train ... --overwrite starts it again)"


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    from task_compiler.constants import GL_BACKENDS

    gl = os.environ.get("MUJOCO_GL")
    if gl is not None and gl.lower() not in GL_BACKENDS:  # MuJoCo's import would fail on it
        print(f"error: MUJOCO_GL={gl!r} is not a backend MuJoCo knows; set it to one of {', '.join(GL_BACKENDS)} (egl for a headless machine) or unset it", file=sys.stderr)
        return 2
    args.fn = COMMANDS[args.command]
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING, format="%(levelname)s: %(message)s")
    try:
        return args.fn(args)
    except TaskCompilerError as e:
        if args.debug:
            raise
        print(f"error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        said = {
            "train": _train_interrupted(args),
            "sweep": "interrupted: finished runs are kept; the same command resumes the others from their checkpoints",
        }
        print(said.get(args.command, "interrupted: nothing half-written was left (outputs are renamed into place when complete)"), file=sys.stderr)
        return 130
    except PermissionError as e:  # a read-only output, cache or run folder: the user's to fix
        if args.debug:
            raise
        print(f"error: {e.filename or ''}: permission denied; make it writable, or pass --out / --cache (TASK_COMPILER_OUTPUT / TASK_COMPILER_CACHE) to a writable folder", file=sys.stderr)
        return 2
    except (NotADirectoryError, FileExistsError) as e:  # a file where a folder goes: the user's to fix
        if args.debug:
            raise
        where = e.filename or ""
        print(f"error: {where}: a file stands where a folder is needed; pass --out / --cache (TASK_COMPILER_OUTPUT / TASK_COMPILER_CACHE) a folder, or move the file", file=sys.stderr)
        return 2
    except OSError as e:
        import errno

        if args.debug:
            raise
        if e.errno in (errno.ENOSPC, errno.EDQUOT):
            print(f"error: {e.filename or ''}: the disk is full; free some space and run again (outputs are renamed into place only when complete)", file=sys.stderr)
            return 2
        print(f"internal error: {type(e).__name__}: {e} (rerun with --debug for the traceback)", file=sys.stderr)
        return 1
    except Exception as e:  # an unexpected failure: still one line, exit non-zero
        if args.debug:
            raise
        print(f"internal error: {type(e).__name__}: {e} (rerun with --debug for the traceback)", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
