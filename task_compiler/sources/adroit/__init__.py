"""ADROIT tele-op demonstrations (the DAPG suite): three containers, one episode type, physics replay.

Containers (``../shared/docs/formats.md``):

- DAPG pickles: a list of dicts {actions (T, nu), observations (T, obs), rewards (T,),
  init_state_dict}; read with the restricted unpickler (numpy arrays only).
- D4RL HDF5: flat arrays, an episode ends where ``timeouts`` is True; the state at each step
  under ``infos/<key>`` (the episode's first row is its initial state).
- Minari: ``<dataset>/metadata.json`` + ``data/main_data.hdf5``; one ``episode_<id>`` group each,
  observations one row longer than actions, the state under ``infos/state/<key>`` (or
  ``infos/<key>``).

The stored observations are not ground truth: the trajectory comes from replaying the actions
from the initial state in the suite's own scene (``replay``), as DAPG's environments step them.

The package: ``readers`` (the containers), ``suite`` (the DAPG environments and scenes), ``replay``
(physics replay and the manipulation window), and here the source itself (``SOURCE``).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from task_compiler.errors import DataNotFoundError, TaskFileError
from task_compiler.sources import Source
from task_compiler.sources.adroit.readers import ENV_ADROIT_DATA, Episode, _minari_file, read_d4rl, read_dapg, read_episodes, read_minari  # noqa: F401 - the package's API
from task_compiler.sources.adroit.replay import Replay, Window, choose, manipulation_window, replay, resample  # noqa: F401
from task_compiler.sources.adroit.suite import FRAME_SKIP, SUITES, Suite, detect_env, subtree_geoms, suite_model, suite_xml  # noqa: F401

ADROIT_LICENCE = "Apache-2.0 (DAPG demonstrations and ADROIT models, Vikash Kumar / Aravind Rajeswaran)"


def adroit_data(explicit: str | Path | None = None, env: str | None = None) -> Path:
    """The ADROIT data path: flag, then ``ADROIT_DATA``; a folder is searched for ``<env>-v0_demos.pickle``."""
    for cand in (explicit,) if explicit else (os.environ.get(ENV_ADROIT_DATA),):
        if not cand:
            continue
        p = Path(cand)
        if p.is_dir() and env and (p / f"{env}-v0_demos.pickle").is_file():
            return p / f"{env}-v0_demos.pickle"
        if p.exists():
            return p
    want = f"{env}-v0_demos.pickle" if env else "a DAPG <env>-v0_demos.pickle"
    raise DataNotFoundError(
        f"no ADROIT demonstrations given ({want}, or a D4RL / Minari file)",
        where=explicit or f"${ENV_ADROIT_DATA}",
        fix=f"pass --adroit-data PATH or set {ENV_ADROIT_DATA}",
    )


@dataclass(frozen=True)
class AdroitConfig:
    """ADROIT demonstrations as a source: the data file's name, the environment, which demo
    (None: the best by the task's success measure) and the longest window taken [s]."""

    file: str
    env: str
    demo: int | None = None
    max_seconds: float | None = None


#: TCDM-50's tasks from ADROIT tele-op: task id -> (environment, physics timestep [s], substeps).
#: hammer-strike runs at 0.002 s as in TCDM (nail impacts); one control step is 0.04 s for all.
TASKS = {"door-open": ("door", 0.004, 10), "hammer-strike": ("hammer", 0.002, 20), "spheremedium-relocate": ("relocate", 0.004, 10)}


def data_hash(path: Path) -> str:
    from task_compiler.hashing import sha256_file

    return sha256_file(_minari_file(path) if path.is_dir() else path)


def task_spec(task_id: str, data: str | Path | None = None, env: str | None = None, demo: int | None = None, max_seconds: float | None = None):
    """A TaskSpec for an ADROIT task (``TASKS``) from the user's demonstrations."""
    from task_compiler.types import ControlSettings, ObjectSpec, RewardParams, TaskId, TaskSpec

    tid = TaskId.parse(task_id)
    if str(tid) not in TASKS and env is None:
        raise TaskFileError(f"'{tid}' is not an ADROIT task", fix=f"known: {', '.join(TASKS)}; or give --adroit-env")
    task_env, timestep, substeps = TASKS.get(str(tid), (env, 0.004, 10))
    env = env or task_env
    path = adroit_data(data, env).resolve()
    return TaskSpec(
        path=path,
        sha256=data_hash(path),
        task_id=tid,
        description=f"ADROIT tele-op {env} ({path.name}), {'demo ' + str(demo) if demo is not None else 'best demo by the success measure'}",
        robot="adroit",
        licence=ADROIT_LICENCE,
        source="adroit",
        control=ControlSettings(timestep=timestep, substeps=substeps),
        reward=RewardParams(),
        object=ObjectSpec(name=f"dapg-{env}", shape="suite", params={"env": env}, mass_from="hulls"),
        config=AdroitConfig(path.name, env, demo, max_seconds),
        pregrasp={"joints": "tele-op"},
    )


def load(spec):
    """The Demonstration of an ADROIT task: every episode replayed, one chosen, its window resampled."""
    from task_compiler.progress import bar
    from task_compiler.robots import get_robot
    from task_compiler.types import Demonstration, ObjectTrajectory, SourceFile

    cfg = spec.config
    episodes = read_episodes(spec.path, cfg.env)
    if episodes[0].env != cfg.env:
        raise TaskFileError(f"the data is {episodes[0].env} data, task {spec.task_id} needs {cfg.env}", where=spec.path, fix=f"point --adroit-data at {cfg.env} demonstrations")
    replays = [replay(e) for e in bar(episodes, desc=f"replaying {len(episodes)} {cfg.env} demos")]
    rep = choose(replays, cfg.demo, spec.path)
    win = manipulation_window(rep, cfg.max_seconds)
    arr = resample(rep, win, spec.control.control_dt)
    names = rep.joint_names
    robot = get_robot("adroit")
    hand = np.array([[row[names.index(n)] if n in names else 0.0 for n in robot.joints] for row in arr["qpos"]])
    pre = {n: (float(rep.qpos[win.pregrasp, names.index(n)]) if n in names else 0.0) for n in robot.joints}
    obj_joints = tuple(n for n in names if n not in robot.joints)
    obj_q = arr["qpos"][:, [names.index(n) for n in obj_joints]]
    measure = rep.suite.success[0]
    per_demo = " ".join(f"{r.episode.index}:{r.final_measure:.3f}" for r in replays)
    ok = sum(r.success for r in replays)
    notes = [
        f"{len(replays)} {rep.episode.container} episodes replayed in gymnasium-robotics {rep.suite.xml}; {ok} reach the success threshold; final {measure} per demo: {per_demo}",
        rep.line() + f"; {rep.clipped} action values outside [-1, 1] clipped",
        f"chosen demo {rep.episode.index}: pre-grasp at step {win.pregrasp} (contact begins at {win.contact}), object moves until step {win.end}; "
        f"{len(arr['time'])} frames at {spec.control.control_dt:g} s",
        "task frame = the DAPG scene's world (table top at z = 0, the same forearm mount as the Adroit robot)",
    ]
    return Demonstration(
        task_id=str(spec.task_id),
        trajectory=ObjectTrajectory(time=arr["time"], position=arr["object_pos"], quaternion=arr["object_quat"]),
        robot="adroit",
        pregrasp_joints=pre,
        sources=(SourceFile(path=spec.path.name, sha256=spec.sha256, licence=ADROIT_LICENCE, role=f"ADROIT tele-op demonstrations ({rep.episode.container}), demo {rep.episode.index}"),),
        source_kind="adroit",
        notes=tuple(notes),
        hand_qpos=hand,
        hand_joints=tuple(robot.joints),
        object_joint_qpos=obj_q,
        object_joints=obj_joints,
        scene_placement=rep.suite.placement(rep.episode.init_state),
    )


def _key_config(spec, obj) -> dict:
    c = spec.config
    return {"data": spec.sha256, "env": c.env, "demo": c.demo, "max_seconds": c.max_seconds}


SOURCE = Source("adroit", 1, ("numpy", "scipy", "mujoco", "gymnasium-robotics"), load, _key_config, pregrasp_kind="Tele-Op")
