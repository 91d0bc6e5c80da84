"""A catalog id -> the task to compile, from the user's data: the resolver above the sources
(the catalog itself is data, catalog.py)."""

from __future__ import annotations

from dataclasses import dataclass

from task_compiler.catalog import get
from task_compiler.constants import ENV_GRAB_ROOT, ENV_MANO_DIR


@dataclass(frozen=True)
class DataPaths:
    """Where the user's raw data is (flags; None falls back to the environment variables)."""

    tcdm_root: str | None = None
    adroit_data: str | None = None
    grab_root: str | None = None
    mano_dir: str | None = None
    grab_sequence: str | None = None


def resolve(task: str, data: DataPaths = DataPaths(), demo: int | None = None, max_seconds: float | None = None):
    """A catalog id -> what compile_task takes: a TaskSpec built from raw data (GRAB, ADROIT) when
    it is given, else the TCDM task file (``--tcdm-root``, ``TCDM_ROOT``, then the copy shipped in
    raw_data/tcdm); a one-line error saying which data the task needs and how to point at it otherwise."""
    import os

    from task_compiler.errors import DataNotFoundError
    from task_compiler.sources import adroit, tcdm_data

    t = get(task)
    grab_root = data.grab_root or os.environ.get(ENV_GRAB_ROOT)
    mano_dir = data.mano_dir or os.environ.get(ENV_MANO_DIR)
    if t.trajectory == "grab" and grab_root and mano_dir:
        from task_compiler.sources import grab

        return grab.task_spec(str(t.id), grab_root, mano_dir, data.grab_sequence, max_seconds)
    if t.trajectory == "adroit" and (data.adroit_data or os.environ.get(adroit.ENV_ADROIT_DATA)):
        return adroit.task_spec(str(t.id), data.adroit_data, demo=demo, max_seconds=max_seconds)
    if t.tcdm_file:
        found = tcdm_data.task_file(t.tcdm_file, data.tcdm_root)
        if found is not None:
            return found
    root = data.tcdm_root or os.environ.get(tcdm_data.ENV_TCDM_ROOT)
    if t.trajectory == "grab":
        need = "GRAB (set GRAB_ROOT to your GRAB download and MANO_DIR to the folder holding mano/MANO_RIGHT.pkl)"
    elif t.trajectory == "adroit":
        need = f"ADROIT demonstrations (set ADROIT_DATA or pass --adroit-data: a DAPG {adroit.TASKS[str(t.id)][0]}-v0_demos.pickle, D4RL or Minari file)"
    else:
        need = "its TCDM task file"
    alt = f" or the TCDM task file trajectories/{t.tcdm_file} (shipped in raw_data/tcdm; or set TCDM_ROOT to a TCDM clone)" if t.tcdm_file else ""
    raise DataNotFoundError(f"task {t.id} needs {need}{alt}", where=root or None, fix="point at the data and run again (GRAB, MANO and GrabNet are licence-gated and not shipped)")


def task_target(task: str, data: DataPaths = DataPaths(), raw_data: str | None = None, demo: int | None = None, max_seconds: float | None = None):
    """A task argument -> what compile_task takes: a task file (.toml, .npz), an embedded task id
    (``raw_data``/tasks/<id>.toml, which wins over a catalog id of the same name), or a catalog id
    resolved from the user's data (``resolve``); an unknown id is find_task's one-line error."""
    from pathlib import Path

    from task_compiler.catalog import CATALOG
    from task_compiler.errors import TaskCompilerError
    from task_compiler.paths import raw_data_dir
    from task_compiler.taskspec import find_task
    from task_compiler.types import TaskId

    p = Path(task)
    if p.suffix in (".toml", ".npz") or p.is_file():
        return find_task(task, Path("."))
    tid = str(TaskId.parse(task))
    try:
        embedded = (raw_data_dir(raw_data) / "tasks" / f"{tid}.toml").is_file()
    except TaskCompilerError:  # no raw_data folder: catalog ids still work
        embedded = False
    if tid in CATALOG and not embedded:
        return resolve(tid, data, demo, max_seconds)
    return find_task(task, raw_data_dir(raw_data))
