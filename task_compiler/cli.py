"""Command line: thin commands over library functions. Errors are one line; --debug shows the traceback."""

from __future__ import annotations

import argparse
import json
import logging
import sys
from pathlib import Path

from task_compiler import __version__
from task_compiler.errors import TaskCompilerError


def _cache(args):
    from task_compiler.paths import cache_dir
    from task_compiler.pipeline import Cache

    return Cache(cache_dir(args.cache))


def _task_file(args):
    """A task file path, or a TaskSpec for tasks compiled from data (ADROIT demonstrations)."""
    from task_compiler import catalog, resolve
    from task_compiler.paths import raw_data_dir
    from task_compiler.sources import adroit
    from task_compiler.taskspec import find_task
    from task_compiler.types import TaskId

    p = Path(args.task)
    if p.suffix not in (".toml", ".npz") and not p.is_file():
        tid = str(TaskId.parse(args.task))
        if getattr(args, "adroit_env", None) or (tid in adroit.TASKS and args.adroit_data):
            return adroit.task_spec(tid, args.adroit_data, args.adroit_env, args.demo, args.max_seconds)
        try:
            embedded = (raw_data_dir(args.raw_data) / "tasks" / f"{tid}.toml").is_file()
        except TaskCompilerError:  # no raw_data folder: catalog ids still work
            embedded = False
        if tid in catalog.CATALOG and not embedded:
            paths = resolve.DataPaths(args.tcdm_root, args.adroit_data, args.grab_root, args.mano_dir, args.grab_sequence)
            return resolve.resolve(tid, paths, args.demo, args.max_seconds)
    if p.suffix in (".toml", ".npz") or p.is_file():
        return find_task(args.task, Path("."))
    return find_task(args.task, raw_data_dir(args.raw_data))


def cmd_compile(args) -> int:
    from task_compiler.paths import output_dir
    from task_compiler.pipeline import compile_task, load_spec

    task = load_spec(_task_file(args), args.tcdm_root, args.tcdm_decompose, allow_outside=args.allow_outside)
    if args.grasp:  # a Learned pre-grasp from GrabNet predictions
        from task_compiler.sources import grabnet

        task = grabnet.with_grasps(task, args.grasp, args.mano_dir, args.grasp_index)
    res = compile_task(task, args.robot, output_dir(args.out), _cache(args), allow_warnings=not args.strict, tcdm_root=args.tcdm_root, fidelity=args.fidelity)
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
    rows = compile_suite(args.suite, args.robot, output_dir(args.out), cache_dir(args.cache), args.jobs, data)
    print(summary(rows, time.perf_counter() - t0))
    return 1 if any(r.status == "FAIL" for r in rows) else 0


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

    for st in status(_task_file(args), args.robot, output_dir(args.out), _cache(args), tcdm_root=args.tcdm_root):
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
    from task_compiler.train.ppo import PPOConfig, TrainConfig, train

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
        vec_env=args.vec_env,
        ppo=PPOConfig(warm_start=not args.no_warm_start),
    )
    path = train(cfg)
    print(f"policy: {path}  (TensorBoard: tensorboard --logdir {Path(args.out) / 'tb'})")
    if args.plot:
        from task_compiler.train.plot import plot_learning_curves

        print(f"curves: {plot_learning_curves(Path(args.out), Path(args.out) / 'learning_curves.png', title=str(args.bundle))}")
    return 0


def cmd_eval(args) -> int:
    from task_compiler.train.evaluate import evaluate

    policy = None if args.policy == "hold" else args.policy
    res = evaluate(args.bundle, policy, episodes=args.episodes, seed=args.seed, video=args.video, pregrasp=args.pregrasp)
    print(res.line())
    from task_compiler import catalog
    from task_compiler.bundle.reader import read_manifest, resolve_bundle

    t = catalog.CATALOG.get(read_manifest(resolve_bundle(args.bundle))["task_id"])
    if t is not None and t.paper is not None:
        print(f"paper (PGDM Table 4, 3 seeds, 50M steps): success {t.paper[0]:g} %, error {t.paper[1] * 1000:.2f} mm")
    if args.video:
        print(f"video: {args.video}")
    return 0


