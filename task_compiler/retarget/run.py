"""What ``task-compiler retarget`` does: detect the input, retarget, write a bundle-ready result."""

from __future__ import annotations

import json
import os
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from task_compiler.errors import TaskCompilerError
from task_compiler.robots import RobotSpec, get_robot
from task_compiler.types import PREGRASP_CLEARANCE


@dataclass
class RetargetOutput:
    arrays: dict[str, np.ndarray]
    report: dict[str, Any]
    line: str


def _npz_keys(path: Path) -> set[str]:
    try:
        with zipfile.ZipFile(path) as z:
            return {n[:-4] for n in z.namelist() if n.endswith(".npy")}
    except zipfile.BadZipFile:
        raise TaskCompilerError("not a readable .npz (truncated or corrupt)", where=path, fix="write it again with numpy.savez") from None


def bundle_obstacles(bundle):
    """Callback adding the bundle's object hulls as static geoms at the object's start pose."""
    from task_compiler.retarget.pregrasp import static_object

    parts = [bundle.path.resolve() / p["file"] for p in bundle.manifest["object"]["parts"]]
    return static_object(parts, bundle.arrays["object_pos"][0], bundle.arrays["object_quat"][0])


def retarget_input(
    path: str | Path, robot: RobotSpec, source: str | None = None, tcdm_root: str | Path | None = None, clearance: float = PREGRASP_CLEARANCE, progress: bool = True, ik: str = "mink"
) -> RetargetOutput:
    """``ik``: the backend for keypoint files; pre-grasps (bundles, TCDM files) keep clear of the
    object, which only mink does, so they refuse another."""
    from task_compiler.retarget.ik import RetargetConfig, Retargeter
    from task_compiler.retarget.keypoints import load_keypoints
    from task_compiler.retarget.pregrasp import transfer_pregrasp

    path = Path(path)

    def mink_only(kind: str) -> None:
        if ik != "mink":
            raise TaskCompilerError(f"--ik {ik} cannot retarget a {kind}: a pre-grasp keeps clear of the object, and only mink avoids collisions", where=path, fix="drop --ik (mink)")

    if path.is_dir() or path.name == "manifest.json":
        mink_only("bundle pre-grasp")
        from task_compiler.bundle.reader import read_bundle

        b = read_bundle(path.parent if path.name == "manifest.json" else path)
        src = get_robot(b.robot)
        add, names = bundle_obstacles(b)
        res = transfer_pregrasp(src, np.asarray(b.arrays["pregrasp_qpos"]), robot, add, names, clearance=clearance)
        arrays = {"pregrasp_qpos": res.qpos}
        report = {"input": str(b.path), "kind": "bundle pre-grasp", "from_robot": src.name, "tip_gap_m": res.tip_gap, "min_clearance_m": res.min_clearance}
        if "hand_qpos" in b.arrays:
            from task_compiler.retarget.pregrasp import transfer_trajectory

            tr = transfer_trajectory(src, np.asarray(b.arrays["hand_qpos"]), robot, 1.0 / b.manifest["control"]["control_dt"], q0=res.qpos, progress=progress)
            arrays["hand_qpos"], arrays["residuals"] = tr.qpos, tr.residuals
            report["hand_trajectory"] = tr.report()
        return RetargetOutput(arrays, report, res.line())
    if not path.is_file():
        raise TaskCompilerError("input not found", where=path, fix="give a keypoint .npz, a TCDM task .npz or a bundle folder")
    keys = _npz_keys(path)
    if "s_0" in keys:
        mink_only("TCDM task pre-grasp")
        from task_compiler.sources.tcdm import add_static_object, load_tcdm_task
        from task_compiler.sources.tcdm import tcdm_root as find_root

        t = load_tcdm_task(path)
        root = find_root(tcdm_root, path)
        src = get_robot(t.robot)

        def add(spec):
            add_static_object(spec, root, t.object_name, t.object_qpos)

        probe = robot.build()  # the attached geoms' names, for the avoidance list
        geoms = add_static_object(probe, root, t.object_name, t.object_qpos)
        res = transfer_pregrasp(src, t.robot_qpos, robot, add, geoms, clearance=clearance)
        report = {
            "input": str(path),
            "kind": "TCDM task pre-grasp",
            "task": t.name,
            "object": t.object_name,
            "from_robot": src.name,
            "tip_gap_m": res.tip_gap,
            "min_clearance_m": res.min_clearance,
            "tip_residual_m": res.tip_residual.tolist(),
        }
        return RetargetOutput({"pregrasp_qpos": res.qpos}, report, res.line())
    if "keypoints" in keys:
        traj = load_keypoints(path)
        src = None if source in (None, "mano") else get_robot(source)
        tr = Retargeter(robot, source=src, config=RetargetConfig(ik=ik)).trajectory(traj, progress=progress)
        report = {"input": str(path), "kind": "keypoint trajectory", "source": source or "mano", **tr.report()}
        return RetargetOutput({"hand_qpos": tr.qpos, "residuals": tr.residuals}, report, tr.report_line())
    raise TaskCompilerError(f"unrecognised .npz (keys: {', '.join(sorted(keys)) or 'none'})", where=path, fix="give keypoints/names/fps, a TCDM task file, or a bundle folder")


