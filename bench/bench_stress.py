"""Stress: bundles under an exploring policy. Counts MuJoCo warnings, energy blow-ups and deep penetration.

    python bench/bench_stress.py [--steps 200000] [--embedded] [--tcdm banana_pass1,...|all] [--fidelity tcdm,compiler] [-j 2]
                                 [--results bench/results/stress.jsonl] [--minutes 50] [--work DIR] [--wrist-arm franka] [--unlimited-wrist | --no-rate-limit]

For every bundle (the embedded tasks on Adroit, D'Hand and D'Manus; TCDM task files on their own
robot, in each profile asked for) it drives the runtime's own physics (``TaskEnv._physics``:
the bundle's gravity compensation and stepping, and the wrist targets' rate limit of its
``robot.wrist_limits``, as ``TaskEnv.step`` applies it) with smooth random actions over the full range
(low-pass filtered noise, every fourth stretch of 10 steps bang-bang) from the pre-grasp,
restarting from the pre-grasp every ``--segment`` control steps, without the reward's
termination (an exploring policy is what PPO runs for millions of steps). Per bundle it prints
the count of new MuJoCo warnings (bad qacc / qvel / qpos, buffer overflows) with the first one's
step, kind, body and dof, the steps where the object moved faster than 10 m/s, the deepest
contact penetration past 5 mm, and the steps/s.

``--wrist-arm ARM`` compiles the compiler-profile bundles with the wrist as that arm's
(``compile --wrist-arm``; default the compiler's, ``none``: TCDM's unlimited wrist).
``--unlimited-wrist`` lifts the wrist servos' force limits in memory (the model of ``wrist_arm =
"none"``): with ``--wrist-arm franka``, the same bundles with and without ``robots/wrist.py``'s limits. The palm column is the deepest penetration of a hand geom that no
finger joint moves (palm, wrist, mount) into the table; the finger column the fingers'.
``--no-rate-limit`` keeps the force and torque limits but lets the wrist targets jump (the model of
schema 7): the rate limit's share of the figures.

``--confirm --results FILE`` replays the first warning of every TCDM-profile row in TCDM's
original env (dm_control, whose physics raises PhysicsError on a MuJoCo warning), from the same
start state with the same actions, and prints the step where it raised: whether TCDM's own model
blows up there too.

200k steps on all 105 bundles is hours on two cores: ``--results FILE`` keeps each finished row
(JSON lines, keyed by bundle name, steps, segment and the compiler's commit) so a later run
prints them and runs only the rest; ``--minutes`` stops starting new bundles after that long.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import _common
import numpy as np
from _common import REPO

SPEED_MAX = 10.0  # [m/s]
PENETRATION_MAX = 0.005  # [m]
PALM_MAX = 0.010  # [m]: the palm (or wrist, or mount) no deeper in the table than this


def palm_body(env) -> int:
    """The palm: the deepest body every fingertip hangs from (``mjutil.palm_body``)."""
    from task_compiler.mjutil import palm_body as deepest_common

    m = env.model
    return deepest_common(m, [int(m.geom_bodyid[m.geom(g).id]) for _, g in env.bundle.manifest["robot"]["fingertips"].values()])


def palm_and_fingers(env) -> tuple[set[int], set[int]]:
    """The hand's colliding geoms split at the palm (``palm_body``): the fingers are the bodies
    below it, the palm side is the rest (the palm itself, the hand's own wrist, the forearm, the mount)."""
    from task_compiler.mjutil import is_under

    m = env.model
    palm = palm_body(env)
    hand = env.index.hand_geoms(m)
    finger = {g for g in hand if int(m.geom_bodyid[g]) != palm and is_under(m, int(m.geom_bodyid[g]), palm)}
    return hand - finger, finger


def unlimit_wrist(env) -> None:
    """Lift the wrist servos' force limits in memory: the model of ``wrist_arm = "none"`` (and of
    every bundle before schema 7), from the same pre-grasp."""
    from task_compiler.stepping import WristRate

    env.model.actuator_forcelimited[_common.wrist_actuators(env)] = 0
    env.wrist_rate = WristRate()


def wrist_rate_limited(env, rate_limit: bool = True) -> bool:
    """Whether the wrist targets move within the bundle's rate limit (``TaskEnv.step``'s);
    ``rate_limit=False`` lifts it in memory."""
    from task_compiler.stepping import WristRate

    if not rate_limit:
        env.wrist_rate = WristRate()
    return bool(env.wrist_rate)


def stress(bundle: str, steps: int, segment: int = 100, seed: int = 0, unlimited_wrist: bool = False, rate_limit: bool = True) -> dict:
    import mujoco

    from task_compiler.bundle.validate import PHYSICS_WARNINGS
    from task_compiler.runtime.env import TaskEnv
    from task_compiler.runtime.kernels import rate_limit as limit_rate

    env = TaskEnv(bundle)
    m = env.model
    if unlimited_wrist:
        unlimit_wrist(env)
    limited = wrist_rate_limited(env, rate_limit)
    palm, finger = palm_and_fingers(env)
    table = env.index.table_geom
    rng = np.random.default_rng(seed)
    out = {"bundle": bundle, "steps": steps, "warnings": 0, "first": "", "blowups": 0, "penetration": 0.0, "pair": "", "palm_table": 0.0, "finger_table": 0.0, "unlimited_wrist": unlimited_wrist}
    out["wrist_rate_limited"] = limited
    out["wrist_arm"] = (env.bundle.manifest["robot"].get("wrist_limits") or {}).get("arm", "none")
    ob = env.obj_body
    vel = np.zeros(6)
    t0 = time.perf_counter()
    x = rng.uniform(-1, 1, m.nu)
    for k in range(steps):
        if k % segment == 0:
            env.reset(seed=int(rng.integers(1 << 30)))
            before = env.data.warning.number.copy()
        x = 0.85 * x + 0.15 * rng.normal(0, 1.5, m.nu)
        a = np.sign(x) if (k // 10) % 4 == 3 else np.clip(x, -1, 1)
        d = env.data
        prev = d.ctrl.copy()
        d.ctrl[:] = env.ctrl_mid + a * env.ctrl_half
        if limited:
            limit_rate(d.ctrl, prev, env.wrist_rate)
        env._physics(prev)
        now = d.warning.number
        new = [(n, i) for n, i in PHYSICS_WARNINGS.items() if now[i] > before[i]]
        if new:
            out["warnings"] += 1
            if not out["first"]:
                name, i = new[0]
                idx = int(d.warning[i].lastinfo)
                where = f"dof {idx} ({m.body(int(m.dof_bodyid[idx])).name})" if name in ("mjWARN_BADQACC", "mjWARN_BADQVEL") and 0 <= idx < m.nv else f"info {idx}"
                out["first"] = f"step {k}: {name[7:]} {where}"
            env.reset(seed=int(rng.integers(1 << 30)))  # MuJoCo reset the state: start a new segment
            before = env.data.warning.number.copy()
            continue
        mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_BODY, ob, vel, 0)
        if np.linalg.norm(vel[3:]) > SPEED_MAX:
            out["blowups"] += 1
        if d.ncon:
            for g1, g2, dist in zip(d.contact.geom1[: d.ncon], d.contact.geom2[: d.ncon], d.contact.dist[: d.ncon]):
                other = int(g2) if g1 == table else int(g1) if g2 == table else -1
                if other in palm:
                    out["palm_table"] = max(out["palm_table"], float(-dist))
                elif other in finger:
                    out["finger_table"] = max(out["finger_table"], float(-dist))
            i = int(np.argmin(d.contact.dist[: d.ncon]))
            if -d.contact.dist[i] > out["penetration"]:
                out["penetration"] = float(-d.contact.dist[i])
                g1, g2 = int(d.contact.geom1[i]), int(d.contact.geom2[i])
                out["pair"] = f"{m.geom(g1).name or m.body(int(m.geom_bodyid[g1])).name}~{m.geom(g2).name or m.body(int(m.geom_bodyid[g2])).name}"
    out["rate"] = steps / (time.perf_counter() - t0)
    return out


def segment_actions(nu: int, first: int, segment: int = 100, seed: int = 0) -> tuple[int, np.ndarray]:
    """``stress``' actions from the start of the segment holding step ``first`` (the first
    warning: before it no warning reset drew from the generator) to ``first`` itself."""
    rng = np.random.default_rng(seed)
    x = rng.uniform(-1, 1, nu)
    start, acts = (first // segment) * segment, []
    for k in range(first + 1):
        if k % segment == 0:
            rng.integers(1 << 30)
        x = 0.85 * x + 0.15 * rng.normal(0, 1.5, nu)
        if k >= start:
            acts.append(np.sign(x) if (k // 10) % 4 == 3 else np.clip(x, -1, 1))
    return start, np.array(acts)


def confirm_in_tcdm(stem: str, first: int, segment: int = 100, seed: int = 0) -> tuple[int | None, int | None]:
    """Replay the segment of a TCDM-profile bundle's first warning in TCDM's original env
    (dm_control: its physics raises PhysicsError on a MuJoCo warning) and in ours. Returns the
    step where TCDM's raised (None: it did not) and where ours warned. Both step the physics
    only, as ``stress`` does (no termination)."""
    import tcdm_reference
    from dm_control.rl.control import PhysicsError

    env = tcdm_reference.load(stem)
    env.reset()
    physics, task = env.physics, env.task
    # TCDM's own action -> control mapping (its task's before_step also advances the reference, which ends)
    control = sys.modules[next(c for c in type(task).__mro__ if c.__name__ == "SingleObjectTask").__module__]
    start, acts = segment_actions(physics.model.nu, first, segment, seed)
    theirs = None
    for i, a in enumerate(acts):
        try:
            physics.set_control(control._denormalize_action(physics, a))
            physics.step(env._n_sub_steps)
        except PhysicsError:
            theirs = start + i
            break
    return theirs, start


def _compile_all(args, tmp: Path) -> list[tuple[str, str]]:
    from task_compiler.pipeline import Cache, compile_task

    out_root, cache = tmp / "out", Cache(tmp / "cache")
    found = []
    if args.embedded:
        for toml in sorted((REPO / "raw_data" / "tasks").glob("*.toml")):
            for robot in ("adroit", "dhand", "dmanus"):
                found.append((f"{toml.stem}/{robot}", str(compile_task(toml, robot, out_root, cache, wrist_arm=args.wrist_arm).bundle)))
    if args.tcdm:
        import tcdm_reference

        root = tcdm_reference.tcdm_root()
        if root is None:
            sys.exit("bench_stress: --tcdm needs a TCDM clone (TCDM_ROOT or TASK_COMPILER_REFERENCE)")
        stems = sorted(p.stem for p in (root / "trajectories").glob("*.npz") if p.stem != "dmanus_sim2real") if args.tcdm == "all" else args.tcdm.split(",")
        for fid in args.fidelity.split(","):
            for stem in stems:
                try:
                    arm = args.wrist_arm if fid == "compiler" else None  # the TCDM profile: TCDM's wrist
                    b = compile_task(root / "trajectories" / f"{stem}.npz", None, out_root / fid, cache, tcdm_root=root, fidelity=fid, wrist_arm=arm).bundle
                    found.append((f"{stem} [{fid}]", str(b)))
                except Exception as e:  # noqa: BLE001 - a row, not a crash
                    print(f"{stem} [{fid}]: not compiled: {str(e)[:160]}", flush=True)
    return found


def row_arm(r: dict) -> str:
    """The arm a row's wrist was compiled as: TCDM-profile rows TCDM's (none); compiler-profile rows
    without the key were compiled when franka was the compiler profile's default."""
    return r.get("wrist_arm", "none" if "[tcdm]" in r["name"] else "franka")


def _row(name: str, r: dict) -> str:
    parts = f"{r['palm_table'] * 1000:6.1f} {r['finger_table'] * 1000:6.1f}" if "palm_table" in r else f"{'-':>6s} {'-':>6s}"
    return f"{name:36s} {r['steps']:7d} {r['warnings']:5d} {r['blowups']:6d} {r['penetration'] * 1000:6.1f} {parts} {r['rate']:7.0f}  {r['pair']}; {r['first'] or '-'}"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=200_000, help="control steps per bundle")
    ap.add_argument("--segment", type=int, default=100, help="control steps between restarts from the pre-grasp")
    ap.add_argument("--embedded", action="store_true", help="the embedded tasks on the three hands")
    ap.add_argument("--tcdm", help="TCDM task file stems, comma-separated, or 'all'")
    ap.add_argument("--fidelity", default="tcdm,compiler")
    ap.add_argument("-j", type=int, default=2)
    ap.add_argument("--results", help="JSON-lines file of finished rows: printed, not rerun; new rows appended")
    ap.add_argument("--minutes", type=float, help="start no new bundle after this many minutes")
    ap.add_argument("--work", help="folder for the compiled bundles and their stage cache, kept between runs (default: a temporary one)")
    ap.add_argument("--wrist-arm", help="compile the compiler-profile bundles with the wrist as this arm's (compile --wrist-arm: franka, ur5, none); default the compiler's")
    ap.add_argument("--unlimited-wrist", action="store_true", help='lift the wrist servos\' force limits in memory (wrist_arm = "none", the model before schema 7)')
    ap.add_argument("--no-rate-limit", action="store_true", help="keep the wrist's force and torque limits, lift its targets' rate limit in memory (the model of schema 7)")
    ap.add_argument("--confirm", action="store_true", help="with --results: replay each TCDM-profile bundle's first warning in TCDM's original env")
    ap.add_argument("--summary", action="store_true", help="with --results: write the figures of the rows it holds (bench/results/<FILE stem>.json), running nothing")
    args = ap.parse_args()
    if args.confirm:
        return confirm(args)
    if args.summary:
        if not args.results or not Path(args.results).is_file():
            sys.exit("bench_stress --summary: give --results FILE, the JSON-lines file of a run")
        return summary([json.loads(line) for line in Path(args.results).read_text().splitlines()], args.steps, Path(args.results))
    from task_compiler.robots.wrist import DEFAULT_WRIST_ARM

    if not args.embedded and not args.tcdm:
        args.embedded = True
    done: dict[str, dict] = {}
    if args.results and Path(args.results).is_file():
        for line in Path(args.results).read_text().splitlines():
            r = json.loads(line)
            # rows from before the rate limit (no wrist_rate_limited) ran without it
            same_wrist = r.get("unlimited_wrist", False) == args.unlimited_wrist and r.get("rate_limit_lifted", "wrist_rate_limited" not in r) == args.no_rate_limit
            same_wrist = same_wrist and row_arm(r) == ("none" if "[tcdm]" in r["name"] else args.wrist_arm or DEFAULT_WRIST_ARM)
            if r["steps"] == args.steps and r.get("segment") == args.segment and same_wrist:
                done[r["name"]] = r
    with tempfile.TemporaryDirectory() as tmp:
        bundles = _compile_all(args, Path(args.work or tmp))
        t_start = time.perf_counter()  # --minutes counts the stepping, not the compiles
        print(f"{'bundle':36s} {'steps':>7s} {'warn':>5s} {'>10m/s':>6s} {'pen mm':>6s} {'palm':>6s} {'finger':>6s} {'steps/s':>7s}  deepest pair; first warning", flush=True)
        rows: dict[str, dict] = {}
        for name, _ in bundles:
            if name in done:
                rows[name] = done[name]
                print(_row(name, done[name]) + f"  (from {args.results}, {done[name].get('commit', '?')})", flush=True)
        todo = [(name, b) for name, b in bundles if name not in done]
        with ProcessPoolExecutor(args.j) as pool:
            pending = list(todo)
            running = []
            while pending or running:
                while pending and len(running) < args.j and (args.minutes is None or (time.perf_counter() - t_start) / 60 < args.minutes):
                    name, b = pending.pop(0)
                    running.append((name, pool.submit(stress, b, args.steps, args.segment, 0, args.unlimited_wrist, not args.no_rate_limit)))
                if not running:
                    break
                name, f = running.pop(0)
                r = f.result()
                r.update(name=name, segment=args.segment, commit=_common.commit(), rate_limit_lifted=args.no_rate_limit)
                rows[name] = r
                print(_row(name, r), flush=True)
                if args.results:
                    Path(args.results).parent.mkdir(parents=True, exist_ok=True)
                    with open(args.results, "a") as fh:
                        fh.write(json.dumps({k: v for k, v in r.items() if k != "bundle"}) + "\n")
        clean = sum(not (r["warnings"] or r["blowups"] or r["penetration"] > PENETRATION_MAX) for r in rows.values())
        warned = [n for n, r in rows.items() if r["warnings"]]
        left = len(bundles) - len(rows)
        print(f"{len(rows)}/{len(bundles)} bundles run ({left} left: --minutes)" if left else f"{len(rows)}/{len(bundles)} bundles run")
        print(f"{len(warned)}/{len(rows)} with MuJoCo warnings{': ' + ', '.join(warned) if warned else ''}")
        print(f"{clean}/{len(rows)} bundles clean: no MuJoCo warning, no object above {SPEED_MAX:g} m/s, no penetration past {PENETRATION_MAX * 1000:g} mm")
        palm = [r["palm_table"] for r in rows.values() if "palm_table" in r]
        if palm:
            print(f"palm-table penetration past {PALM_MAX * 1000:g} mm: {sum(p > PALM_MAX for p in palm)}/{len(palm)} bundles (deepest {max(palm) * 1000:.1f} mm)")


def summary(rows: list[dict], steps: int, source: Path) -> None:
    """The figures of a run's rows, per group (the embedded tasks, each TCDM profile)."""
    rows = [r for r in rows if r["steps"] == steps]
    if not rows:
        sys.exit(f"{source}: no rows of {steps} steps; pass the --steps the run used")
    groups: dict[str, list[dict]] = {}
    for r in rows:
        group = r["name"].rsplit("[", 1)[1].rstrip("]") + " profile" if "[" in r["name"] else "embedded"
        wrist = ", wrist unlimited" if r.get("unlimited_wrist") else ", wrist rate-limited" if r.get("wrist_rate_limited") else ""
        groups.setdefault(group + wrist, []).append(r)
    res = _common.Results(source.stem, "Stress", f"{steps} control steps of smooth random actions per bundle, {len(rows)} bundles (rows: {source.name})")
    for group, rs in groups.items():
        warned = sum(bool(r["warnings"]) for r in rs)
        pen = np.array([r["penetration"] for r in rs]) * 1000
        res.add(f"{group}: bundles with MuJoCo warnings", f"{warned}/{len(rs)}")
        res.add(f"{group}: bundles with the object above {SPEED_MAX:g} m/s", f"{sum(bool(r['blowups']) for r in rs)}/{len(rs)}")
        res.add(f"{group}: deepest penetration, median / max", f"{np.median(pen):.1f} / {pen.max():.1f}", "mm")
        if all("palm_table" in r for r in rs):
            palm = np.array([r["palm_table"] for r in rs]) * 1000
            fing = np.array([r["finger_table"] for r in rs]) * 1000
            res.add(f"{group}: palm-table penetration past {PALM_MAX * 1000:g} mm", f"{int(np.sum(palm > PALM_MAX * 1000))}/{len(rs)}", "", f"deepest {palm.max():.1f} mm")
            res.add(f"{group}: palm-table / finger-table penetration, median / max", f"{np.median(palm):.1f} / {palm.max():.1f}; {np.median(fing):.1f} / {fing.max():.1f}", "mm")
        res.add(f"{group}: steps/s per bundle, median", float(np.median([r["rate"] for r in rs])), "steps/s", f"commits {', '.join(sorted({r.get('commit', '?') for r in rs}))}")
    res.write(rows_file=source.name)


def confirm(args) -> None:
    """The TCDM-profile rows of --results with a warning, replayed in TCDM's own env."""
    import re

    rows = [json.loads(line) for line in Path(args.results).read_text().splitlines()]
    print(f"{'bundle':28s} {'ours: first warning':52s} {'TCDM env: PhysicsError at':>26s}")
    same = 0
    warned = [r for r in rows if r["name"].endswith("[tcdm]") and r["warnings"] and r["steps"] == args.steps]
    for r in warned:
        first = int(re.match(r"step (\d+)", r["first"]).group(1))
        theirs, start = confirm_in_tcdm(r["name"].split(" ")[0], first, r.get("segment", args.segment))
        same += theirs == first
        print(f"{r['name']:28s} {r['first']:52s} {('step ' + str(theirs)) if theirs is not None else 'none':>26s}  (segment from step {start})", flush=True)
    print(f"{same}/{len(warned)} first warnings raise dm_control's PhysicsError in TCDM's own env at the same step")


if __name__ == "__main__":
    main()
