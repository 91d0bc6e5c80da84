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
"""

from __future__ import annotations

import json
import os
import pickle
import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from task_compiler.errors import DataNotFoundError, TaskFileError
from task_compiler.sources import Source
from task_compiler.sources.safe_pickle import restricted_load

ENV_ADROIT_DATA = "ADROIT_DATA"
ADROIT_LICENCE = "Apache-2.0 (DAPG demonstrations and ADROIT models, Vikash Kumar / Aravind Rajeswaran)"
#: Physics steps per action in every DAPG environment (gymnasium-robotics adroit_*.py, frame_skip=5).
FRAME_SKIP = 5


@dataclass(frozen=True)
class Suite:
    """One DAPG environment: its scene in gymnasium-robotics and what identifies and restores it.

    state_keys: the initial-state keys besides qpos and qvel (detection and restore).
    object_roots: top-level bodies of the task's objects (their subtrees are "the object").
    tracked: the frame whose pose is the object trajectory: ("site" | "body", name).
    obs_qpos: (observation slice, qpos slice) that should agree (the hand joints).
    success: (measure name, function(model, data) -> value, threshold, "ge" | "le").
    """

    name: str
    xml: str
    state_keys: tuple[str, ...]
    object_roots: tuple[str, ...]
    tracked: tuple[str, str]
    obs_qpos: tuple[slice, slice]
    success: tuple[str, Callable[[Any, Any], float], float, str]

    def restore(self, model, data, state: dict[str, np.ndarray]) -> None:
        """DAPG's ``set_env_state``: the randomised placement into the model, then qpos/qvel."""
        import mujoco

        if self.name == "door":
            model.body_pos[model.body("frame").id] = state["door_body_pos"]
        elif self.name == "hammer":
            model.body_pos[model.body("nail_board").id] = state["board_pos"]
        elif self.name == "relocate":
            model.body_pos[model.body("Object").id] = state["obj_pos"]
            model.site_pos[model.site("target").id] = state["target_pos"]
        elif self.name == "pen":
            model.body_quat[model.body("target").id] = state["desired_orien"]
        mujoco.mj_resetData(model, data)
        data.qpos[:] = state["qpos"]
        data.qvel[:] = state["qvel"]
        mujoco.mj_forward(model, data)

    def placement(self, state: dict[str, np.ndarray]) -> dict[str, list[float]]:
        """The model edits ``restore`` makes, as data (the objects stage rebuilds the scene with them):
        body name (or ``site:<name>``) -> position."""
        keys = {"door": {"frame": "door_body_pos"}, "hammer": {"nail_board": "board_pos"}, "relocate": {"Object": "obj_pos", "site:target": "target_pos"}}.get(self.name, {})
        return {name: [float(x) for x in np.asarray(state[k]).ravel()] for name, k in keys.items()}


def _qpos_of(joint: str):
    return lambda m, d: float(d.qpos[m.joint(joint).qposadr[0]])


def _site_distance(a: str, b: str):
    return lambda m, d: float(np.linalg.norm(d.site_xpos[m.site(a).id] - d.site_xpos[m.site(b).id]))


def _body_site_distance(body: str, site: str):
    return lambda m, d: float(np.linalg.norm(d.xpos[m.body(body).id] - d.site_xpos[m.site(site).id]))


def _pen_alignment(m, d) -> float:
    top, bottom = d.site_xpos[m.site("object_top").id], d.site_xpos[m.site("object_bottom").id]
    ttop, tbot = d.site_xpos[m.site("target_top").id], d.site_xpos[m.site("target_bottom").id]
    a, b = top - bottom, ttop - tbot
    return float(a @ b / (np.linalg.norm(a) * np.linalg.norm(b)))


