"""Compile a catalog suite (TCDM-30 or TCDM-50) in parallel and summarise it.

Each task resolves its own data (``resolve.resolve``); a task whose data is not given is a
"no data" row, not a failure of the run. Workers share one pipeline cache, so an object is
decomposed once for every robot.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from pathlib import Path

from task_compiler import catalog, resolve
from task_compiler.launch import Local


@dataclass(frozen=True)
class Row:
    task: str
    robot: str
    status: str  # "written" | "up to date" | "no data" | "FAIL"
    seconds: float
    note: str


def _one(job) -> Row:
    task, robot, out, cache, data = job
    os.environ.setdefault("TASK_COMPILER_PROGRESS", "0")
    from task_compiler.errors import DataNotFoundError, TaskCompilerError
    from task_compiler.pipeline import Cache, compile_task

    t0 = time.perf_counter()
    r = robot or (catalog.get(task).robot if task in catalog.CATALOG else None)
    try:
        target = resolve.task_target(task, data)
        res = compile_task(target, r, Path(out), Cache(Path(cache)), tcdm_root=data.tcdm_root)
        r = r or Path(res.bundle).parent.name  # an embedded task's own robot
        return Row(task, r, res.status, time.perf_counter() - t0, ", ".join(res.warnings))
    except DataNotFoundError as e:
        return Row(task, r or "-", "no data", time.perf_counter() - t0, e.what)
    except TaskCompilerError as e:
        return Row(task, r or "-", "FAIL", time.perf_counter() - t0, e.what)
    except Exception as e:  # one broken task must not stop the suite: report it
        return Row(task, r or "-", "FAIL", time.perf_counter() - t0, f"internal error {type(e).__name__}: {e}")


def compile_suite(
    suite: str,
    robot: str | None,
    out: Path,
    cache: Path,
    jobs: int = 2,
    data: resolve.DataPaths = resolve.DataPaths(),
    progress: bool = True,
    launcher=None,
    tasks: list[str] | None = None,
    on_row=None,
) -> list[Row]:
    """Every task of ``suite`` (or ``tasks``) onto ``robot`` (None: each task's own). ``launcher``
    (launch.py): where the compiles run, each result counted in the progress bar as it arrives
    (a ``Local`` launcher passed in keeps its pool for the next call); None: ``jobs`` local processes. ``on_row(row)`` is called with each row as it arrives (the CLI's
    table filling in above the progress bar). A compile is safe to run twice (bundles are written to a
    temporary folder and renamed, under a lock; an up-to-date bundle is found, not rewritten)."""
    from task_compiler.progress import bar

    tasks = tasks or [str(t.id) for t in catalog.suite(suite)]
    work = [(t, robot, str(out), str(cache), data) for t in tasks]

    def seen(row: Row) -> Row:
        if on_row is not None:
            on_row(row)
        return row

    if launcher is None and jobs <= 1:
        return [seen(_one(w)) for w in bar(work, desc=f"compiling {suite}")]
    own = launcher is None
    launcher = Local(jobs) if own else launcher
    try:
        done = {}
        for job, row in bar(launcher.run(_one, work), desc=f"compiling {suite} ({launcher.name})", total=len(work)):
            done[job[0]] = seen(row)
        return [done[t] for t in tasks]
    finally:
        if own:
            launcher.close()


def row_line(r: Row) -> str:
    """One row as it arrives."""
    return f"{r.task:24s} {r.robot:8s} {r.status:10s} {r.seconds:7.1f} s  {r.note[:110]}".rstrip()


def summary(rows: list[Row], wall: float) -> str:
    head = ("task", "robot", "status", "s", "warnings / reason")
    body = [(r.task, r.robot, r.status, f"{r.seconds:.1f}", r.note[:110]) for r in rows]
    w = [max(len(x[i]) for x in body + [head]) for i in range(4)]
    lines = ["  ".join(c.ljust(w[i]) if i < 4 else c for i, c in enumerate(x)).rstrip() for x in [head] + body]
    counts = {s: sum(1 for r in rows if r.status == s) for s in ("written", "up to date", "no data", "FAIL")}
    lines.append(f"{len(rows)} tasks in {wall:.0f} s: " + ", ".join(f"{v} {k}" for k, v in counts.items() if v))
    return "\n".join(lines)
