"""Types that cross stage boundaries. Frozen dataclasses that validate themselves."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import numpy as np

    from task_compiler.cache import StageKey

from task_compiler.errors import TaskCompilerError

#: PLA, the density TCDM used for every object [kg/m^3].
PLA_DENSITY = 1250.0


@dataclass(frozen=True)
class ControlSettings:
    """Simulation timing of a task.

    timestep: physics timestep [s].
    substeps: physics steps per control step.
    """

    timestep: float = 0.004
    substeps: int = 10

    def __post_init__(self) -> None:
        if not (math.isfinite(self.timestep) and 0 < self.timestep <= 0.05):
            raise TaskCompilerError(f"timestep {self.timestep} s outside (0, 0.05]", fix="use e.g. 0.004")
        if int(self.substeps) != self.substeps or self.substeps < 1:
            raise TaskCompilerError(f"substeps {self.substeps} is not a positive integer", fix="use e.g. 10")

    @property
    def control_dt(self) -> float:
        """Duration of one control step [s]."""
        return self.timestep * self.substeps

    def to_dict(self) -> dict[str, Any]:
        return {"timestep": self.timestep, "substeps": int(self.substeps), "control_dt": self.control_dt}


@dataclass(frozen=True)
class RewardParams:
    """PGDM / TCDM reward constants (paper eq. 1 and the released code).

    reward = lambda1 * exp(-alpha * |dx| - beta * rot_err / pi) + lambda2 * lifted,
    lifted when target and object are both higher than start + zeta [m];
    terminate when |dx| >= omega [m]. beta = alpha * 0.1 in TCDM's code.
    """

    lambda1: float = 10.0
    lambda2: float = 2.5
    alpha: float = 50.0
    beta: float = 5.0
    zeta: float = 0.02
    omega: float = 0.25

    def to_dict(self) -> dict[str, float]:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> RewardParams:
        """From a manifest's ``reward`` table (every constant required)."""
        return cls(**{k: float(d[k]) for k in cls.__dataclass_fields__})


OBJECT_SHAPES: dict[str, tuple[str, ...]] = {
    # shape -> required parameters [m]
    "sphere": ("radius",),
    "box": ("size",),
    "cylinder": ("radius", "height"),
    "capsule": ("radius", "length"),
    "torus": ("major_radius", "minor_radius"),
    "pyramid": ("base", "height"),
    "cup": ("radius", "height", "wall"),
    "mesh": ("file",),
    "mjcf": ("xml",),  # a body of an MJCF file (TCDM's objects): its geoms and MuJoCo's mass
    "suite": ("env",),  # the DAPG suite's objects with their own joints (door, hammer + nail board, ball)
}

#: primitive parameters that take several numbers (the others take one)
PRIMITIVE_COUNTS = {("box", "size"): 3, ("pyramid", "base"): 2}
#: optional parameters per shape (besides OBJECT_SHAPES' required ones)
OPTIONAL_PARAMS: dict[str, tuple[str, ...]] = {"mesh": ("scale",), "mjcf": ("body", "decompose"), "suite": ("placement",)}

MASS_FROM = ("mesh", "hulls")


def _numeric(v: Any) -> bool:
    vals = v if isinstance(v, (list, tuple)) else [v]
    return all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in vals)