def cmd_retarget(args) -> int:
    from task_compiler.retarget.run import retarget_input, write_output
    from task_compiler.robots import get_robot

    robot = get_robot(args.robot, args.robot_model)
    res = retarget_input(args.input, robot, source=args.source, tcdm_root=args.tcdm_root, clearance=args.clearance)
    npz, rep = write_output(Path(args.out), robot, res)
    print(f"{robot.name}: {res.line}")
    print(f"wrote {npz} ({', '.join(res.arrays)}) and {rep}")
    return 0


def cmd_plan(args) -> int:
    from task_compiler.plan.run import plan_bundle

    res = plan_bundle(args.bundle, steps=args.steps, seed=args.seed, iterations=args.iterations, population=args.population)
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


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="task-compiler", description="Compile demonstrations into dexterous manipulation task bundles.")
    p.add_argument("--version", action="version", version=f"task-compiler {__version__}")
    p.add_argument("--debug", action="store_true", help="show tracebacks")
    p.add_argument("-v", "--verbose", action="store_true", help="log progress messages")
    # the same flags after the command name (task-compiler compile X --debug)
    flags = argparse.ArgumentParser(add_help=False)
    flags.add_argument("--debug", action="store_true", default=argparse.SUPPRESS, help="show tracebacks")
    flags.add_argument("-v", "--verbose", action="store_true", default=argparse.SUPPRESS, help="log progress messages")
    _sub = p.add_subparsers(dest="command", required=True)

    class _Sub:
        def add_parser(self, *a, **k):
            return _sub.add_parser(*a, parents=[flags], **k)

    sub = _Sub()

    def common(sp, task=True):
        if task:
            sp.add_argument("task", help="embedded task id (raw_data/tasks/<id>.toml), a task .toml, a TCDM task .npz, or an ADROIT task id (door-open, ...)")
            sp.add_argument("--robot", help="robot name (default: the task file's)")
            sp.add_argument("--tcdm-root", help="TCDM clone for a TCDM task file's object (default TCDM_ROOT, or the file's ../..)")
            sp.add_argument(
                "--adroit-data", help="ADROIT demonstrations for door-open, hammer-strike, spheremedium-relocate: a DAPG .pickle, a D4RL .hdf5 or a Minari dataset folder (default ADROIT_DATA)"
            )
            sp.add_argument("--adroit-env", choices=("door", "hammer", "relocate", "pen"), help="the ADROIT environment (default: detected from the data)")
            sp.add_argument("--demo", type=int, help="which demonstration (default: the best by the task's success measure)")
            sp.add_argument("--grab-root", help="your GRAB download (holds grab/ and tools/; default GRAB_ROOT)")
            sp.add_argument("--mano-dir", help="folder with mano/MANO_RIGHT.pkl, your licensed copy (default MANO_DIR)")
            sp.add_argument("--grab-sequence", help="the GRAB sequence file (default: the task's sequence, first subject found under GRAB_ROOT/grab/)")
            sp.add_argument("--max-seconds", type=float, help="longest manipulation window taken from a demonstration [s]")
        sp.add_argument("--out", help="bundle root (default: ./compiled_tasks or TASK_COMPILER_OUTPUT)")
        sp.add_argument("--cache", help="pipeline cache (default: ~/.cache/task-compiler or TASK_COMPILER_CACHE)")
        sp.add_argument("--raw-data", help="folder of embedded tasks (default: ./raw_data or TASK_COMPILER_RAW_DATA)")

    sp = sub.add_parser("compile", help="compile a task into a bundle")
    common(sp)
    sp.add_argument("--strict", action="store_true", help="fail on validation warnings too")
    sp.add_argument("--plan", action="store_true", help="also plan and verify the approach to the pre-grasp (a new bundle version with approach_* arrays)")
    sp.add_argument("--allow-outside", action="store_true", help="let a task file's mesh lie outside its folder")
    sp.add_argument(
        "--fidelity",
        choices=("tcdm", "compiler"),
        default=None,
        help="a TCDM task file: tcdm (default on its own robot: TCDM's models, physics and s_0, step for step) or compiler (our models, repaired pre-grasp)",
    )
    sp.add_argument("--tcdm-decompose", choices=("as-is", "coacd"), default="as-is", help="a TCDM object's collision: its convex pieces as TCDM simulated them (default), or coacd on its visual mesh")
    sp.add_argument("--grasp", help="GrabNet predictions (.npz, format in sources/grabnet.py): the pre-grasp comes from them (Learned)")
    sp.add_argument("--grasp-index", type=int, help="which prediction (default: each is solved, the best by the pre-grasp score wins)")
    sp.add_argument("--allow-warnings", action="store_false", dest="strict", help="keep bundles with warnings (default)")
    sp.set_defaults(fn=cmd_compile)
    sp = sub.add_parser("compile-all", help="compile a TCDM suite in parallel and print a summary table")
    common(sp, task=False)
    sp.add_argument("--suite", choices=("tcdm30", "tcdm50"), default="tcdm30")
    sp.add_argument("--robot", help="one robot for every task (default: each task's own)")
    sp.add_argument("-j", "--jobs", type=int, default=2, help="worker processes (default 2)")
    sp.add_argument("--tcdm-root", help="TCDM clone (default TCDM_ROOT)")
    sp.add_argument("--adroit-data", help="ADROIT demonstrations (default ADROIT_DATA)")
    sp.add_argument("--grab-root", help="GRAB download (default GRAB_ROOT)")
    sp.add_argument("--mano-dir", help="MANO model folder (default MANO_DIR)")
    sp.set_defaults(fn=cmd_compile_all)
    sp = sub.add_parser("list", help="list compiled bundles and their versions")
    common(sp, task=False)
    sp.add_argument("--embedded", action="store_true", help="list the embedded task files instead")
    sp.add_argument("--catalog", action="store_true", help="list the TCDM-50 catalog (ids, objects, sources, TCDM-30)")
    sp.set_defaults(fn=cmd_list)
    sp = sub.add_parser("status", help="say which stages of a task are stale and why")
    common(sp)
    sp.set_defaults(fn=cmd_status)
    sp = sub.add_parser("cache", help="check the stage cache (verify) or remove damaged and stale entries (clean)")
    sp.add_argument("action", choices=("verify", "clean"))
    sp.add_argument("--cache", help="cache folder (default TASK_COMPILER_CACHE or ~/.cache/task-compiler)")
    sp.set_defaults(fn=cmd_cache)
    sp = sub.add_parser("validate", help="verify a bundle's hashes and run the validation gate")
    sp.add_argument("bundle", help="bundle folder (a version, or task/robot for its LATEST)")
    sp.add_argument("--strict", action="store_true", help="fail on warnings too")
    sp.set_defaults(fn=cmd_validate)
    sp = sub.add_parser("show", help="summarise a bundle; --png renders its pre-grasp")
    sp.add_argument("bundle")
    sp.add_argument("--json", action="store_true", help="print the whole manifest")
    sp.add_argument("--png", help="write a picture of the pre-grasp to this file")
    sp.add_argument("--camera", default="front", help="scene camera: front, side, top (default front)")
    sp.set_defaults(fn=cmd_show)
    sp = sub.add_parser("render", help="PNG of the pre-grasp and MP4 of the goal trajectory")
    sp.add_argument("bundle")
    sp.add_argument("-o", "--out", help="output path prefix (default renders/<task>-<robot>-<version>)")
    sp.add_argument("--camera", default="front")
    sp.add_argument("--width", type=int, default=640)
    sp.add_argument("--height", type=int, default=480)
    sp.add_argument("--format", default="mp4", choices=["mp4", "gif"])
    sp.add_argument("--no-video", action="store_true", help="only the PNG")
    sp.set_defaults(fn=cmd_render)
    sp = sub.add_parser("train", help="train PPO on a bundle (the paper's hyper-parameters)")
    sp.add_argument("bundle")
    sp.add_argument("--steps", type=int, required=True, help="environment steps")
    sp.add_argument("--seed", type=int, default=0)
    sp.add_argument("--out", default="runs/ppo", help="run folder: checkpoints, TensorBoard logs, policy.zip")
    sp.add_argument("--n-envs", type=int, default=32, help="parallel envs (TCDM's 32; batched in this process, physics on all cores)")
    sp.add_argument("--vec-env", choices=("batched", "subproc"), default="batched", help="batched (default; the pgdm baseline) or TaskEnvs in subprocesses (every baseline)")
    sp.add_argument("--baseline", default="pgdm", choices=["pgdm", "deepmimic", "graff", "curriculum"])
    sp.add_argument("--pregrasp", default="auto", choices=["auto", "initialized", "motion_planned"], help="auto (PGDM's): motion_planned where the bundle has an approach, else initialized")
    sp.add_argument("--eval-every", type=int, default=20_480, help="env steps between deterministic evaluations")
    sp.add_argument("--checkpoint-every", type=int, default=20_480)
    sp.add_argument("--resume", action="store_true", help="continue from the run folder's latest checkpoint")
    sp.add_argument("--no-warm-start", action="store_true", help="do not start the policy mean at the pre-grasp")
    sp.add_argument("--plot", action="store_true", help="write learning_curves.png at the end")
    sp.set_defaults(fn=cmd_train)
    sp = sub.add_parser("eval", help="evaluate a policy: TCDM success and error")
    sp.add_argument("bundle")
    sp.add_argument("policy", help="policy.zip from train, or 'hold' (keep the pre-grasp)")
    sp.add_argument("--episodes", type=int, default=10)
    sp.add_argument("--seed", type=int, default=0)
    sp.add_argument("--pregrasp", default="initialized", choices=["initialized", "motion_planned"])
    sp.add_argument("--video", help="record the first episode to this .mp4 or .gif")
    sp.set_defaults(fn=cmd_eval)
    sp = sub.add_parser("retarget", help="retarget keypoints, a TCDM task's or a bundle's pre-grasp onto a robot")
    sp.add_argument("input", help="keypoint .npz (keypoints, names, fps), TCDM task .npz, or a bundle folder")
    sp.add_argument("--robot", required=True, help="adroit, dhand, dmanus, or a robot spec .toml")
    sp.add_argument("--robot-model", help="TCDM's original model (robots/<name>/base.xml or its folder) for dhand/dmanus")
    sp.add_argument("--source", help="for keypoint files: mano (default) or the robot whose keypoint names they use")
    sp.add_argument("--tcdm-root", help="TCDM clone for a task file's object (default TCDM_ROOT, or the file's ../..)")
    sp.add_argument("--clearance", type=float, default=0.005, help="pre-grasp hand-object clearance [m]")
    sp.add_argument("-o", "--out", required=True, help="output .npz (a .json report is written beside it)")
    sp.set_defaults(fn=cmd_retarget)
    sp = sub.add_parser("plan", help="plan the approach to a bundle's pre-grasp; writes a new bundle version")
    sp.add_argument("bundle")
    sp.add_argument("--steps", type=int, default=40, help="control steps of the approach (TCDM: 40)")
    sp.add_argument("--seed", type=int, default=0)
    sp.add_argument("--iterations", type=int, default=8, help="CEM iterations")
    sp.add_argument("--population", type=int, default=None, help="CEM samples per iteration (default 48)")
    sp.set_defaults(fn=cmd_plan)
    sp = sub.add_parser("plot", help="learning curves (PNG) from a training run's TensorBoard logs")
    sp.add_argument("run", help="the train --out folder")
    sp.add_argument("--png")
    sp.add_argument("--title")
    sp.set_defaults(fn=cmd_plot)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING, format="%(levelname)s: %(message)s")
    try:
        return args.fn(args)
    except TaskCompilerError as e:
        if args.debug:
            raise
        print(f"error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted: no bundle was written", file=sys.stderr)
        return 130
    except PermissionError as e:  # a read-only output, cache or run folder: the user's to fix
        if args.debug:
            raise
        print(f"error: {e.filename or ''}: permission denied; make it writable, or pass --out / --cache (TASK_COMPILER_OUTPUT / TASK_COMPILER_CACHE) to a writable folder", file=sys.stderr)
        return 2
    except Exception as e:  # an unexpected failure: still one line, exit non-zero
        if args.debug:
            raise
        print(f"internal error: {type(e).__name__}: {e} (rerun with --debug for the traceback)", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