# Success measures and thresholds: gymnasium-robotics adroit_{door,hammer,relocate,pen}.py (DAPG's).
SUITES: dict[str, Suite] = {
    "door": Suite("door", "adroit_door.xml", ("door_body_pos",), ("frame",), ("site", "S_handle"), (slice(0, 27), slice(1, 28)),
                  ("door hinge angle [rad]", _qpos_of("door_hinge"), 1.35, "ge")),
    "hammer": Suite("hammer", "adroit_hammer.xml", ("board_pos", "target_pos"), ("Object", "nail_board"), ("body", "Object"), (slice(0, 26), slice(0, 26)),
                    ("nail head to goal [m]", _site_distance("S_target", "nail_goal"), 0.01, "le")),
    "relocate": Suite("relocate", "adroit_relocate.xml", ("obj_pos", "target_pos"), ("Object",), ("body", "Object"), (slice(0, 30), slice(0, 30)),
                      ("ball to target [m]", _body_site_distance("Object", "target"), 0.1, "le")),
    "pen": Suite("pen", "adroit_pen.xml", ("desired_orien",), ("Object",), ("body", "Object"), (slice(0, 24), slice(0, 24)),
                 ("pen-target alignment", _pen_alignment, 0.95, "ge")),
}  # fmt: skip


def detect_env(keys, where: str | Path) -> str:
    """The DAPG environment an initial-state dict belongs to, from its keys."""
    keys = set(keys)
    if "door_body_pos" in keys:
        return "door"
    if "board_pos" in keys:
        return "hammer"
    if "desired_orien" in keys:
        return "pen"
    if {"obj_pos", "target_pos"} <= keys:
        return "relocate"
    raise TaskFileError(
        f"unknown ADROIT environment (state keys: {', '.join(sorted(keys)) or 'none'})",
        where=where,
        fix="expected door_body_pos (door), board_pos (hammer), obj_pos+target_pos (relocate) or desired_orien (pen); or pass --adroit-env",
    )


@dataclass(frozen=True)
class Episode:
    """One demonstration, whatever the container.

    actions: (T, nu) normalised to [-1, 1] (clipped at replay); init_state: the state dict
    (qpos, qvel and the environment's placement keys); observations: (T, obs) or None;
    rewards: (T,) or None.
    """

    env: str
    index: int
    actions: np.ndarray
    init_state: dict[str, np.ndarray]
    observations: np.ndarray | None
    rewards: np.ndarray | None
    source: str
    container: str

    def __len__(self) -> int:
        return int(self.actions.shape[0])


def _numbers(value, what: str, where: Path) -> np.ndarray:
    """A finite float array, or a one-line error naming the member."""
    a = np.asarray(value)
    if a.dtype.kind not in "fiub":
        raise TaskFileError(f"{what} holds {a.dtype} values, not numbers", where=where, fix="is this an ADROIT demonstration file?")
    a = a.astype(np.float64)
    if not np.all(np.isfinite(a)):
        bad = tuple(int(i) for i in np.argwhere(~np.isfinite(a))[0])
        raise TaskFileError(f"{what} holds a non-finite value at {bad}", where=where, fix="the demonstration is damaged: drop this episode (--demo picks another) or re-record it")
    return a


def _episode(env: str | None, index: int, actions, init_state, observations, rewards, where: Path, container: str) -> Episode:
    actions = _numbers(actions, f"episode {index}: actions", where)
    if actions.ndim != 2 or len(actions) == 0:
        raise TaskFileError(f"episode {index}: actions have shape {actions.shape}, expected (T, nu)", where=where, fix="is this an ADROIT demonstration file?")
    state = {k: _numbers(v, f"episode {index}: initial state '{k}'", where) for k, v in init_state.items()}
    for k in ("qpos", "qvel"):
        if k not in state:
            raise TaskFileError(f"episode {index}: initial state lacks '{k}'", where=where, fix="the file must hold each episode's qpos and qvel")
    env = env or detect_env(state, where)
    if env not in SUITES:
        raise TaskFileError(f"unknown ADROIT environment '{env}'", where=where, fix=f"known: {', '.join(SUITES)}")
    missing = [k for k in SUITES[env].state_keys if k not in state]
    if missing:
        raise TaskFileError(f"episode {index}: {env} initial state lacks '{missing[0]}'", where=where, fix=f"a {env} state holds qpos, qvel, {', '.join(SUITES[env].state_keys)}")
    obs = None if observations is None else _numbers(observations, f"episode {index}: observations", where)
    rew = None if rewards is None else _numbers(rewards, f"episode {index}: rewards", where).ravel()
    for name, arr in (("observations", obs), ("rewards", rew)):
        if arr is not None and len(arr) != len(actions):
            raise TaskFileError(f"episode {index}: {len(arr)} {name} rows for {len(actions)} actions", where=where, fix="episodes of inconsistent lengths: rebuild the file")
    return Episode(env, index, actions, state, obs, rew, str(where), container)


