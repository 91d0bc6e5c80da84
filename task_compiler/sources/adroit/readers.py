"""ADROIT demonstrations read from their three containers into one ``Episode`` type (see the package docstring)."""

from __future__ import annotations

import json
import pickle
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from task_compiler.constants import ENV_ADROIT_DATA  # noqa: F401 - named once there, read (and re-exported) here
from task_compiler.errors import DataNotFoundError, TaskFileError
from task_compiler.sources.adroit.suite import SUITES, detect_env
from task_compiler.sources.safe_pickle import restricted_load

#: where the user's ADROIT demonstrations are (a file or a folder)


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
    for name, arr, ndim in (("actions", actions, 2), ("timeouts", timeouts, 1)):
        if np.ndim(arr) != ndim:
            raise TaskFileError(f"dataset '{name}' has shape {np.shape(arr)}, expected {'(steps, nu)' if ndim == 2 else '(steps,)'}", where=path, fix=fix)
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
