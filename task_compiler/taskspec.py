"""The human-written task file (TOML): what to compile. Documented in docs/task-format.md."""

from __future__ import annotations

import math
import os
import tomllib
from pathlib import Path
from typing import Any

from task_compiler.constants import ENV_RAW_DATA
from task_compiler.errors import TaskCompilerError, TaskFileError
from task_compiler.hashing import sha256_file
from task_compiler.types import PREGRASP_CLEARANCE, ControlSettings, ObjectSpec, RewardParams, TaskId, TaskSpec  # noqa: F401 - TaskSpec: its home is types.py

TASK_FILE_SCHEMA = 1
_TOP_LEVEL = {"schema", "task", "control", "object", "trajectory", "pregrasp", "reward"}


def _section(raw: dict[str, Any], name: str, path: Path, required: bool = True) -> dict[str, Any]:
    sec = raw.get(name)
    if sec is None:
        if required:
            raise TaskFileError(f"missing [{name}] section", where=path, fix=f"add a [{name}] table (docs/task-format.md)")
        return {}
    if not isinstance(sec, dict):
        raise TaskFileError(f"'{name}' must be a table", where=path, fix=f"write it as [{name}]")
    return sec


def _number(sec: dict[str, Any], key: str, default: float, path: Path, where: str) -> float:
    v = sec.get(key, default)
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise TaskFileError(f"{where}.{key} = {v!r} is not a finite number", where=path, fix=f"set {key} to a number")
    return float(v)


def _check_finite(node: Any, path: Path, at: str = "") -> None:
    """TOML reads inf and nan as floats: every number in a task file must be finite."""
    if isinstance(node, dict):
        for k, v in node.items():
            _check_finite(v, path, f"{at}.{k}" if at else str(k))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            _check_finite(v, path, f"{at}[{i}]")
    elif isinstance(node, float) and not math.isfinite(node):
        raise TaskFileError(f"{at} = {node} is not a finite number", where=path, fix=f"write a finite value for {at}")


