"""Runtime: the Gymnasium env that reads bundles, and only bundles."""

from __future__ import annotations

from pathlib import Path


def make_env(bundle: str | Path, **kwargs):
    """``TaskEnv(bundle, **kwargs)``: the factory documented in the README."""
    from task_compiler.runtime.env import TaskEnv

    return TaskEnv(bundle, **kwargs)


def register_bundle(bundle: str | Path, version: int = 1) -> str:
    """Register ``TaskCompiler/<task>-<robot>-v<version>`` for gymnasium.make; returns the id."""
    import gymnasium as gym

    from task_compiler.bundle.reader import read_bundle, resolve_bundle

    path = resolve_bundle(bundle)
    b = read_bundle(path)
    env_id = f"TaskCompiler/{b.task_id}-{b.robot}-v{version}"
    if env_id not in gym.registry:
        gym.register(env_id, entry_point="task_compiler.runtime.env:TaskEnv", kwargs={"bundle": str(path)}, max_episode_steps=len(b.arrays["time"]) - 1)
    return env_id


__all__ = ["make_env", "register_bundle"]