def read_dapg(path: str | Path, env: str | None = None) -> list[Episode]:
    """A DAPG demonstration pickle (a list of episode dicts), through the restricted unpickler."""
    path = Path(path)
    if not path.is_file():
        raise DataNotFoundError("ADROIT demonstration file not found", where=path, fix=f"pass --adroit-data PATH or set {ENV_ADROIT_DATA}")
    try:
        demos = restricted_load(path.read_bytes())
    except pickle.UnpicklingError as e:
        if str(e).startswith("refused global"):
            raise TaskFileError(f"pickle refused by the restricted unpickler ({e})", where=path, fix="DAPG demonstration pickles hold only numpy arrays; this file is not one") from None
        raise TaskFileError(f"not a readable pickle ({e})", where=path, fix="the file is truncated or corrupt: download it again") from None
    except (EOFError, ValueError, TypeError, IndexError) as e:
        raise TaskFileError(f"not a readable pickle ({type(e).__name__}: {e})", where=path, fix="the file is truncated or corrupt: download it again") from None
    if not isinstance(demos, list) or not demos or not all(isinstance(d, dict) for d in demos):
        raise TaskFileError("expected a list of episode dicts", where=path, fix="is this a DAPG <env>-v0_demos.pickle?")
    out = []
    for i, d in enumerate(demos):
        for k in ("actions", "init_state_dict"):
            if k not in d:
                raise TaskFileError(f"episode {i} lacks '{k}'", where=path, fix="is this a DAPG <env>-v0_demos.pickle?")
        out.append(_episode(env, i, d["actions"], d["init_state_dict"], d.get("observations"), d.get("rewards"), path, "dapg"))
    return out


def _h5(path: Path):
    import h5py

    try:
        return h5py.File(path, "r")
    except OSError as e:
        raise TaskFileError(f"not a readable HDF5 file ({e})", where=path, fix="the file is truncated or corrupt: download it again") from None


def _dataset(group, key: str, where: Path, fix: str) -> np.ndarray:
    import h5py

    item = group.get(key)
    if not isinstance(item, h5py.Dataset):
        raise TaskFileError(f"missing dataset '{group.name.rstrip('/')}/{key}'", where=where, fix=fix)
    return item[()]


