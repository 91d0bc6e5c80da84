"""Training sweeps: tasks x seeds, one resumable run folder each, on any launcher (launch.py),
summarised beside the paper's Table 4.

    OUT/bundles/...                      the compiled bundles (compiled once, by the driver)
    OUT/runs/<task>/seed<k>/             one run: TensorBoard logs, checkpoints/, policy.zip
    OUT/runs/<task>/seed<k>/result.json  written last (atomically): the run is finished
    OUT/summary.csv | summary.md | summary.png

A relaunched sweep skips finished runs and resumes the others from their newest checkpoint, so a
run killed anywhere (its worker, its node, the driver) costs at most ``checkpoint_every`` steps.
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

RESULT = "result.json"


@dataclass(frozen=True)
class RunJob:
    task: str
    seed: int
    bundle: str
    steps: int
    folder: str
    n_envs: int
    checkpoint_every: int
    eval_episodes: int


def run_one(job: RunJob) -> dict[str, Any]:
    """Train one run to ``steps`` (resuming from its checkpoints) and evaluate it; safe to run again."""
    os.environ.setdefault("TASK_COMPILER_PROGRESS", "0")
    from task_compiler.train.evaluate import evaluate
    from task_compiler.train.ppo import CHECKPOINTS, FINAL, TrainConfig, train

    folder = Path(job.folder)
    done = folder / RESULT
    if done.is_file():
        prev = _finished(done)
        if prev is not None and prev.get("steps", 0) >= job.steps:
            return prev  # finished at this length or longer
        done.unlink()  # a relaunch with more steps: continue the run from its checkpoints
    t0 = time.perf_counter()
    resumed = _checkpoint_steps(folder / CHECKPOINTS)
    policy = folder / FINAL
    if not (policy.is_file() and (folder / "policy.json").is_file() and json.loads((folder / "policy.json").read_text()).get("steps", 0) >= job.steps):
        cfg = TrainConfig(
            bundle=job.bundle,
            steps=job.steps,
            seed=job.seed,
            out=str(folder),
            n_envs=job.n_envs,
            eval_every=10**12,
            checkpoint_every=job.checkpoint_every,
            resume=resumed > 0,
            overwrite=resumed == 0,
            progress=False,
        )
        policy = train(cfg)
    ev = evaluate(job.bundle, policy, episodes=job.eval_episodes, seed=job.seed)
    out = {
        **asdict(job),
        "success": ev.success_mean,
        "error_m": ev.err_mean,
        "return": ev.return_mean,
        "resumed_from_steps": resumed,
        "seconds": time.perf_counter() - t0,
    }
    tmp = folder / f".{RESULT}.{os.getpid()}.tmp"
    tmp.write_text(json.dumps(out, indent=2))
    os.replace(tmp, done)
    return out


def _finished(path: Path) -> dict | None:
    """A run's result.json, None when absent or unreadable."""
    try:
        prev = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return prev if isinstance(prev, dict) else None


def _checkpoint_steps(folder: Path) -> int:
    """The step count of the newest checkpoint (0: none)."""
    from task_compiler.train.ppo import checkpoint_steps

    return max([0, *(checkpoint_steps(p) for p in folder.glob("ppo_*_steps.zip"))])


def compile_tasks(tasks: list[str], robot: str | None, out: Path, cache: Path, data) -> dict[str, str]:
    """Each task's bundle (compiled or found up to date), by task."""
    from task_compiler import resolve
    from task_compiler.pipeline import Cache, compile_task

    found = {}
    for t in tasks:
        res = compile_task(resolve.task_target(t, data), robot, out / "bundles", Cache(cache), tcdm_root=data.tcdm_root)
        found[t] = str(res.bundle)
    return found


def expand_tasks(tasks: str) -> list[str]:
    """A suite ('tcdm30', 'TCDM-50') or comma-separated ids/files."""
    from task_compiler import catalog

    name = tasks.lower().replace("-", "")
    if name in catalog.SUITES:
        return [str(t.id) for t in catalog.suite(name)]
    return [t for t in tasks.split(",") if t]


