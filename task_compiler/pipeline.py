"""The compiler: a task through its stages, each cached by content hash (cache.py).

    source (sources/stage.py) -> objects (objects/stage.py) -> retarget (retarget/stage.py)
      -> bundle (bundle/assemble.py, under the store's lock: bundle/store.py)

A stage's key is sha256 of (stage name, stage version, config, input hashes, tool versions);
a hit (an intact cache entry) skips the stage entirely. A TCDM task file on its own robot takes
the TCDM profile instead (bundle/tcdm_profile.py). ``status`` says which stages would run, and why.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from pathlib import Path

from task_compiler.bundle import assemble
from task_compiler.bundle.assemble import CompileResult
from task_compiler.bundle.store import bundle_home, find_up_to_date, lock
from task_compiler.cache import Cache, StageKey  # noqa: F401 - Cache: callers import it from here too
from task_compiler.errors import TaskFileError
from task_compiler.objects import stage as objects_stage
from task_compiler.retarget import stage as retarget_stage
from task_compiler.robots import RobotSpec, get_robot
from task_compiler.sources import stage as source_stage
from task_compiler.taskspec import TaskSpec, load_task_file
from task_compiler.types import StageContext

# Stage implementations (mujoco, trimesh, coacd, scipy) are imported inside the functions that
# run them, so a fully cached compile never pays for their import.


#: The stages in the order they run, each a module with ``key(ctx)``, ``run(ctx, out)`` and
#: ``load(folder)``; the bundle stage (bundle/assemble.py) follows them under the store's lock.
STAGES = (("source", source_stage), ("objects", objects_stage), ("retarget", retarget_stage))


def context(spec: TaskSpec, robot: RobotSpec) -> StageContext:
    """A compile's context with every stage's key, each computed once, in the order the keys
    depend on each other (suite objects follow the source, a TCDM source follows its object
    model); a stage whose key is None does not run (a physical label on its own robot needs no IK)."""
    ctx = StageContext(spec, robot)
    first = ("source", "objects") if spec.object.shape == "suite" else ("objects", "source")
    mods = dict(STAGES)
    for name in (*first, "retarget"):
        k = mods[name].key(ctx)
        if k is not None:
            ctx.keys[name] = k
    ctx.keys = {n: ctx.keys[n] for n, _ in STAGES if n in ctx.keys}  # in stage order
    ctx.keys["bundle"] = assemble.key(ctx)
    return ctx


def stage_keys(spec: TaskSpec, robot: RobotSpec) -> dict[str, StageKey]:
    """Every stage's key (``context``'s)."""
    return context(spec, robot).keys


def compile_task(
    task_file: Path | TaskSpec,
    robot_name: str | None,
    out_root: Path,
    cache: Cache,
    allow_warnings: bool = True,
    tcdm_root: Path | None = None,
    fidelity: str | None = None,
    hand_spec: Path | None = None,
    wrist_arm: str | None = None,
    tcdm_start: str | None = None,
    retime: bool = False,
    pregrasp_clearance: float | None = None,
    wrist_servo: str | None = None,
) -> CompileResult:
    """Compile one task (a TOML file, a TCDM task .npz, or a TaskSpec, e.g. ADROIT's) onto one
    robot; returns where the bundle is and what was cached.

    fidelity: for a TCDM task file, "tcdm" (the default on the file's own robot: TCDM's models,
    physics and s_0, see ``bundle/tcdm_profile.py``) or "compiler" (our models, repaired
    pre-grasp; the only choice onto another robot). hand_spec: with robot ``urdf:PATH``, the
    hand's spec (robots/urdf.py). wrist_arm: the arm class the wrist stands for, in place of the
    task's (``robots/wrist.py``); in the TCDM profile, TCDM's model with that arm's wrist limits. tcdm_start: the TCDM profile's
    motion_planned start velocity, "as-stored" (TCDM's) or "rest" (``constants.TCDM_START_VELOCITIES``).
    retime: the reference retimed within the wrist's arm's speed, from rest, in place of the
    task's ``[control] retime`` (``bundle/retime.py``); in the TCDM profile only with a
    ``wrist_arm``, TCDM's reference retimed for it. pregrasp_clearance: the least hand-object
    distance a solved pre-grasp keeps [m], in place of the task's ``[pregrasp] clearance``
    (compiler profile; the TCDM profile keeps TCDM's pre-grasp). wrist_servo: the wrist servos'
    stiffness, "model" or "arm" (the wrist's arm's flange stiffness, ``robots/wrist.py``), in
    place of the task's ``[control] wrist_servo``; in the TCDM profile only with a ``wrist_arm``."""
    t0 = time.perf_counter()
    spec = load_spec(task_file, tcdm_root)
    profile = resolve_fidelity(spec, robot_name, fidelity)
    if wrist_arm is not None:
        from task_compiler.robots.wrist import check_wrist_arm

        spec = replace(spec, wrist_arm=check_wrist_arm(wrist_arm, spec.path, "--wrist-arm"))
    if wrist_servo is not None:
        spec = replace(spec, wrist_servo=wrist_servo)
    if spec.wrist_servo != "model":
        from task_compiler.robots.wrist import check_wrist_servo

        arm = spec.wrist_arm if profile != "tcdm" else (wrist_arm or "none")
        check_wrist_servo(spec.wrist_servo, arm, spec.path, "--wrist-servo")
    if tcdm_start is not None:
        spec = _with_tcdm_start(spec, profile, tcdm_start)
    if retime:
        if profile == "tcdm" and wrist_arm in (None, "none"):
            why = "--retime in the TCDM profile follows the arm --wrist-arm names; TCDM's own bundle keeps TCDM's reference"
            raise TaskFileError(why, where=spec.path, fix="add --wrist-arm franka or ur5 (or --fidelity compiler), or drop --retime")
        spec = replace(spec, retime=True)
    if spec.retime and spec.wrist_arm == "none":
        raise TaskFileError("retiming follows the arm the wrist stands for; wrist_arm is none", where=spec.path, fix="give the wrist an arm (--wrist-arm franka or ur5), or drop retime")
    if pregrasp_clearance is not None:
        if profile == "tcdm":
            why = "--pregrasp-clearance sets a solved pre-grasp's gap; the TCDM profile keeps TCDM's pre-grasp"
            raise TaskFileError(why, where=spec.path, fix="add --fidelity compiler, or drop --pregrasp-clearance")
        from task_compiler.taskspec import check_clearance

        spec = replace(spec, pregrasp_clearance=check_clearance(pregrasp_clearance, spec.path, "--pregrasp-clearance"))
    if profile == "tcdm":
        from task_compiler.bundle import tcdm_profile

        # TCDM's unlimited wrist unless --wrist-arm names an arm (a task file's default does not apply)
        return tcdm_profile.compile_profile(spec, out_root, tcdm_root, allow_warnings=allow_warnings, wrist_arm=wrist_arm, wrist_servo=spec.wrist_servo)
    robot = get_robot(robot_name or spec.robot, hand_spec=hand_spec)
    ctx = context(spec, robot)
    for name, stage in STAGES:  # each stage from the cache, or run into it
        if name in ctx.keys:
            ctx.dirs[name], ctx.hits[name] = cache.run(ctx.keys[name], lambda out, stage=stage: stage.run(ctx, out))
    home = bundle_home(out_root, str(spec.task_id), robot.name)
    with lock(home):  # one writer per task/robot at a time: a concurrent compile finds this one's bundle
        return assemble.assemble(ctx, home, cache, allow_warnings, t0)


def _with_tcdm_start(spec: TaskSpec, profile: str, start: str) -> TaskSpec:
    """The spec with the TCDM profile's start velocity set (``compile --tcdm-start-velocity``)."""
    from task_compiler.constants import TCDM_START_VELOCITIES

    if start not in TCDM_START_VELOCITIES:
        raise TaskFileError(f"start velocity '{start}' unknown", where=spec.path, fix=f"known: {', '.join(TCDM_START_VELOCITIES)}")
    if profile != "tcdm":
        if start == "as-stored":
            return spec
        why = "--tcdm-start-velocity applies to the TCDM profile; the compiler profile starts at rest after its planned approach"
        raise TaskFileError(why, where=spec.path, fix="add --fidelity tcdm, or drop --tcdm-start-velocity")
    return replace(spec, config=replace(spec.config, start_velocity=start))


def resolve_fidelity(spec: TaskSpec, robot_name: str | None, fidelity: str | None) -> str:
    """The profile a compile uses: "tcdm" for a TCDM task file on its own robot unless asked
    otherwise; "compiler" for everything else."""
    from task_compiler.bundle.schema import FIDELITIES

    if fidelity is not None and fidelity not in FIDELITIES:
        raise TaskFileError(f"fidelity '{fidelity}' unknown", fix=f"known: {', '.join(FIDELITIES)}")
    own = robot_name is None or robot_name == spec.robot
    if spec.source != "tcdm":
        if fidelity == "tcdm":
            raise TaskFileError("--fidelity tcdm is for TCDM task files", where=spec.path, fix="drop --fidelity, or compile a TCDM trajectories/*.npz")
        return "compiler"
    if fidelity == "tcdm" and not own:
        raise TaskFileError(
            f"the TCDM profile uses TCDM's own {spec.robot} model; this file cannot be compiled onto {robot_name} in it",
            where=spec.path,
            fix="use --fidelity compiler to transfer the task onto another robot",
        )
    return fidelity or ("tcdm" if own else "compiler")


# ---------------------------------------------------------------- status


@dataclass
class StageStatus:
    stage: str
    fresh: bool
    reasons: list[str]


def load_spec(task_file: Path | TaskSpec, tcdm_root: Path | None = None, tcdm_decompose: str = "as-is", allow_outside: bool = False) -> TaskSpec:
    """A task file (TOML) or a TCDM task file (.npz; its object's convex pieces "as-is" or "coacd");
    a TaskSpec (an ADROIT or GRAB task built by its source) as it is."""
    if isinstance(task_file, TaskSpec):
        return task_file
    if Path(task_file).suffix == ".npz":
        from task_compiler.sources import tcdm

        return tcdm.task_spec(task_file, tcdm_root, decompose=tcdm_decompose)
    return load_task_file(task_file, allow_outside=allow_outside)


def status(task_file: Path | TaskSpec, robot_name: str | None, out_root: Path, cache: Cache, tcdm_root: Path | None = None, hand_spec: Path | None = None) -> list[StageStatus]:
    """Which stages would run on the next compile, and why."""
    spec = load_spec(task_file, tcdm_root)
    robot = get_robot(robot_name or spec.robot, hand_spec=hand_spec)
    keys = stage_keys(spec, robot)
    last = cache.last_run(str(spec.task_id), robot.name) or {}
    out = []
    for name, key in keys.items():
        if name == "bundle":
            fresh = find_up_to_date(bundle_home(out_root, str(spec.task_id), robot.name), key.digest) is not None
        else:
            fresh = cache.has(key)
        reasons: list[str] = []
        damaged = None if name == "bundle" or not cache.path(key).exists() else Cache.check(cache.path(key))
        if damaged:
            reasons = [f"cache entry damaged ({damaged}): rebuilt on the next compile"]
        elif not fresh:
            if name in last:
                reasons = key.diff(last[name]) or ["output missing from the cache"]
            else:
                reasons = ["never compiled"]
        out.append(StageStatus(name, fresh, reasons))
    return out
