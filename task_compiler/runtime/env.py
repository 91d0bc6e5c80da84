"""TaskEnv: a Gymnasium env that reads a bundle (and only a bundle), faithful to TCDM's object-mimic task.

Observation (float32, layout in ``TaskEnv.obs_layout``; nq robot joints, K keypoints):

| slice | size | content |
|---|---|---|
| robot_qpos | nq | robot joint positions [rad, m] (manifest robot.joints order) |
| robot_qvel | nq | robot joint velocities |
| keypoints | 3K | keypoint positions [m], world frame (manifest robot.keypoints) |
| object_pos | 3 | object centre of mass [m] (``xipos``: what the reward tracks, as TCDM) |
| object_quat | 4 | object orientation, wxyz |
| object_vel | 6 | object body velocity: linear (world frame), angular (body frame), as a free joint's qvel |
| goal | 21 | reference object quat (4) + centre of mass (3) at steps t+1, t+5, t+10 (clipped), as TCDM |
| time | 8 | sin and cos of [1, 4, 6, 8] * t, t = step / N, as TCDM |

With ``obs_layout="tcdm"`` (bundles of the TCDM profile) the observation is TCDM's ``state``,
element for element: qpos (robot and object), the keypoint geoms' positions and their bodies'
quaternions, the object's centre of mass and quaternion, qvel, the keypoints' and the object's
(linear, angular) velocities, the goals, the time phases.

Action: (nu,) float32 in [-1, 1] -> ctrl = mid + a * half_range of each actuator's ctrlrange
(joint-position targets); where the manifest's ``robot.wrist_limits`` gives speeds (v8, the
compiler profile), the wrist's targets move at most that far from the last step's
(``kernels.rate_limit``). One env step = ``substeps`` physics steps of ``timestep``.

The object error (reward, lift bonus, termination, success) is measured at the object's centre of
mass against the reference's (``object_com``, or ``object_pos`` + R(q) com for v1/v2 bundles). An
episode lasts the bundle's episode length minus one steps; at its end the episode is truncated, or
terminated where the bundle says so (TCDM's profile: TCDM ends the episode with discount 0).

A new MuJoCo warning during a step (bad qacc / qvel / qpos, buffer overflows: MuJoCo then resets
the state on its own) ends the episode: ``terminated=True``, ``info["physics_error"]`` names it,
reward 0, and the observation returned is the last one before the step (never the reset state).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np

from task_compiler.bundle.index import SceneIndex
from task_compiler.bundle.reader import Bundle, read_bundle
from task_compiler.bundle.schema import episode as episode_of
from task_compiler.bundle.schema import fidelity as fidelity_of
from task_compiler.bundle.schema import object_kind
from task_compiler.bundle.validate import PHYSICS_WARNINGS
from task_compiler.constants import BASELINES, PREGRASP_MODES  # noqa: F401 - named once there, read (and re-exported) here
from task_compiler.errors import BundleError, EnvStateError, TaskCompilerError
from task_compiler.mjutil import apply_couplings, joint_couplings, qpos_adr
from task_compiler.quat import rotation as quat_rotation
from task_compiler.runtime.kernels import GOAL_OFFSETS, TIME_FREQS, control_step, goal_time_table, point_velocity, rate_limit, targets_at_joints, wrist_actuators, wrist_ramp, wrist_rate_groups  # noqa: F401 - the env's API
from task_compiler.runtime.randomize import Randomization, load_models, task_draws
from task_compiler.runtime.reward import ErrorTracker, RewardConstants, mimic_reward

OBS_LAYOUTS = ("compiler", "tcdm")


@dataclass(frozen=True)
class BaselineParams:
    """Paper baselines (PGDM sec. V). DeepMimic: + lambda3 exp(-eta e_h), e_h = mean |q - q_ref| over
    robot joints, terminate when e_h > h_term. GRAFF*: + lambda_c exp(-eta e_c), e_c = mean fingertip
    distance to its contact target [m]. Curriculum: lambda1 ramped 0 -> lambda1 over ramp_steps env steps."""

    lambda3: float = 1.0
    eta: float = 15.0
    h_term: float = 0.1
    lambda_c: float = 1.0
    ramp_steps: int = 4_000_000


class TaskEnv(gym.Env):
    """Follow the bundle's object trajectory from its pre-grasp. See the module docstring for spaces."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 25}

    def __init__(
        self,
        bundle: str | Path | Bundle,
        pregrasp: str = "initialized",
        baseline: str = "pgdm",
        randomization: Randomization | None = None,
        n_envs: int = 1,
        baseline_params: BaselineParams = BaselineParams(),
        render_mode: str | None = None,
        camera: str = "front",
        width: int = 480,
        height: int = 360,
        obs_layout: str | None = None,
        task_randomization: bool = True,
    ):
        self.bundle = bundle if isinstance(bundle, Bundle) else read_bundle(bundle)
        m = self.bundle.manifest
        where = self.bundle.path
        if pregrasp not in PREGRASP_MODES:
            raise TaskCompilerError(f"pregrasp mode '{pregrasp}' unknown", fix=f"known: {', '.join(PREGRASP_MODES)}")
        if baseline not in BASELINES:
            raise TaskCompilerError(f"baseline '{baseline}' unknown", fix=f"known: {', '.join(BASELINES)}")
        arrays = self.bundle.arrays
        self.fidelity = fidelity_of(m)
        self.obs_kind = obs_layout or ("tcdm" if self.fidelity == "tcdm" else "compiler")
        if self.obs_kind not in OBS_LAYOUTS:
            raise TaskCompilerError(f"obs_layout '{obs_layout}' unknown", fix=f"known: {', '.join(OBS_LAYOUTS)}")
        if self.obs_kind == "tcdm" and "tcdm_bodies" not in m["robot"]:
            raise BundleError(
                "obs_layout 'tcdm' needs TCDM's keypoint bodies, which this bundle's robot model lacks",
                where=where,
                fix="compile the TCDM task file in the TCDM profile (--fidelity tcdm), or use obs_layout='compiler'",
            )
        planned = "planned_qpos" in arrays
        need = {"motion_planned": () if planned else ("approach_start_qpos", "approach_actions")}.get(pregrasp, ())
        need += {"deepmimic": ("hand_qpos",), "graff": ("contact_targets",)}.get(baseline, ())
        for name in need:
            if name not in arrays:
                use = "pregrasp='initialized'" if name.startswith("approach") else "another baseline"
                raise BundleError(f"bundle lacks array '{name}' needed by {pregrasp if name.startswith('approach') else baseline}", where=where, fix=f"compile a bundle that has it, or use {use}")
        if render_mode not in (None, "rgb_array"):
            raise TaskCompilerError(f"render_mode '{render_mode}' unknown", fix="use 'rgb_array' or None")
        self.pregrasp_mode, self.baseline, self.bp = pregrasp, baseline, baseline_params
        self.render_mode, self.camera, self.width, self.height = render_mode, camera, width, height
        self.randomization, self.n_envs = randomization, max(1, int(n_envs))
        self.constants = RewardConstants.from_dict(m["reward"])
        self.substeps = int(m["control"]["substeps"])
        self.ref_pos = np.asarray(arrays["object_pos"], dtype=float)
        self.ref_quat = np.asarray(arrays["object_quat"], dtype=float)
        ep = episode_of(m, len(self.ref_pos))
        self.length, self.end_terminates = min(ep["length"], len(self.ref_pos)), ep["end"] == "terminate"
        if self.length < 2:
            raise BundleError(f"reference has {self.length} frame(s)", where=where, fix="recompile with a longer trajectory")
        gc = m["control"].get("gravity_compensation")
        #: TCDM's gravity compensation: qfrc_applied[:dofs] = qfrc_bias[:dofs] once per control step
        self._bias_dofs = int(gc["dofs"]) if isinstance(gc, dict) and gc.get("kind") == "qfrc_bias" else 0
        self._dmc_stepping = m["control"].get("stepping") == "dm_control"
        self.pre_qpos = np.asarray(arrays["pregrasp_qpos"], dtype=float)

        self.object_kind = object_kind(m)
        if self.object_kind == "articulated" and randomization is not None and randomization.width_scale is not None:
            raise TaskCompilerError("width randomisation needs a free object; this bundle's object is articulated", where=where, fix="drop width_scale (mass and friction work)")
        self._models, self._scales = load_models(self.bundle, randomization)
        self.model = self._models[0]
        #: the task's own per-reset draws (TCDM's dmanus_sim2real), from the manifest's episode
        self.task_rand = task_draws(self.model, m, where) if task_randomization else None
        self._task_rs: np.random.RandomState | None = None
        self._couplings = joint_couplings(self.model)  # URDF mimic joints (equalities), set with their source
        self.data = mujoco.MjData(self.model)
        model = self.model
        rc = m["robot"]
        self.index = idx = SceneIndex.of(model, m)
        self.robot_qpos_idx, self.robot_qvel_idx = idx.robot_qpos, idx.robot_dof
        if self.object_kind == "articulated":
            self.obj_joint_adr = qpos_adr(model, m["object"]["joints"])
            self.obj_joint_start = np.asarray(arrays["object_joint_qpos"][0], dtype=float)
            self.obj_qpos_idx = self.obj_qvel_idx = None
        else:
            obj_joint = model.joint(m["object"]["joint"])
            self.obj_qpos_idx = np.arange(obj_joint.qposadr[0], obj_joint.qposadr[0] + 7)
            self.obj_qvel_idx = np.arange(obj_joint.dofadr[0], obj_joint.dofadr[0] + 6)
        self.obj_body = idx.object_body
        if "object_com" in arrays:
            self.ref_com = np.asarray(arrays["object_com"], dtype=float)
        else:  # v1/v2 bundles: the body origin's track moved to the centre of mass
            q = self.ref_quat / np.linalg.norm(self.ref_quat, axis=1, keepdims=True)
            self.ref_com = self.ref_pos + quat_rotation(q).apply(model.body_ipos[self.obj_body])
        #: the body whose mass and friction are randomised (an articulated object's moving part)
        self.mass_body = idx.mass_body
        self.obj_geoms = np.array([g for g in range(model.ngeom) if model.geom_bodyid[g] == self.mass_body and model.geom_contype[g]], dtype=int)
        self._vel6 = np.zeros(6)
        kps = rc.get("keypoints") or [[f"{k}_tip", "site", v[0]] for k, v in rc["fingertips"].items()]
        self.keypoint_names = [k[0] for k in kps]
        self._kp_body = np.array([model.body(k[2]).id for k in kps if k[1] == "body"], dtype=int)
        self._kp_site = np.array([model.site(k[2]).id for k in kps if k[1] == "site"], dtype=int)
        self._kp_body_slot = np.array([i for i, k in enumerate(kps) if k[1] == "body"], dtype=int)
        self._kp_site_slot = np.array([i for i, k in enumerate(kps) if k[1] == "site"], dtype=int)
        self.tip_sites = np.array([model.site(v[0]).id for v in rc["fingertips"].values()])
        lo, hi = model.actuator_ctrlrange[:, 0].copy(), model.actuator_ctrlrange[:, 1].copy()
        self.ctrl_mid, self.ctrl_half = (hi + lo) / 2.0, (hi - lo) / 2.0
        self._act_joint_qpos = np.array([model.jnt_qposadr[j] for j in model.actuator_trnid[:, 0]])
        #: the wrist targets' rate limit (the arm the wrist stands for; [] for none)
        self.wrist_rate = wrist_rate_groups(model, m, model.opt.timestep * self.substeps)
        self._wrist_base = (self.wrist_rate, [mm.actuator_forcerange.copy() for mm in self._models])  # scale_wrist_limits' 1x
        #: (the wrist actuators whose set-points ramp over each control step, their lead [s]); None: held
        self.wrist_ramp = wrist_ramp(model, m)
        self._wrist_acts = np.array(wrist_actuators(model, m), dtype=int)

        nq, k = len(self.robot_qpos_idx), len(kps)
        sizes = [("robot_qpos", nq), ("robot_qvel", nq), ("keypoints", 3 * k), ("object_pos", 3), ("object_quat", 4), ("object_vel", 6), ("goal", 7 * len(GOAL_OFFSETS)), ("time", 8)]
        if self.obs_kind == "tcdm":  # TCDM's state: position, velocity, goal, time
            tb = m["robot"]["tcdm_bodies"]
            self._tcdm_geoms = np.array([model.geom(b).id for b in tb], dtype=int)
            self._tcdm_bodies = np.array([model.body(b).id for b in tb], dtype=int)
            self._vel_bodies = np.concatenate([model.geom_bodyid[self._tcdm_geoms], [self.obj_body]]).astype(int)
            self._vel_roots = model.body_rootid[self._vel_bodies]
            nb = len(tb) + 1
            sizes = [("qpos", model.nq), ("body_pos", 3 * nb), ("body_quat", 4 * nb), ("qvel", model.nv), ("body_vel", 6 * nb), ("goal", 7 * len(GOAL_OFFSETS)), ("time", 8)]
        self.obs_layout: dict[str, slice] = {}
        at = 0
        for name, n in sizes:
            self.obs_layout[name] = slice(at, at + n)
            at += n
        self.observation_space = self._observation_space(at)
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(model.nu,), dtype=np.float32)
        self._obs = np.zeros(at, dtype=np.float64)
        L = self.obs_layout
        self._goal_time = goal_time_table(self.ref_quat, self.ref_com, self.length)
        self._goal_time_slice = slice(L["goal"].start, L["time"].stop)
        if self.obs_kind == "tcdm":  # views into the observation buffer, filled in place each step
            self._bp = self._obs[L["body_pos"]].reshape(-1, 3)
            self._bq = self._obs[L["body_quat"]].reshape(-1, 4)
            self._bv = self._obs[L["body_vel"]].reshape(-1, 6)
            self._f32_end = L["time"].start
        self._act = np.zeros(model.nu, dtype=np.float64)
        self._renderer = None
        self._start_data: mujoco.MjData | None = None
        self._total_steps = 0
        self.t = 0
        self.physics_errors = 0  # episodes ended by a MuJoCo warning since construction
        self._last_obs = np.zeros(at, dtype=self.observation_space.dtype)

    # ------------------------------------------------------------------ helpers

    def _observation_space(self, size: int) -> gym.spaces.Box:
        """Finite bounds: joint ranges (+0.5 margin), positions within 10 m, unit quaternions,
        velocities within 1000 (rad or m)/s, phases in [-1, 1]."""
        lo, hi = np.full(size, -10.0), np.full(size, 10.0)
        L = self.obs_layout
        if self.obs_kind == "tcdm":  # TCDM's state is unbounded in its own spec: generous finite bounds
            lo[L["qpos"]], hi[L["qpos"]] = -100.0, 100.0
            for name in ("qvel", "body_vel"):
                lo[L[name]], hi[L[name]] = -1e4, 1e4
            lo[L["time"]], hi[L["time"]] = -1.0, 1.0
            return gym.spaces.Box(lo, hi, dtype=np.float64)  # TCDM's state is float64
        rng = self.model.jnt_range[[self.model.dof_jntid[i] for i in self.robot_qvel_idx]]
        lo[L["robot_qpos"]], hi[L["robot_qpos"]] = rng[:, 0] - 0.5, rng[:, 1] + 0.5
        for name in ("robot_qvel", "object_vel"):
            lo[L[name]], hi[L[name]] = -1e3, 1e3
        for name in ("object_quat", "time"):
            lo[L[name]], hi[L[name]] = -1.0, 1.0
        g = L["goal"].start
        for _ in GOAL_OFFSETS:
            lo[g : g + 4], hi[g : g + 4] = -1.0, 1.0
            g += 7
        return gym.spaces.Box(lo.astype(np.float32), hi.astype(np.float32), dtype=np.float32)

    def normalize(self, ctrl: np.ndarray) -> np.ndarray:
        """Actuator targets -> actions in [-1, 1]."""
        return np.clip((np.asarray(ctrl) - self.ctrl_mid) / self.ctrl_half, -1.0, 1.0)

    def zero_action(self) -> np.ndarray:
        """The action that holds the current joint positions (TCDM's ``zero_ac``)."""
        return self.normalize(self.data.qpos[self._act_joint_qpos]).astype(np.float32)

    def _randomize(self) -> None:
        rnd = self.randomization
        if rnd is None:
            return
        i = int(self.np_random.integers(len(self._models))) if len(self._models) > 1 else 0
        if self._models[i] is not self.model:
            self.model = self._models[i]
            self.data = mujoco.MjData(self.model)
            self._renderer = None
        base = self._models[i]
        if not hasattr(self, "_base_mass"):
            self._base_mass = [mm.body_mass[self.mass_body].copy() for mm in self._models]
            self._base_inertia = [mm.body_inertia[self.mass_body].copy() for mm in self._models]
            self._base_friction = [mm.geom_friction[self.obj_geoms].copy() for mm in self._models]
        f = 1.0 if rnd.mass_scale is None else float(self.np_random.uniform(*rnd.mass_scale))
        base.body_mass[self.mass_body] = self._base_mass[i] * f
        base.body_inertia[self.mass_body] = self._base_inertia[i] * f
        fr = self._base_friction[i].copy()
        if rnd.friction is not None:
            fr[:, 0] = self.np_random.uniform(*rnd.friction)
        base.geom_friction[self.obj_geoms] = fr
        self.sample = {"width_scale": self._scales[i], "mass_scale": f, "friction": float(fr[0, 0])}

    def _goals_and_time(self, o: np.ndarray) -> None:
        o[self._goal_time_slice] = self._goal_time[min(self.t, self.length - 1)]

    def _observation(self) -> np.ndarray:
        if self.obs_kind == "tcdm":
            return self._tcdm_observation()
        d, o, L = self.data, self._obs, self.obs_layout
        o[L["robot_qpos"]] = d.qpos[self.robot_qpos_idx]
        o[L["robot_qvel"]] = d.qvel[self.robot_qvel_idx]
        kp = o[L["keypoints"]].reshape(-1, 3)
        kp[self._kp_body_slot] = d.xpos[self._kp_body]
        kp[self._kp_site_slot] = d.site_xpos[self._kp_site]
        o[L["object_pos"]] = d.xipos[self.obj_body]
        o[L["object_quat"]] = d.xquat[self.obj_body]
        if self.obj_qvel_idx is not None:
            o[L["object_vel"]] = d.qvel[self.obj_qvel_idx]
        else:  # the same convention from the body's velocity: local (angular, linear) -> linear in world
            mujoco.mj_objectVelocity(self.model, d, mujoco.mjtObj.mjOBJ_BODY, self.obj_body, self._vel6, 1)
            v = o[L["object_vel"]]
            v[:3] = d.xmat[self.obj_body].reshape(3, 3) @ self._vel6[3:]
            v[3:] = self._vel6[:3]
        self._goals_and_time(o)
        return o.astype(np.float32)

    def _tcdm_observation(self) -> np.ndarray:
        """TCDM's ``state`` (control.py SingleObjectTask / ReferenceMotionTask, suite ObjMimicTask):
        qpos, keypoint positions (geoms, then the object's COM), their orientations (bodies, then
        the object), qvel, their velocities (``point_velocity``), goals, time phases."""
        d, o, L = self.data, self._obs, self.obs_layout
        o[L["qpos"]] = d.qpos
        bp = self._bp
        np.take(d.geom_xpos, self._tcdm_geoms, axis=0, out=bp[:-1])
        bp[-1] = d.xipos[self.obj_body]
        np.take(d.xquat, self._tcdm_bodies, axis=0, out=self._bq[:-1])
        self._bq[-1] = d.xquat[self.obj_body]
        o[L["qvel"]] = d.qvel
        point_velocity(d.cvel[self._vel_bodies], bp - d.subtree_com[self._vel_roots], self._bv)
        self._goals_and_time(o)
        # TCDM's state is float64: position, velocity and goals rounded through float32, then the
        # time phases (float64) appended
        out = o.astype(np.float32).astype(np.float64)
        k = self._f32_end
        out[k:] = o[k:]
        return out

    def _set_state(self, qpos_robot: np.ndarray) -> None:
        d = self.data
        mujoco.mj_resetData(self.model, d)
        d.qpos[self.robot_qpos_idx] = qpos_robot
        if self._couplings:
            apply_couplings(self.model, self._couplings, d.qpos)  # mimic joints follow their source
        if self.obj_qpos_idx is not None:
            d.qpos[self.obj_qpos_idx] = np.concatenate([self.ref_pos[0], self.ref_quat[0]])
        else:
            d.qpos[self.obj_joint_adr] = self.obj_joint_start
        d.ctrl[:] = np.clip(d.qpos[self._act_joint_qpos], self.model.actuator_ctrlrange[:, 0], self.model.actuator_ctrlrange[:, 1])
        mujoco.mj_forward(self.model, d)

    def _set_full_state(self, qpos: np.ndarray, qvel: np.ndarray) -> None:
        """The whole scene's state as stored (TCDM's s_0): TCDM's reset_context (reset, set, forward)."""
        d = self.data
        mujoco.mj_resetData(self.model, d)
        d.qpos[:] = qpos
        d.qvel[:] = qvel
        mujoco.mj_forward(self.model, d)

    # ------------------------------------------------------------------ gym API

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self._randomize()
        if self.task_rand is not None:
            if seed is not None or self._task_rs is None:  # TCDM's task RandomState: a seed starts it anew
                self._task_rs = np.random.RandomState(seed if seed is not None else int(self.np_random.integers(2**31)))
            self.task_sample = self.task_rand.draw(self.model, self._task_rs)
        if self._start_data is not None and self._fixed_model:
            # the start state computed at the first reset, copied whole (the physics is deterministic,
            # so this is what resetting, setting and forwarding again gives, bit for bit)
            mujoco.mj_copyData(self.data, self.model, self._start_data)
        else:
            self._start_state()
        self._step_before = np.zeros(self.model.nu)  # the targets' last step (the acceleration limit's), from rest
        self.t = 0
        self.start_z = float(self.data.xipos[self.obj_body][2])
        if getattr(self, "tracker", None) is None:
            self.tracker = ErrorTracker(self.ref_com[1:])
        else:
            self.tracker.reset()
        self._warn0 = self.data.warning.number.copy()
        info = {"time_frac": 0.0}
        if self.randomization is not None:
            info["randomization"] = dict(self.sample)
        if self.task_rand is not None:
            info["task_randomization"] = dict(self.task_sample)
        obs = self._observation()
        self._last_obs = obs
        self._live = True
        return obs, info

    @property
    def _fixed_model(self) -> bool:
        """No reset changes the model (no randomisation, no task draw): the first reset's start
        state is kept and copied at every later one."""
        return self.randomization is None and self.task_rand is None

    def _start_state(self) -> None:
        """The episode's start state from the bundle (``pregrasp_mode``); kept for the next reset
        where no randomisation changes the model."""
        arrays = self.bundle.arrays
        if self.pregrasp_mode == "motion_planned" and "planned_qpos" in arrays:
            self._set_full_state(arrays["planned_qpos"], arrays["planned_qvel"])
        elif self.pregrasp_mode == "motion_planned":
            self._set_state(np.asarray(arrays["approach_start_qpos"], dtype=float))
            for a in np.asarray(arrays["approach_actions"], dtype=float):
                self.data.ctrl[:] = a
                mujoco.mj_step(self.model, self.data, nstep=self.substeps)
            mujoco.mj_forward(self.model, self.data)
        elif "start_qpos" in arrays:
            self._set_full_state(arrays["start_qpos"], arrays["start_qvel"])
        else:
            self._set_state(self.pre_qpos)
        if self._wrist_targets_matter:  # the first step's rate limit and ramp start where the wrist is (a stored state holds ctrl 0)
            targets_at_joints(self.model, self.data, self._wrist_acts)
        if self._fixed_model:
            self._start_data = mujoco.MjData(self.model)
            mujoco.mj_copyData(self._start_data, self.model, self.data)

    def _lambda1(self) -> float:
        if self.baseline != "curriculum":
            return self.constants.lambda1
        frac = min(1.0, self._total_steps * self.n_envs / float(self.bp.ramp_steps))
        return self.constants.lambda1 * frac

    def _physics(self, prev: np.ndarray | None = None) -> None:
        """One control step of physics (``control_step``) with the bundle's settings, toward the
        targets in ``data.ctrl``; ``prev``: the step before's targets, from which the wrist's ramp
        where the bundle asks for one (``wrist_ramp``; None: held from the start of the step)."""
        ramp = (self.wrist_ramp[0], prev[self.wrist_ramp[0]], self.wrist_ramp[1]) if self.wrist_ramp is not None and prev is not None else None
        control_step(self.model, self.data, self.substeps, self._bias_dofs, self._dmc_stepping, ramp)

    @property
    def _wrist_targets_matter(self) -> bool:
        """The wrist's targets of the step before shape the next step (a rate limit or a ramp)."""
        return bool(self.wrist_rate) or self.wrist_ramp is not None

    def new_physics_warnings(self) -> list[str]:
        """Names of the MuJoCo warnings raised since the last check (and remembers the counts)."""
        now = self.data.warning.number
        if np.array_equal(now, self._warn0):
            return []
        new = [name for name, i in PHYSICS_WARNINGS.items() if now[i] > self._warn0[i]]
        self._warn0 = now.copy()
        return new

    def scale_wrist_limits(self, k: float, models: list | None = None) -> None:
        """The wrist's limits (the arm's force and torque at its servos and its targets' rate
        limit, ``robot.wrist_limits``) times ``k`` (1: the bundle's), for a curriculum from looser
        limits to the arm's (``train --wrist-curriculum``); ``models``: more model copies to set
        (the batched env's). A bundle without limits is left unlimited."""
        if not self.bundle.manifest["robot"].get("wrist_limits"):
            return
        if not (k >= 1.0 and np.isfinite(k)):
            raise EnvStateError(f"wrist limit scale {k}: it must be a finite number of at least 1", fix="pass a scale >= 1 (1: the arm's own limits)")
        groups, ranges = self._wrist_base
        self.wrist_rate = groups.scaled(k)
        acts = wrist_actuators(self.model, self.bundle.manifest)
        for mm, base in zip(self._models, ranges, strict=True):
            mm.actuator_forcerange[acts] = base[acts] * k
        for mm in models or ():
            mm.actuator_forcerange[acts] = ranges[0][acts] * k

    def step(self, action):
        if not getattr(self, "_live", False):
            if getattr(self, "tracker", None) is None:
                raise EnvStateError("step() before reset()", fix="call env.reset() first (the Gymnasium API)")
            raise EnvStateError(f"step() after the episode ended (step {self.t} of {self.length - 1})", fix="call env.reset() to start the next episode")
        a = np.asarray(action, dtype=np.float64)
        if a.shape != self._act.shape:
            raise EnvStateError(f"action of shape {a.shape}; this env takes ({len(self._act)},)", fix="pass one value per actuator (env.action_space)")
        if not np.isfinite(a).all():
            i = int(np.flatnonzero(~np.isfinite(a))[0])
            raise EnvStateError(f"action[{i}] is {a[i]}: not a finite number", fix="the policy produced NaN or Inf (check its weights and inputs); MuJoCo would zero every control")
        np.clip(a, -1.0, 1.0, out=self._act)
        prev = self.data.ctrl.copy() if self._wrist_targets_matter else None
        np.multiply(self._act, self.ctrl_half, out=self.data.ctrl)
        self.data.ctrl += self.ctrl_mid
        if self.wrist_rate:  # the wrist's targets move and speed up no faster than its arm
            rate_limit(self.data.ctrl, prev, self.wrist_rate, self._step_before)
            np.subtract(self.data.ctrl, prev, out=self._step_before)
        self._physics(prev)
        self.t += 1
        self._total_steps += 1
        bad = self.new_physics_warnings()
        if bad:  # MuJoCo reset the state on its own: end here, never show that state
            self.physics_errors += 1
            self._live = False
            info = {"time_frac": self.t / self.length, "physics_error": ", ".join(bad), "obj_err": self.tracker.error, "obj_success": self.tracker.success}
            return self._last_obs, 0.0, True, False, info
        reward, terminated, info = self.evaluate_state()
        end = self.t >= self.length - 1
        if end and self.end_terminates:
            terminated = True
        truncated = (not terminated) and end
        self._live = not (terminated or truncated)
        obs = self._observation()
        self._last_obs = obs
        return obs, reward, terminated, bool(truncated), info

    def evaluate_state(self) -> tuple[float, bool, dict[str, Any]]:
        """Reward, termination and info of the current physics state against reference frame ``t``
        (called by ``step`` after the physics; tests call it on constructed states)."""
        d = self.data
        pos, quat = d.xipos[self.obj_body], d.xquat[self.obj_body]
        reward, dx, rot, lifted, terminated = mimic_reward(pos, quat, self.ref_com[self.t], self.ref_quat[self.t], self.start_z, self.constants, self._lambda1())
        self.tracker.append(pos)
        err, succ = self.tracker.stats()
        info = {"time_frac": self.t / self.length, "obj_err": err, "obj_success": succ, "step_obj_err": dx, "step_rot_err": rot, "lifted": lifted}
        if self.baseline == "deepmimic":
            err = float(np.mean(np.abs(d.qpos[self.robot_qpos_idx] - self.bundle.arrays["hand_qpos"][self.t])))
            reward += self.bp.lambda3 * math.exp(-self.bp.eta * err)
            info["hand_err"] = err
            terminated = terminated or err > self.bp.h_term
        elif self.baseline == "graff":
            tgt = self.bundle.arrays["contact_targets"][self.t]
            err = float(np.mean(np.linalg.norm(d.site_xpos[self.tip_sites] - tgt, axis=1)))
            reward += self.bp.lambda_c * math.exp(-self.bp.eta * err)
            info["contact_err"] = err
        return float(reward), bool(terminated), info

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        if self._renderer is None:
            self._renderer = mujoco.Renderer(self.model, height=self.height, width=self.width)
        self._renderer.update_scene(self.data, camera=self.camera)
        return self._renderer.render()

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
