"""Plan a bundle's approach and write it into a new bundle version (when verification passes)."""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from task_compiler.plan.approach import ApproachPlanner, PlanConfig, Verification


@dataclass
class PlanResult:
    bundle: Path | None
    verification: Verification
    seconds: float
    actions_shape: tuple[int, ...]
    up_to_date: bool = False  # the same plan was found, written by an earlier (or concurrent) run


RETRY_STEPS = 60


def plan_bundle(path, steps: int = PlanConfig.steps, seed: int = 0, iterations: int = PlanConfig.iterations, population: int | None = None) -> PlanResult:
    """Plan and verify the approach of the bundle at ``path``; a verified plan becomes a new
    version. One plan per task and robot at a time (a lock): a second request for the same plan
    waits, then finds the version the first wrote (``up_to_date``) instead of planning again."""
    from task_compiler.bundle.reader import read_bundle
    from task_compiler.bundle.store import lock

    b = read_bundle(path)
    if "planned_qpos" in b.arrays:  # the TCDM profile: TCDM's own scene and its planned start state
        from task_compiler.errors import TaskCompilerError

        raise TaskCompilerError(
            "a TCDM-profile bundle starts from the TCDM file's own planned state (motion_planned): there is no approach to plan",
            where=b.path,
            fix="plan a compiler-profile bundle instead (compile the task file with --fidelity compiler --plan)",
        )
    with lock(b.path.parent, "plan"):
        done = planned_version(b, steps, seed, iterations, population)
        if done is not None:
            return done
        return _plan(b, steps, seed, iterations, population)


def planned_version(b, steps: int, seed: int, iterations: int, population: int | None) -> PlanResult | None:
    """A version already planned from ``b`` with these settings (and still intact), else None."""
    from task_compiler.bundle.reader import read_manifest, verify_files
    from task_compiler.bundle.store import list_versions
    from task_compiler.errors import BundleError

    want = {"seed": seed, "iterations": iterations, "population": population or PlanConfig.population}
    lengths = {steps} | ({RETRY_STEPS} if steps == PlanConfig().steps else set())
    for v in reversed(list_versions(b.path.parent)):
        try:
            m = read_manifest(v)
        except BundleError:
            continue
        ap = m.get("approach") or {}
        cfg = ap.get("config") or {}
        if m.get("build_key") != b.manifest.get("build_key") or not any(d.get("from") == b.version for d in m.get("derived", [])):
            continue
        if cfg.get("steps") in lengths and all(cfg.get(k) == x for k, x in want.items()):
            try:
                verify_files(v, m)
            except BundleError:
                continue
            ver = Verification(**ap["verification"])
            return PlanResult(v, ver, 0.0, tuple(np.shape(ap.get("params", []))), up_to_date=True)
    return None


def _plan(b, steps: int, seed: int, iterations: int, population: int | None) -> PlanResult:
    import mujoco

    from task_compiler.bundle.writer import derive_bundle

    model = mujoco.MjModel.from_xml_path(str(b.scene_path))
    t0 = time.perf_counter()
    tips = [site for site, _ in b.manifest["robot"]["fingertips"].values()]
    # TCDM's planned approaches are 40 or 60 steps: a plan that fails at the default length is
    # tried once more at 60 (slow servos need the time); a length the user chose is kept
    lengths = [steps] + ([RETRY_STEPS] if steps == PlanConfig().steps else [])
    for k in lengths:
        cfg = PlanConfig(steps=k, seed=seed, iterations=iterations, population=population or PlanConfig.population)
        planner = ApproachPlanner(model, b.manifest["robot"], np.asarray(b.arrays["pregrasp_qpos"]), int(b.manifest["control"]["substeps"]), cfg, obj=b.manifest["object"])
        plan = planner.plan()
        ver = planner.verify(plan.start_qpos, plan.actions, tips)
        if ver.ok:
            break
    seconds = time.perf_counter() - t0
    if not ver.ok:
        return PlanResult(None, ver, seconds, plan.actions.shape)
    from task_compiler.bundle.store import lock, next_version, set_latest

    home = b.path.parent
    approach = {
        "planner": "CEM over a three-phase joint-space plan",
        "config": asdict(cfg),
        "params": plan.params.tolist(),
        "correction": plan.correction.tolist(),
        "cost": plan.cost,
        "verification": asdict(ver),
    }
    with lock(home):  # the store's writer lock: a concurrent compile or plan takes the next version
        new = derive_bundle(
            b,
            home / next_version(home),
            {"approach_start_qpos": plan.start_qpos, "approach_actions": plan.actions, "approach_reached_qpos": plan.reached_qpos},
            manifest_update={"approach": approach},
            role="approach planned",
        )
        set_latest(home, new.name)
    return PlanResult(new, ver, seconds, plan.actions.shape)


def stored_approach_check(rep, model, manifest: dict, arrays: dict) -> None:
    """The gate's check of a planned bundle (``validate(..., extra_checks=[...])``): its stored
    approach must still replay to the pre-grasp."""
    if "approach_actions" not in arrays:
        return
    rc = manifest["robot"]
    planner = ApproachPlanner(model, rc, np.asarray(arrays["pregrasp_qpos"]), int(manifest["control"]["substeps"]), obj=manifest["object"])
    ver = planner.verify(arrays["approach_start_qpos"], arrays["approach_actions"], [site for site, _ in rc["fingertips"].values()])
    rep.add("stored approach replays to the pre-grasp", ver.ok, True, ver.phase_failed or "ok", "joints <= 0.05, tips <= 5 mm, object <= 5 mm / 2 deg, no table touch", ver.line())