def read_d4rl(path: str | Path, env: str | None = None) -> list[Episode]:
    """A D4RL HDF5 file: flat arrays split into episodes where ``timeouts`` is True."""
    path = Path(path)
    fix = "a D4RL file holds observations, actions, rewards, timeouts and infos/<state key>"
    with _h5(path) as f:
        actions = _dataset(f, "actions", path, fix)
        timeouts = _dataset(f, "timeouts", path, fix).astype(bool)
        obs = _dataset(f, "observations", path, fix) if "observations" in f else None
        rew = _dataset(f, "rewards", path, fix) if "rewards" in f else None
        infos = f.get("infos")
        if infos is None:
            raise TaskFileError("missing group 'infos' (the per-step states)", where=path, fix=fix)
        states = {k: infos[k][()] for k in infos if not hasattr(infos[k], "keys")}
    n = len(actions)
    for name, arr in [("timeouts", timeouts), ("observations", obs), ("rewards", rew)] + [(f"infos/{k}", v) for k, v in states.items()]:
        if arr is not None and len(arr) != n:
            raise TaskFileError(f"dataset '{name}' has {len(arr)} rows, actions {n}", where=path, fix="datasets of inconsistent lengths: rebuild the file")
    ends = list(np.nonzero(timeouts)[0] + 1)
    if not ends or ends[-1] != n:
        ends.append(n)
    out, start = [], 0
    for i, end in enumerate(ends):
        init = {k: v[start] for k, v in states.items()}
        out.append(_episode(env, i, actions[start:end], init, None if obs is None else obs[start:end], None if rew is None else rew[start:end], path, "d4rl"))
        start = end
    return out


def _minari_file(path: Path) -> Path:
    if path.is_dir():
        f = path / "data" / "main_data.hdf5"
        if not f.is_file():
            raise DataNotFoundError("no data/main_data.hdf5 in the Minari dataset folder", where=path, fix="point at <root>/D4RL/<env>/<name>-v2 (it holds metadata.json and data/)")
        return f
    return path


def read_minari(path: str | Path, env: str | None = None) -> list[Episode]:
    """A Minari dataset (folder or its main_data.hdf5): one ``episode_<id>`` group per episode."""
    import h5py

    path = Path(path)
    f_path = _minari_file(path)
    meta = f_path.parent.parent / "metadata.json"
    if env is None and meta.is_file():
        try:
            env_spec = json.loads(meta.read_text()).get("env_spec") or ""
        except json.JSONDecodeError:
            env_spec = ""
        m = re.search(r"Adroit(?:Hand)?(Door|Hammer|Relocate|Pen)", str(env_spec))
        env = m.group(1).lower() if m else None
    fix = "a Minari episode holds observations (T+1 rows), actions (T), rewards and infos/state/<key>"
    out = []
    with _h5(f_path) as f:
        names = sorted((k for k in f if k.startswith("episode_")), key=lambda k: int(k.split("_")[1]) if k.split("_")[1].isdigit() else -1)
        if not names:
            raise TaskFileError("no episode_<id> groups", where=f_path, fix="is this a Minari main_data.hdf5?")
        for i, name in enumerate(names):
            g = f[name]
            actions = _dataset(g, "actions", f_path, fix)
            obs = _dataset(g, "observations", f_path, fix) if "observations" in g else None
            if obs is not None and len(obs) != len(actions) + 1:
                raise TaskFileError(f"{name}: {len(obs)} observation rows for {len(actions)} actions (expected T+1)", where=f_path, fix="episodes of inconsistent lengths: rebuild the file")
            infos = g.get("infos")
            state_group = infos.get("state") if infos is not None and isinstance(infos.get("state"), h5py.Group) else infos
            if state_group is None:
                raise TaskFileError(f"{name}: missing group 'infos/state'", where=f_path, fix=fix)
            init = {k: state_group[k][0] for k in state_group if isinstance(state_group[k], h5py.Dataset) and state_group[k].ndim >= 1 and state_group[k].shape[0] > 0}
            rew = g["rewards"][()] if "rewards" in g else None
            out.append(_episode(env, i, actions, init, None if obs is None else obs[:-1], rew, f_path, "minari"))
    return out


def read_episodes(path: str | Path, env: str | None = None) -> list[Episode]:
    """Any of the three containers, by what the path is."""
    path = Path(path)
    if not path.exists():
        raise DataNotFoundError("ADROIT demonstration data not found", where=path, fix=f"pass --adroit-data PATH or set {ENV_ADROIT_DATA} (a DAPG .pickle, a D4RL .hdf5 or a Minari dataset folder)")
    if path.is_dir() or path.name == "main_data.hdf5":
        return read_minari(path, env)
    if path.suffix in (".hdf5", ".h5"):
        with _h5(path) as f:
            minari = any(k.startswith("episode_") for k in f)
        return read_minari(path, env) if minari else read_d4rl(path, env)
    if path.suffix not in (".pickle", ".pkl"):
        raise TaskFileError(f"'{path.suffix}' is not an ADROIT demonstration container", where=path, fix="give a DAPG .pickle, a D4RL .hdf5 or a Minari dataset folder")
    return read_dapg(path, env)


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


