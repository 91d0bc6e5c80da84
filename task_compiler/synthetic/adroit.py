"""Build ADROIT demonstration files in the three containers at test time.

- ``to_d4rl`` / ``to_minari`` convert episodes (e.g. two of the real DAPG door demos in
  ``../shared``) into the D4RL and Minari HDF5 layouts; nothing converted is committed.
- ``synthetic_episode`` makes a small SYNTHETIC episode for a suite scene (no real data
  behind it): the hand is placed over the object and closes its fingers, then lifts.
"""

from __future__ import annotations

import json
import pickle
from pathlib import Path

import numpy as np

from task_compiler.sources.adroit import FRAME_SKIP, SUITES, Episode, replay, suite_model


def _states(ep: Episode) -> dict[str, np.ndarray]:
    """Per-step states (T rows) by replaying: qpos, qvel and the placement keys (constant)."""
    import mujoco

    rep = replay(ep)
    rows = {"qpos": rep.qpos[:-1]}
    model = suite_model(ep.env)
    data = mujoco.MjData(model)
    SUITES[ep.env].restore(model, data, ep.init_state)
    lo, hi = model.actuator_ctrlrange.T
    qvel = [data.qvel.copy()]
    for a in ep.actions[:-1]:
        data.ctrl[:] = (hi + lo) / 2 + np.clip(a, -1, 1) * (hi - lo) / 2
        mujoco.mj_step(model, data, nstep=FRAME_SKIP)
        qvel.append(data.qvel.copy())
    rows["qvel"] = np.array(qvel)
    rows["qpos"][0], rows["qvel"][0] = ep.init_state["qpos"], ep.init_state["qvel"]
    for k, v in ep.init_state.items():
        if k not in rows:
            rows[k] = np.repeat(np.asarray(v)[None], len(ep), axis=0)
    return rows


def to_d4rl(episodes: list[Episode], path: Path) -> Path:
    import h5py

    with h5py.File(path, "w") as f:
        f["actions"] = np.concatenate([e.actions for e in episodes]).astype(np.float32)
        f["observations"] = np.concatenate([e.observations for e in episodes]).astype(np.float32)
        f["rewards"] = np.concatenate([e.rewards for e in episodes]).astype(np.float32)
        f["terminals"] = np.zeros(sum(len(e) for e in episodes), dtype=bool)
        f["timeouts"] = np.concatenate([np.arange(len(e)) == len(e) - 1 for e in episodes])
        states = [_states(e) for e in episodes]
        for k in states[0]:
            f[f"infos/{k}"] = np.concatenate([s[k] for s in states])
    return path


def to_minari(episodes: list[Episode], root: Path, env: str = "door") -> Path:
    import h5py

    ds = root / "D4RL" / env / "human-v2"
    (ds / "data").mkdir(parents=True, exist_ok=True)
    (ds / "metadata.json").write_text(json.dumps({"dataset_id": f"D4RL/{env}/human-v2", "env_spec": json.dumps({"id": f"Adroit{env.capitalize()}-v1"}), "total_episodes": len(episodes)}))
    with h5py.File(ds / "data" / "main_data.hdf5", "w") as f:
        for i, e in enumerate(episodes):
            g = f.create_group(f"episode_{i}")
            g.attrs["id"], g.attrs["total_steps"], g.attrs["seed"] = i, len(e), 0
            g["observations"] = np.concatenate([e.observations, e.observations[-1:]])
            g["actions"] = e.actions
            g["rewards"] = e.rewards
            g["terminations"] = np.zeros(len(e), dtype=bool)
            g["truncations"] = np.arange(len(e)) == len(e) - 1
            s = _states(e)
            for k, v in s.items():
                g[f"infos/state/{k}"] = np.concatenate([v, v[-1:]])
            g["infos/success"] = np.zeros(len(e) + 1, dtype=bool)
    return ds


def write_dapg(episodes: list[dict], path: Path) -> Path:
    """A DAPG-format pickle (protocol 2, numpy arrays only)."""
    path.write_bytes(pickle.dumps(episodes, protocol=2))
    return path


def synthetic_episode(env: str, steps: int = 60, seed: int = 0) -> dict:
    """SYNTHETIC (made up, no real data): the fingertips start 5 cm over the object, fingers
    open, closes them over 30 steps, then lifts its arm. Returned as a DAPG episode dict."""
    import mujoco
    from scipy.optimize import least_squares

    model = suite_model(env)
    data = mujoco.MjData(model)
    obj = model.body("Object").id
    mujoco.mj_forward(model, data)
    handle = data.xpos[obj].copy() + (np.array([-0.05, 0.0, 0.0]) if env == "hammer" else 0.0)
    arm = [j for j in ("ARTx", "ARTy", "ARTz", "ARRx", "ARRy", "ARRz") if j in [model.joint(i).name for i in range(model.njnt)]]
    adr = [model.joint(j).qposadr[0] for j in arm]
    tips = [model.site(f"S_{f}tip").id for f in ("th", "ff", "mf", "rf")]
    target = handle + np.array([0.0, 0.0, 0.05 if env == "hammer" else 0.075])

    def res(x):  # the fingertips' centre over the object
        data.qpos[:] = 0
        data.qpos[adr] = x
        mujoco.mj_kinematics(model, data)
        return np.concatenate([data.site_xpos[tips].mean(axis=0) - target, 1e-3 * x])

    lo = [model.joint(j).range[0] for j in arm]
    hi = [model.joint(j).range[1] for j in arm]
    x = least_squares(res, np.zeros(len(arm)), bounds=(lo, hi)).x
    qpos = np.zeros(model.nq)
    qpos[adr] = x
    ctrl_lo, ctrl_hi = model.actuator_ctrlrange.T
    mid, half = (ctrl_hi + ctrl_lo) / 2, (ctrl_hi - ctrl_lo) / 2
    hold = np.zeros(model.nu)
    for i in range(model.nu):
        j = model.actuator_trnid[i, 0]
        hold[i] = qpos[model.jnt_qposadr[j]]
    rng = np.random.default_rng(seed)
    actions = []
    for t in range(steps):
        c = hold.copy()
        close = min(1.0, t / 30.0)
        for i in range(model.nu):
            name = model.joint(model.actuator_trnid[i, 0]).name
            if name[:2] in ("FF", "MF", "RF", "LF", "TH") and name[-1] in "012":
                c[i] = ctrl_lo[i] + close * 0.8 * (ctrl_hi[i] - ctrl_lo[i]) if name[:2] != "TH" else mid[i] + close * 0.6 * half[i]
            if name == "ARTz" and t > 35:
                c[i] = hold[i] + 0.004 * (t - 35)
        actions.append((c - mid) / half + rng.normal(0, 0.002, model.nu))
    state = {"qpos": qpos, "qvel": np.zeros(model.nv)}
    if env == "relocate":
        state.update(obj_pos=model.body_pos[obj].copy(), target_pos=np.array([0.0, 0.0, 0.2]), hand_qpos=qpos[:30].copy(), palm_pos=np.zeros(3))
    elif env == "hammer":
        state.update(board_pos=model.body_pos[model.body("nail_board").id].copy(), target_pos=np.zeros(3))
    return {"actions": np.array(actions), "observations": np.zeros((steps, 39)), "rewards": np.zeros(steps), "init_state_dict": state}
