"""Load the original TCDM env from a user's TCDM clone, for side-by-side checks (benchmarks, tests).

TCDM's code is run where it lies (``TCDM_ROOT`` on sys.path), never copied. It needs dm_control
(``pip install -e '.[parity]'``); its two imports of packages this project does not install get
shims: ``gym`` (only its GymWrapper, unused here, needs it: mapped onto gymnasium's core and
spaces) and ``cv2`` (imported by its physics module, unused for stepping).
"""

from __future__ import annotations

import os
import sys
import types
from pathlib import Path


def tcdm_root() -> Path | None:
    for cand in (
        os.environ.get("TCDM_ROOT"),
        (os.environ.get("TASK_COMPILER_REFERENCE") or "") and Path(os.environ["TASK_COMPILER_REFERENCE"]) / "tcdm",
        Path(__file__).resolve().parents[2] / "shared" / "data" / "tcdm",
    ):
        if cand and (Path(cand) / "tcdm" / "envs" / "suite").is_dir():
            return Path(cand)
    return None


def why_unavailable() -> str | None:
    """None when the original env can be loaded, else the reason."""
    if tcdm_root() is None:
        return "no TCDM clone with its code (set TCDM_ROOT or TASK_COMPILER_REFERENCE)"
    try:
        import dm_control  # noqa: F401
        import pyquaternion  # noqa: F401
        import yaml  # noqa: F401
    except ImportError as e:
        return f"{e.name} is not installed (pip install -e '.[parity]')"
    return None


def suite():
    """TCDM's ``tcdm.envs.suite`` module."""
    root = str(tcdm_root())
    if root not in sys.path:
        sys.path.insert(0, root)
    os.environ.setdefault("MUJOCO_GL", "egl")
    added = []
    if "gym" not in sys.modules:
        import gymnasium

        gym = types.ModuleType("gym")
        gym.core, gym.spaces = gymnasium.core, gymnasium.spaces
        sys.modules["gym"] = gym
        added.append("gym")
    if "cv2" not in sys.modules:
        sys.modules["cv2"] = types.ModuleType("cv2")
        added.append("cv2")
    try:
        from tcdm.envs import suite as s
    finally:  # TCDM's modules keep what they bound; nobody else sees the shims (SB3 probes for gym)
        for name in added:
            sys.modules.pop(name, None)
    return s


def domain_task(file_stem: str) -> tuple[str, str]:
    """TCDM's suite names of a task file: banana_pass1 -> (banana, pass1), dhand_cup -> (dhand, cup)."""
    parts = file_stem.split("_")
    return parts[0], "".join(parts[1:])


def load(file_stem: str, pregrasp: str = "initialized"):
    """The original env (dm_control Environment) of ``<trajectories>/<file_stem>.npz``."""
    domain, task = domain_task(file_stem)
    return suite().load(domain, task, task_kwargs={"pregrasp": pregrasp})