@dataclass(frozen=True)
class ObjectSpec:
    """What the objects stage builds: a procedural primitive or a mesh file.

    params: shape parameters [m] (see OBJECT_SHAPES); for "mesh", ``file`` (absolute
      path after loading) and optional ``scale``.
    mass: measured mass [kg], or None to use ``density`` [kg/m^3].
    mass_from: "mesh" (exact, watertight mesh) or "hulls" (sum of convex parts, as TCDM).
    threshold: coacd concavity threshold.
    """

    name: str
    shape: str
    params: dict[str, Any]
    mass: float | None = None
    density: float = PLA_DENSITY
    mass_from: str = "mesh"
    threshold: float = 0.05
    max_hulls: int = 32
    friction: tuple[float, float, float] = (1.0, 0.5, 0.01)
    rgba: tuple[float, float, float, float] = (0.85, 0.55, 0.25, 1.0)

    def __post_init__(self) -> None:
        if self.shape not in OBJECT_SHAPES:
            raise TaskCompilerError(f"object shape '{self.shape}' unknown", fix=f"known: {', '.join(OBJECT_SHAPES)}")
        missing = [p for p in OBJECT_SHAPES[self.shape] if p not in self.params]
        if missing:
            raise TaskCompilerError(
                f"object shape '{self.shape}' needs {', '.join(missing)}",
                fix=f"add {missing[0]} = ... to [object]",
            )
        if self.shape not in ("mesh", "mjcf", "suite"):  # a primitive: its sizes are positive numbers [m]
            for key in OBJECT_SHAPES[self.shape]:
                n = PRIMITIVE_COUNTS.get((self.shape, key), 1)
                v = self.params[key]
                vals = [float(x) for x in (v if isinstance(v, (list, tuple)) else [v])] if _numeric(v) else []
                if len(vals) != n or not all(math.isfinite(x) and x > 0 for x in vals):
                    raise TaskCompilerError(
                        f"object '{self.name}': {key} = {v!r} must be {n} positive number{'s' if n > 1 else ''} [m]",
                        fix=f"set {key} = {'[' + ', '.join(['0.05'] * n) + ']' if n > 1 else '0.05'} in [object]",
                    )
        known = set(OBJECT_SHAPES[self.shape]) | set(OPTIONAL_PARAMS.get(self.shape, ()))
        unknown = sorted(set(self.params) - known)
        if unknown:
            raise TaskCompilerError(
                f"object key '{unknown[0]}' is not a parameter of shape '{self.shape}'",
                fix=f"known for {self.shape}: {', '.join(sorted(known))} (and name, mass, density, mass_from, friction, rgba, [object.decomposition])",
            )
        if "scale" in self.params:
            v = self.params["scale"]
            sc = [float(x) for x in (v if isinstance(v, (list, tuple)) else [v])] if _numeric(v) else []
            if len(sc) not in (1, 3) or not all(math.isfinite(x) and x > 0 for x in sc):
                raise TaskCompilerError(f"mesh scale {self.params['scale']!r} must be one or three positive numbers", fix="e.g. scale = 0.001 for a mesh in millimetres")
        if self.mass_from not in MASS_FROM:
            raise TaskCompilerError(f"mass_from '{self.mass_from}' unknown", fix=f"known: {', '.join(MASS_FROM)}")
        if self.mass is not None and not (math.isfinite(self.mass) and self.mass > 0):
            raise TaskCompilerError(f"object mass {self.mass} kg is not positive", fix="give the measured mass in kg")
        if not (math.isfinite(self.density) and self.density > 0):
            raise TaskCompilerError(f"object density {self.density} is not positive", fix="use e.g. 1250 (PLA)")
        if not (0.0 < self.threshold <= 1.0):
            raise TaskCompilerError(f"decomposition threshold {self.threshold} outside (0, 1]", fix="use e.g. 0.05")

    def to_config(self) -> dict[str, Any]:
        """Canonical config for the cache key (the mesh file enters by hash, not path)."""
        d = asdict(self)
        d["params"] = {k: v for k, v in self.params.items() if k != "file"}
        return d


@dataclass(frozen=True)
class ObjectTrajectory:
    """Object pose per control step, in the task frame (table top at z = 0).

    time: (N,) [s]; position: (N, 3) [m]; quaternion: (N, 4) wxyz, unit, sign-continuous.
    """

    time: np.ndarray
    position: np.ndarray
    quaternion: np.ndarray

    def __post_init__(self) -> None:
        import numpy as np

        n = self.time.shape[0]
        if self.time.ndim != 1 or n < 2:
            raise TaskCompilerError(f"trajectory needs >= 2 frames, got shape {self.time.shape}")
        if self.position.shape != (n, 3) or self.quaternion.shape != (n, 4):
            raise TaskCompilerError(f"trajectory shapes disagree: time {self.time.shape}, position {self.position.shape}, quaternion {self.quaternion.shape}")
        for name, arr in (("time", self.time), ("position", self.position), ("quaternion", self.quaternion)):
            if not np.all(np.isfinite(arr)):
                raise TaskCompilerError(f"trajectory {name} has non-finite values")

    def __len__(self) -> int:
        return int(self.time.shape[0])


@dataclass(frozen=True)
class SourceFile:
    """A file a task was compiled from, with its hash and licence."""

    path: str
    sha256: str
    licence: str
    role: str

    def to_dict(self) -> dict[str, str]:
        return asdict(self)


@dataclass(frozen=True)
class Demonstration:
    """What every source yields: an object trajectory plus hand information and provenance.

    pregrasp_joints: labelled pre-grasp as robot joint values by name [rad or m], or None.
    robot: the robot the labels are for.
    """

    task_id: str
    trajectory: ObjectTrajectory
    robot: str
    pregrasp_joints: dict[str, float] | None
    sources: tuple[SourceFile, ...]
    source_kind: str
    notes: tuple[str, ...] = field(default_factory=tuple)
    #: pre-grasp given as fingertip targets instead: MANO finger -> (x, y, z) [m] in the object's
    #: start frame; solved for each robot by IK (mapped fingers only).
    pregrasp_fingertips: dict[str, tuple[float, float, float]] | None = None
    #: the demonstrated hand trajectory: (N, len(hand_joints)) joint values of ``robot``, or None
    hand_qpos: np.ndarray | None = None
    hand_joints: tuple[str, ...] = ()
    #: an articulated object's own joint values along the trajectory (N, len(object_joints))
    object_joint_qpos: np.ndarray | None = None
    object_joints: tuple[str, ...] = ()
    #: model edits that place the scene's objects (body name -> position [m]), e.g. DAPG's door
    scene_placement: dict[str, list[float]] | None = None
    #: the demonstrating human hand: (N, 21, 3) MANO-order keypoints in the task frame (frame 0 is
    #: the pre-grasp), and (N, 5, 3) fingertip contact targets by MANO finger (thumb..pinky)
    human_keypoints: np.ndarray | None = None
    contact_targets: np.ndarray | None = None

    def hand_qpos_in(self, joints) -> np.ndarray:
        """The demonstrated hand trajectory with its columns in ``joints`` order (N, len(joints))."""
        import numpy as np

        cols = [self.hand_joints.index(n) for n in joints]
        return np.asarray(self.hand_qpos)[:, cols]


