"""Learning curves from TensorBoard logs (PNG)."""

from __future__ import annotations

from pathlib import Path

from task_compiler.errors import TaskCompilerError

TAGS = ("rollout/ep_rew_mean", "env/obj_success", "env/obj_err", "env/step_obj_err", "env/lift_frac", "rollout/ep_len_mean", "eval/mean_reward")


def read_scalars(run_dir: Path) -> dict[str, tuple[list[int], list[float]]]:
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    files = sorted(Path(run_dir).rglob("events.out.tfevents.*"))
    if not files:
        raise TaskCompilerError("no TensorBoard event files", where=run_dir, fix="pass the --out folder of task-compiler train")
    out: dict[str, tuple[list[int], list[float]]] = {}
    for f in files:
        acc = EventAccumulator(str(f))
        acc.Reload()
        for tag in acc.Tags().get("scalars", []):
            steps, vals = out.setdefault(tag, ([], []))
            for e in acc.Scalars(tag):
                steps.append(e.step)
                vals.append(e.value)
    return out


def plot_learning_curves(run_dir: Path, png: Path, title: str = "") -> Path:
    """One run's curves, a panel per logged tag of ``TAGS``."""
    data = read_scalars(run_dir)
    tags = tuple(t for t in TAGS if t in data)
    if not tags:
        raise TaskCompilerError("no learning curve logged yet (the first PPO iteration writes them)", where=run_dir, fix="plot once the run has trained one iteration (steps_per_iteration env steps)")
    return plot_compare({"": run_dir}, png, title, tags=tags)


def plot_compare(runs: dict[str, Path], png: Path, title: str = "", upto: int | None = None, tags: tuple[str, ...] = ("rollout/ep_rew_mean", "env/obj_success")) -> Path:
    """Several runs' curves on shared axes (label -> its run folder or TensorBoard folder; one
    run with the label "" draws no legend), each up to ``upto`` env steps (None: all)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(tags), figsize=(4.5 * len(tags), 3.4), squeeze=False)
    for label, folder in runs.items():
        data = read_scalars(folder)
        for ax, tag in zip(axes[0], tags):
            if tag not in data:
                continue
            steps, vals = data[tag]
            pts = sorted((s, v) for s, v in zip(steps, vals) if upto is None or s <= upto)
            ax.plot([p[0] for p in pts], [p[1] for p in pts], label=label or None)
    for ax, tag in zip(axes[0], tags):
        ax.set_title(tag)
        ax.set_xlabel("env steps")
        ax.grid(alpha=0.3)
        if any(runs):
            ax.legend(fontsize=8)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png, dpi=110)
    plt.close(fig)
    return png