def write_output(out: Path, robot: RobotSpec, result: RetargetOutput) -> tuple[Path, Path]:
    """OUT.npz (bundle array names + joints) and OUT.json (the report), written atomically."""
    out = Path(out)
    npz = out if out.suffix == ".npz" else out.with_suffix(".npz")
    rep = npz.with_suffix(".json")
    npz.parent.mkdir(parents=True, exist_ok=True)
    tmp = npz.with_name(f".{npz.name}.{os.getpid()}.tmp")
    with open(tmp, "wb") as f:
        np.savez(f, **result.arrays, joints=np.array(robot.joints), robot=np.array(robot.name))
    os.replace(tmp, npz)
    tmpj = rep.with_name(f".{rep.name}.{os.getpid()}.tmp")
    tmpj.write_text(json.dumps({"robot": robot.name, "joints": list(robot.joints), **result.report}, indent=2, default=float))
    os.replace(tmpj, rep)
    return npz, rep


def pregrasp_roundtrip(task_file: str | Path) -> np.ndarray:
    """Fingertip errors [m] of the file's Adroit pre-grasp sent through FK -> keypoint IK back onto
    Adroit (no object, no clearance): how faithfully the retargeting reproduces a hand pose."""
    from task_compiler.retarget.ik import RetargetConfig, Retargeter, fk_keypoints
    from task_compiler.robots import get_robot
    from task_compiler.sources.tcdm import load_tcdm_task

    t = load_tcdm_task(task_file)
    if t.robot != "adroit":
        raise TaskCompilerError(f"{Path(task_file).name} holds a {t.robot} pre-grasp, not an Adroit one", fix="round-trip an Adroit task file")
    adroit = get_robot("adroit")
    m = adroit.build().compile()
    lo, hi = m.jnt_range[[m.joint(n).id for n in adroit.joints]].T
    q = np.clip(t.robot_qpos, lo, hi)
    kp, names = fk_keypoints(adroit, q)
    rt = Retargeter(adroit, source=adroit, config=RetargetConfig(scale=1.0, wrist_weight=1.0, other_weight=0.05, tolerance=1e-4, max_iters=300, table=False))  # every keypoint reachable
    q0 = rt.rest.copy()  # two starts, the better kept: the rest pose, and the label's wrist with resting fingers
    for i, n in enumerate(adroit.joints):
        if n in adroit.wrist_joints:
            q0[i] = q[i]
    best = None
    for start in (None, q0):
        res = rt.pregrasp(kp[0], names, q0=start, restarts=3).residuals[0]
        if best is None or np.median(res) < np.median(best):
            best = res
    return best