def sweep(tasks: list[str], robot: str | None, seeds: int, steps: int, launcher, out: Path, cache: Path, data, n_envs: int = 32, checkpoint_every: int = 20_480, eval_episodes: int = 5) -> list[dict]:
    """Compile, run every unfinished (task, seed), write the summary; returns every run's result."""
    from task_compiler.progress import bar

    out = Path(out)
    bundles = compile_tasks(tasks, robot, out, cache, data)
    jobs = [RunJob(t, s, bundles[t], steps, str(out / "runs" / t.replace("/", "_") / f"seed{s}"), n_envs, checkpoint_every, eval_episodes) for t in tasks for s in range(seeds)]
    results, todo = [], []
    for j in jobs:  # a run finished at these steps (or more) is kept; a longer sweep continues the rest
        prev = _finished(Path(j.folder) / RESULT)
        if prev is not None and prev.get("steps", 0) >= steps:
            results.append(prev)
        else:
            todo.append(j)
    if todo:
        for _, r in bar(launcher.run(run_one, todo), desc=f"sweep ({launcher.name})", total=len(todo)):
            results.append(r)
    write_summary(results, out)
    return results


def summarise(results: list[dict]) -> list[dict]:
    """Per task: seeds, mean and std of success and error, Table 4's figures."""
    import numpy as np

    from task_compiler import catalog

    rows = []
    for task in dict.fromkeys(r["task"] for r in results):
        rs = [r for r in results if r["task"] == task]
        succ, err = np.array([r["success"] for r in rs]), np.array([r["error_m"] for r in rs])
        paper = catalog.CATALOG[task].paper if task in catalog.CATALOG else None
        rows.append(
            {
                "task": task,
                "seeds": len(rs),
                "steps": rs[0]["steps"],
                "success_mean": float(succ.mean()),
                "success_std": float(succ.std()),
                "error_mean_m": float(err.mean()),
                "error_std_m": float(err.std()),
                "paper_success": None if paper is None else paper[0] / 100.0,
                "paper_error_m": None if paper is None else paper[1],
            }
        )
    return rows


def write_summary(results: list[dict], out: Path) -> tuple[Path, Path, Path | None]:
    """summary.csv, summary.md and (with matplotlib) summary.png: ours beside Table 4."""
    import csv

    rows = summarise(results)
    out.mkdir(parents=True, exist_ok=True)
    csv_path, md_path, png_path = out / "summary.csv", out / "summary.md", out / "summary.png"
    with open(csv_path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]) if rows else ["task"])
        w.writeheader()
        w.writerows(rows)

    def pct(v) -> str:
        return "-" if v is None else f"{100 * v:.1f} %"

    lines = ["| task | seeds | steps | success (mean ± std) | error mm (mean ± std) | paper success | paper error mm |", "|---|---|---|---|---|---|---|"]
    for r in rows:
        pe = "-" if r["paper_error_m"] is None else f"{1000 * r['paper_error_m']:.2f}"
        ours = f"{100 * r['success_mean']:.1f} ± {100 * r['success_std']:.1f} % | {1000 * r['error_mean_m']:.2f} ± {1000 * r['error_std_m']:.2f}"
        lines.append(f"| {r['task']} | {r['seeds']} | {r['steps']} | {ours} | {pct(r['paper_success'])} | {pe} |")
    lines.append("")
    lines.append("Paper: PGDM Table 4 (Dasari, Gupta, Kumar, ICRA 2023), 3 seeds, 50M steps.")
    md_path.write_text("\n".join(lines) + "\n")
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return csv_path, md_path, None
    import numpy as np

    x = np.arange(len(rows))
    fig, ax = plt.subplots(figsize=(max(4, 1.2 * len(rows) + 2), 3.5))
    ax.bar(x - 0.2, [100 * r["success_mean"] for r in rows], 0.4, yerr=[100 * r["success_std"] for r in rows], label="this sweep", capsize=3)
    ax.bar(x + 0.2, [100 * (r["paper_success"] or 0) for r in rows], 0.4, label="PGDM Table 4 (50M steps)", alpha=0.6)
    ax.set_xticks(x, [r["task"] for r in rows], rotation=30, ha="right")
    ax.set_ylabel("success %")
    ax.set_ylim(0, 105)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(png_path, dpi=120)
    plt.close(fig)
    return csv_path, md_path, png_path