_TASK_ID_CHARS = set("abcdefghijklmnopqrstuvwxyz0123456789-")


@dataclass(frozen=True, order=True)
class TaskId:
    """A task id such as ``crackerbox-lift`` or ``flute-pass1``: lowercase words joined by '-'.

    ``TaskId.parse`` also accepts TCDM's file spelling (``flute_pass1``).
    """

    value: str

    def __post_init__(self) -> None:
        v = self.value
        if not v or set(v) - _TASK_ID_CHARS or v.startswith("-") or v.endswith("-") or "--" in v:
            raise TaskCompilerError(f"task id '{v}' is not lowercase words joined by '-'", fix="e.g. crackerbox-lift")

    @classmethod
    def parse(cls, text: str) -> TaskId:
        return cls(text.strip().lower().replace("_", "-"))

    def __str__(self) -> str:
        return self.value


#: How far the object's lowest point may be from the table top at t = 0 [m], per source kind:
#: authored keyframes must rest (2 mm); recorded tracks carry mocap noise (TCDM's frame 0 is up to
#: ~3 mm off). The source stage checks it, the bundle records it, the gate checks it again.
RESTING_TOLERANCE = {"animator": 0.002, "tcdm": 0.005, "grab": 0.005}

#: The hand-object clearance a solved pre-grasp keeps [m] (IK, GrabNet back-off, the CLI's default)
PREGRASP_CLEARANCE = 0.005


@dataclass(frozen=True)
class GrabNetConfig:
    """GrabNet predictions that give a task its pre-grasp (Learned), with the files' hashes."""

    grasps: str
    grasps_sha256: str
    mano: str
    mano_sha256: str
    index: int | None = None


@dataclass(frozen=True)
class TaskSpec:
    """What to compile: a task file read by taskspec.py, or a task a source builds from its data (ADROIT, GRAB, a TCDM file)."""

    path: Path
    sha256: str
    task_id: TaskId
    description: str
    robot: str
    licence: str
    source: str
    control: ControlSettings
    reward: RewardParams
    object: ObjectSpec
    #: the source's own settings, typed by the source (``sources/<kind>.py``: ``SOURCE.config``)
    config: Any
    #: the pre-grasp label as the task gives it: joint values (``joints``), fingertip targets
    #: (``fingertips``), a human hand's keypoints (``keypoints``), or where joints come from
    #: ("from s_0", "tele-op"); None without one
    pregrasp: dict[str, Any] | None = None
    #: GrabNet predictions replacing the pre-grasp (``--grasp``)
    grabnet: GrabNetConfig | None = None
    #: the arm class the wrist stands for: its servos' force and torque limits in the compiler
    #: profile (``robots/wrist.WRIST_ARMS``; "none", the default ``robots/wrist.DEFAULT_WRIST_ARM``: unlimited, as TCDM's)
    wrist_arm: str = "none"
    #: the wrist servos' stiffness: the model's ("model") or that arm's flange's ("arm",
    #: ``robots/wrist.WRIST_SERVOS``; needs a wrist_arm)
    wrist_servo: str = "model"
    #: the reference retimed within that arm's speed, from rest (``bundle/retime.py``; compiler profile)
    retime: bool = False
    #: the least hand-object distance a solved pre-grasp keeps [m] (``[pregrasp] clearance``,
    #: ``compile --pregrasp-clearance``; every pre-grasp the retarget stage solves)
    pregrasp_clearance: float = PREGRASP_CLEARANCE


@dataclass
class StageContext:
    """What every stage reads, one object through the compile: the task, the robot it compiles
    onto, and the earlier stages' keys and cached output folders (``keys[name]``,
    ``dirs[name]``), filled in stage order by ``pipeline.compile_task``. Each stage module
    exposes ``key(ctx)``, ``run(ctx, out)`` and ``load(folder)`` over it."""

    spec: TaskSpec
    robot: Any = None  # robots.RobotSpec (None for the stages that come before the robot)
    keys: dict[str, StageKey] = field(default_factory=dict)
    dirs: dict[str, Path] = field(default_factory=dict)
    hits: dict[str, bool] = field(default_factory=dict)  # each stage: its output came from the cache