# ---------------------------------------------------------------- the suite's scenes


def suite_xml(env: str) -> Path:
    from task_compiler.robots.adroit import assets_dir

    return assets_dir() / SUITES[env].xml


def suite_model(env: str):
    """The DAPG scene with DAPG's actuator sensitivities (gymnasium-robotics adroit_*.py ``__init__``):
    wrist gain 10 / bias -10, finger gain 1 / bias -1; the arm keeps the XML's."""
    import mujoco

    model = mujoco.MjModel.from_xml_path(str(suite_xml(env)))
    a0, a1 = model.actuator("A_WRJ1").id, model.actuator("A_WRJ0").id
    f0, f1 = model.actuator("A_FFJ3").id, model.actuator("A_THJ0").id
    model.actuator_gainprm[a0 : a1 + 1, :3] = [10, 0, 0]
    model.actuator_biasprm[a0 : a1 + 1, :3] = [0, -10, 0]
    model.actuator_gainprm[f0 : f1 + 1, :3] = [1, 0, 0]
    model.actuator_biasprm[f0 : f1 + 1, :3] = [0, -1, 0]
    return model


def subtree_geoms(model, roots) -> list[int]:
    """Collision geoms of the bodies under (and including) each named root."""
    ids = {model.body(r).id for r in roots}
    inside = []
    for b in range(model.nbody):
        x = b
        while x > 0 and x not in ids:
            x = model.body_parentid[x]
        if x in ids:
            inside.append(b)
    s = set(inside)
    return [g for g in range(model.ngeom) if model.geom_bodyid[g] in s and (model.geom_contype[g] or model.geom_conaffinity[g])]


@dataclass(frozen=True)
class Replay:
    """An episode replayed in physics: state at each control step 0..T (T + 1 rows).

    qpos: (T+1, nq) full scene qpos (joint_names order); object_pos/quat: the tracked frame
    (world = task frame); contact: hand-object touch (distance <= 0) at each step; measure: the success
    measure at each step; obs_error: |stored observation - replay| over the hand joints
    (median, max) or None.
    """

    episode: Episode
    dt: float
    joint_names: tuple[str, ...]
    qpos: np.ndarray
    object_pos: np.ndarray
    object_quat: np.ndarray
    contact: np.ndarray
    measure: np.ndarray
    obs_error: tuple[float, float] | None = None
    clipped: int = 0

    @property
    def suite(self) -> Suite:
        return SUITES[self.episode.env]

    @property
    def final_measure(self) -> float:
        return float(self.measure[-1])

    @property
    def success(self) -> bool:
        _, _, thr, how = self.suite.success
        v = self.final_measure
        return v >= thr if how == "ge" else v <= thr

    def score(self) -> float:
        """Higher is better (for choosing a demonstration)."""
        return self.final_measure if self.suite.success[3] == "ge" else -self.final_measure

    def line(self) -> str:
        name = self.suite.success[0]
        obs = f"; stored observations off by median {self.obs_error[0]:.4f}, max {self.obs_error[1]:.3f} (hand joints)" if self.obs_error else ""
        return f"demo {self.episode.index}: {len(self.episode)} steps, final {name} {self.final_measure:.3f} ({'success' if self.success else 'not reached'}){obs}"