def load_task_file(path: str | Path, allow_outside: bool = False) -> TaskSpec:
    """Parse and check a task file; every problem is a one-line TaskFileError naming the file.

    allow_outside: a mesh file may lie outside the task file's folder (and the raw-data folder,
    TASK_COMPILER_RAW_DATA); by default it may not (``../../etc/passwd`` is not opened)."""
    path = Path(path).resolve()
    if not path.is_file():
        raise TaskFileError("task file not found", where=path, fix="check the path or the task id (task-compiler list --embedded)")
    try:
        raw = tomllib.loads(path.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
        raise TaskFileError(f"not valid TOML ({e})", where=path, fix="fix the syntax at the position given") from None
    _check_finite(raw, path)
    schema = raw.get("schema", TASK_FILE_SCHEMA)
    if schema != TASK_FILE_SCHEMA:
        raise TaskFileError(f"task file schema {schema!r} unknown", where=path, fix=f"this task-compiler reads schema {TASK_FILE_SCHEMA}")
    unknown = sorted(set(raw) - _TOP_LEVEL)
    if unknown:
        raise TaskFileError(f"unknown section '{unknown[0]}'", where=path, fix=f"known: {', '.join(sorted(_TOP_LEVEL))}")

    task = _section(raw, "task", path)
    try:
        task_id = TaskId.parse(str(task.get("id", path.stem)))
    except TaskCompilerError as e:
        raise TaskFileError(e.what, where=path, fix=e.fix) from None
    if "id" in task and str(task["id"]) != str(task_id):  # "Sphere-Pass" would land in sphere-pass's folder
        raise TaskFileError(f"task id '{task['id']}' is not in canonical form", where=path, fix=f'write id = "{task_id}" (lower case, words joined by hyphens)')
    control_sec = _section(raw, "control", path, required=False)
    reward_sec = _section(raw, "reward", path, required=False)
    obj = _section(raw, "object", path)
    try:
        control = ControlSettings(
            timestep=_number(control_sec, "timestep", 0.004, path, "control"),
            substeps=int(_number(control_sec, "substeps", 10, path, "control")),
        )
        defaults = RewardParams()
        reward = RewardParams(**{k: _number(reward_sec, k, v, path, "reward") for k, v in defaults.to_dict().items()})
        params = {k: v for k, v in obj.items() if k not in _OBJECT_KEYS}
        if "file" in params:
            mesh_path = (path.parent / str(params["file"])).resolve()
            roots = [path.parent.resolve()] + ([Path(os.environ[ENV_RAW_DATA]).resolve()] if os.environ.get(ENV_RAW_DATA) else [])
            if not allow_outside and not any(mesh_path.is_relative_to(r) for r in roots):
                raise TaskFileError(
                    f"object file '{params['file']}' lies outside the task file's folder",
                    where=path,
                    fix="put the mesh beside the task file (or under TASK_COMPILER_RAW_DATA), or pass --allow-outside",
                )
            params["file"] = str(mesh_path)
        decomp = obj.get("decomposition", {})
        object_spec = ObjectSpec(
            name=str(obj.get("name", task_id.value.split("-")[0])),
            shape=str(obj.get("shape", "")),
            params=params,
            mass=None if "mass" not in obj else _number(obj, "mass", 0.0, path, "object"),
            density=_number(obj, "density", 1250.0, path, "object"),
            mass_from=str(obj.get("mass_from", "mesh")),
            threshold=_number(decomp, "threshold", 0.05, path, "object.decomposition"),
            max_hulls=int(_number(decomp, "max_hulls", 32, path, "object.decomposition")),
            friction=tuple(obj.get("friction", (1.0, 0.5, 0.01))),
            rgba=tuple(obj.get("rgba", (0.85, 0.55, 0.25, 1.0))),
        )
    except TaskFileError:
        raise
    except TaskCompilerError as e:
        raise TaskFileError(e.what, where=path, fix=e.fix) from None
    from task_compiler.sources import get_source

    source = get_source(str(task.get("source", "animator")), path)
    if source.from_file is None:
        raise TaskFileError(f"source '{source.kind}' is not written as a task file", where=path, fix=f"compile {source.kind} data by its task id (task-compiler list --catalog)")
    return TaskSpec(
        path=path,
        sha256=sha256_file(path),
        task_id=task_id,
        description=str(task.get("description", "")),
        robot=str(task.get("robot", "adroit")),
        licence=str(task.get("licence", "unknown")),
        source=source.kind,
        control=control,
        reward=reward,
        object=object_spec,
        config=source.from_file(raw, path),
        pregrasp=_pregrasp_label(raw.get("pregrasp")),
        wrist_arm=(arm := _wrist_arm(control_sec, path)),
        wrist_servo=_wrist_servo(control_sec, arm, path),
        retime=_retime(control_sec, path),
        pregrasp_clearance=_pregrasp_clearance(raw.get("pregrasp"), path),
    )


def _pregrasp_label(pre: Any) -> Any:
    """``[pregrasp]`` without its ``clearance``: the label the source reads (None if nothing else)."""
    if not isinstance(pre, dict) or "clearance" not in pre:
        return pre
    return {k: v for k, v in pre.items() if k != "clearance"} or None


def _pregrasp_clearance(pre: Any, path: Path) -> float:
    """``[pregrasp] clearance``: the least hand-object distance a solved pre-grasp keeps [m]."""
    if not isinstance(pre, dict) or "clearance" not in pre:
        return PREGRASP_CLEARANCE
    return check_clearance(_number(pre, "clearance", PREGRASP_CLEARANCE, path, "pregrasp"), path, "pregrasp.clearance")


#: the largest pre-grasp clearance a task may ask for [m]: beyond it the fingertips are no longer near the object
MAX_PREGRASP_CLEARANCE = 0.02


def check_clearance(value: float, path: Path | None, where: str) -> float:
    """A pre-grasp clearance [m] in [0, MAX_PREGRASP_CLEARANCE], else a one-line error."""
    if not 0.0 <= value <= MAX_PREGRASP_CLEARANCE:
        raise TaskFileError(f"{where} = {value:g} m is outside [0, {MAX_PREGRASP_CLEARANCE:g}] m", where=path, fix=f"give the hand-object gap in metres, e.g. 0.001 (default {PREGRASP_CLEARANCE:g})")
    return value


def _retime(control: dict[str, Any], path: Path) -> bool:
    """``[control] retime``: the reference retimed within the wrist's arm's speed, from rest."""
    value = control.get("retime", False)
    if not isinstance(value, bool):
        raise TaskFileError(f"control.retime {value!r} is not true or false", where=path, fix="write retime = true (or leave it out)")
    return value


def _wrist_arm(control: dict[str, Any], path: Path) -> str:
    """``[control] wrist_arm``: the arm class whose limits the wrist servos get."""
    from task_compiler.robots.wrist import DEFAULT_WRIST_ARM, check_wrist_arm

    return check_wrist_arm(control.get("wrist_arm", DEFAULT_WRIST_ARM), path, "control.wrist_arm")


def _wrist_servo(control: dict[str, Any], arm: str, path: Path) -> str:
    """``[control] wrist_servo``: the wrist servos' stiffness, the model's or the arm's."""
    from task_compiler.robots.wrist import check_wrist_servo

    return check_wrist_servo(control.get("wrist_servo", "model"), arm, path, "control.wrist_servo")


_OBJECT_KEYS = {"name", "shape", "mass", "density", "mass_from", "decomposition", "friction", "rgba"}


def find_task(task: str, raw_data: Path) -> Path:
    """Resolve a task argument: a path to a .toml file, or an embedded task id."""
    p = Path(task)
    if p.suffix in (".toml", ".npz") or p.is_file():
        return p.resolve()
    tid = TaskId.parse(task)
    cand = raw_data / "tasks" / f"{tid}.toml"
    if cand.is_file():
        return cand
    known = sorted(f.stem for f in (raw_data / "tasks").glob("*.toml"))
    raise TaskFileError(
        f"task '{tid}' not found in {raw_data / 'tasks'}",
        fix=f"known: {', '.join(known) or '(none)'}; or pass a path to a task .toml file",
    )


def embedded_tasks(raw_data: Path) -> list[Path]:
    return sorted((raw_data / "tasks").glob("*.toml"))