def replay(episode: Episode) -> Replay:
    """Restore the initial state in the suite's scene and apply the de-normalised actions
    (clip to [-1, 1], ctrl = mid + a * half_range, FRAME_SKIP physics steps each)."""
    import mujoco

    suite = SUITES[episode.env]
    model = suite_model(episode.env)
    data = mujoco.MjData(model)
    where = episode.source
    if episode.actions.shape[1] != model.nu:
        raise TaskFileError(
            f"episode {episode.index}: actions are {episode.actions.shape[1]} wide, the {episode.env} scene has {model.nu} actuators",
            where=where,
            fix=f"is this {episode.env} data? pass the right --adroit-env",
        )
    for k, n in (("qpos", model.nq), ("qvel", model.nv)):
        if episode.init_state[k].shape != (n,):
            raise TaskFileError(
                f"episode {episode.index}: initial {k} has shape {episode.init_state[k].shape}, the {episode.env} scene needs ({n},)", where=where, fix="is this the right environment?"
            )
    suite.restore(model, data, episode.init_state)
    lo, hi = model.actuator_ctrlrange.T
    mid, half = (hi + lo) / 2.0, (hi - lo) / 2.0
    kind, name = suite.tracked
    tid = model.site(name).id if kind == "site" else model.body(name).id
    obj = set(subtree_geoms(model, suite.object_roots))
    hand = set(subtree_geoms(model, ("forearm",)))
    measure_fn = suite.success[1]
    T = len(episode)
    qpos = np.zeros((T + 1, model.nq))
    pos, quat = np.zeros((T + 1, 3)), np.zeros((T + 1, 4))
    contact = np.zeros(T + 1, dtype=bool)
    measure = np.zeros(T + 1)

    def record(t: int) -> None:
        qpos[t] = data.qpos
        if kind == "site":
            pos[t] = data.site_xpos[tid]
            mujoco.mju_mat2Quat(quat[t], data.site_xmat[tid])
        else:
            pos[t], quat[t] = data.xpos[tid], data.xquat[tid]
        for c in data.contact[: data.ncon]:  # touching, not merely inside the contact margin
            g1, g2 = int(c.geom1), int(c.geom2)
            if c.dist <= 0 and ((g1 in hand and g2 in obj) or (g2 in hand and g1 in obj)):
                contact[t] = True
                break
        measure[t] = measure_fn(model, data)

    record(0)
    clipped = int(np.sum(np.abs(episode.actions) > 1.0))
    for t, a in enumerate(episode.actions):
        data.ctrl[:] = mid + np.clip(a, -1.0, 1.0) * half
        mujoco.mj_step(model, data, nstep=FRAME_SKIP)
        mujoco.mj_forward(model, data)  # positions and contacts of the new state (mj_step leaves the old one's)
        record(t + 1)
    obs_err = None
    if episode.observations is not None:
        o_sl, q_sl = suite.obs_qpos
        if episode.observations.shape[1] >= o_sl.stop:
            err = np.abs(episode.observations[:, o_sl] - qpos[:-1, q_sl])
            obs_err = (float(np.median(err)), float(err.max()))
    from task_compiler.sources.animator import make_sign_continuous

    names = tuple(model.joint(j).name for j in range(model.njnt))
    return Replay(episode, model.opt.timestep * FRAME_SKIP, names, qpos, pos, make_sign_continuous(quat), contact, measure, obs_err, clipped)


def choose(replays: list[Replay], demo: int | None, where: str | Path) -> Replay:
    """The requested demonstration, or the best by the suite's success measure."""
    if demo is not None:
        if not 0 <= demo < len(replays):
            raise TaskFileError(f"demo {demo} does not exist ({len(replays)} episodes)", where=where, fix=f"use --demo 0..{len(replays) - 1}")
        return replays[demo]
    return max(replays, key=lambda r: r.score())


# ---------------------------------------------------------------- an episode -> a task


@dataclass(frozen=True)
class Window:
    """The manipulation window of a replay: from the pre-grasp step to the end of the object's motion."""

    pregrasp: int
    contact: int
    end: int


def manipulation_window(rep: Replay, max_seconds: float | None = None) -> Window:
    """Pre-grasp = the last step before hand-object contact begins; the window ends where the
    object last moves (or after ``max_seconds``)."""
    where = rep.episode.source
    touching = np.nonzero(rep.contact)[0]
    if len(touching) == 0:
        raise TaskFileError(f"demo {rep.episode.index} never touches the object", where=where, fix="choose another demonstration (--demo k)")
    c0 = int(touching[0])
    if c0 == 0:
        raise TaskFileError(f"demo {rep.episode.index} starts in contact with the object (no pre-grasp state)", where=where, fix="choose another demonstration (--demo k)")
    from task_compiler.sources.animator import motion_end

    end = motion_end(rep.object_pos, rep.object_quat, rep.dt, c0, c0 - 1, max_seconds)
    return Window(c0 - 1, c0, end)


def resample(rep: Replay, win: Window, control_dt: float) -> dict[str, np.ndarray]:
    """The window at the control rate: positions by cubic spline, orientations by SLERP, joints
    by linear interpolation (exact at the source steps)."""
    from task_compiler.sources.animator import resample_track

    idx = np.arange(win.pregrasp, win.end + 1)
    t_src = (idx - win.pregrasp) * rep.dt
    t, pos, quat = resample_track(t_src, rep.object_pos[idx], rep.object_quat[idx], control_dt)
    qpos = np.array([np.interp(t, t_src, rep.qpos[idx, k]) for k in range(rep.qpos.shape[1])]).T
    return {"time": t, "object_pos": pos, "object_quat": quat, "qpos": qpos}


# ---------------------------------------------------------------- ADROIT data as a task source

#: TCDM-50's tasks from ADROIT tele-op: task id -> (environment, physics timestep [s], substeps).
#: hammer-strike runs at 0.002 s as in TCDM (nail impacts); one control step is 0.04 s for all.
TASKS = {"door-open": ("door", 0.004, 10), "hammer-strike": ("hammer", 0.002, 20), "spheremedium-relocate": ("relocate", 0.004, 10)}


def data_hash(path: Path) -> str:
    from task_compiler.hashing import sha256_file

    return sha256_file(_minari_file(path) if path.is_dir() else path)


def task_spec(task_id: str, data: str | Path | None = None, env: str | None = None, demo: int | None = None, max_seconds: float | None = None):
    """A TaskSpec for an ADROIT task (``TASKS``) from the user's demonstrations."""
    from task_compiler.taskspec import TaskSpec
    from task_compiler.types import ControlSettings, ObjectSpec, RewardParams, TaskId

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
        raw={"adroit": {"file": path.name, "env": env, "demo": demo, "max_seconds": max_seconds}, "pregrasp": {"joints": "tele-op"}},
    )


def load(spec):
    """The Demonstration of an ADROIT task: every episode replayed, one chosen, its window resampled."""
    from task_compiler.progress import bar
    from task_compiler.robots import get_robot
    from task_compiler.types import Demonstration, ObjectTrajectory, SourceFile

    cfg = spec.raw["adroit"]
    episodes = read_episodes(spec.path, cfg["env"])
    if episodes[0].env != cfg["env"]:
        raise TaskFileError(f"the data is {episodes[0].env} data, task {spec.task_id} needs {cfg['env']}", where=spec.path, fix=f"point --adroit-data at {cfg['env']} demonstrations")
    replays = [replay(e) for e in bar(episodes, desc=f"replaying {len(episodes)} {cfg['env']} demos")]
    rep = choose(replays, cfg["demo"], spec.path)
    win = manipulation_window(rep, cfg["max_seconds"])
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
    return {"data": spec.sha256, **{k: v for k, v in spec.raw["adroit"].items() if k != "file"}}


SOURCE = Source("adroit", 1, ("numpy", "scipy", "mujoco", "gymnasium-robotics"), load, _key_config)
