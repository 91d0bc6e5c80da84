"""Names the command line, the stages, the runtime and the tests share: each is written here once
(no imports: safe to read first)."""

from __future__ import annotations

# -- environment variables (the order each is read in: a flag, then the variable, then a default;
#    docs/cli.md lists them) --
ENV_RAW_DATA = "TASK_COMPILER_RAW_DATA"  # the embedded tasks and the shipped TCDM data
ENV_CACHE = "TASK_COMPILER_CACHE"  # the pipeline's stage cache
ENV_OUTPUT = "TASK_COMPILER_OUTPUT"  # where bundles go
ENV_REFERENCE = "TASK_COMPILER_REFERENCE"  # reference data for the tests and benches
ENV_PROGRESS = "TASK_COMPILER_PROGRESS"  # "1" forces progress bars on, "0" off
ENV_TCDM_ROOT = "TCDM_ROOT"  # a TCDM clone (its data; the benches also run its code)
ENV_ADROIT_DATA = "ADROIT_DATA"  # DAPG / D4RL / Minari demonstrations
ENV_GRAB_ROOT = "GRAB_ROOT"  # the user's GRAB copy
ENV_MANO_DIR = "MANO_DIR"  # the user's MANO models
ENV_HANDS_ROOT = "HANDS_ROOT"  # the URDF hands (dex-urdf's robots/hands layout)
ENV_MUJOCO_GL = "MUJOCO_GL"  # MuJoCo's offscreen OpenGL backend

#: The offscreen OpenGL backends MuJoCo accepts in MUJOCO_GL (egl for a headless machine).
GL_BACKENDS = ("egl", "osmesa", "glfw")

# -- choices --
#: An episode's start: the labelled pre-grasp, or the state the approach plan reached (PGDM).
PREGRASP_MODES = ("initialized", "motion_planned")
#: ``--pregrasp`` on the command line: ``auto`` picks motion_planned where a bundle has an approach.
PREGRASP_CHOICES = ("auto", *PREGRASP_MODES)
#: The reward and episode baselines of PGDM's Table 2.
BASELINES = ("pgdm", "deepmimic", "graff", "curriculum")
#: A TCDM task's profile: the compiler's models and repaired pre-grasp, or TCDM's own env.
FIDELITIES = ("compiler", "tcdm")
#: A TCDM-profile bundle's motion_planned start velocity: the file's (TCDM's env, parity), or at
#: rest. Every released file stores its planned joint positions in the velocity field too, so
#: TCDM's env starts each episode with qvel = qpos (bench/bench_tcdm_starts.py measures it).
TCDM_START_VELOCITIES = ("as-stored", "rest")
#: Where compile-all and sweep jobs run (slurm-local: submitit's LocalExecutor, for a test run).
LAUNCHERS = ("local", "ray", "slurm", "slurm-local")
#: The task suites compile-all and sweep know (catalog.py holds their tasks).
SUITES = ("tcdm30", "tcdm50")
#: The trainer's vector envs: the batched simulations in one process, or TaskEnvs in subprocesses.
VEC_ENVS = ("batched", "subproc")
#: Inverse-kinematics backends for keypoint retargeting.
IK_BACKENDS = ("mink", "pink", "placo")

#: How a hand bolts onto an arm's flange, in the order ``playback`` tries them: along the line from
#: its first body with geometry to the fingertips (a forearm, a stand), or on the back of its palm
#: (the palm's normal along the flange's axis: LEAP, Allegro, as their makers mount them)
MOUNTS = ("axial", "palm-back")
#: the share of an arm's joint velocity limits a trajectory's step between two frames may take: the
#: spline a robot's trajectory controller runs through the frames overshoots a step's speed where
#: its neighbours are slower (1.5x where both are at rest; with the steps at the full limit a UR5
#: track's spline ran at 1.27x, at 0.75 within it: docs/playback.md). Playback's IK moves the arm's
#: joints within it, and a wrist that stands for an arm moves within it of the arm's flange speed
#: (``robots/wrist.WristLimits``)
VELOCITY_SHARE = 0.75
#: the share of an arm's flange acceleration (its joints' torques over its own and the hand's
#: inertia) that a wrist standing for the arm may use each control step, the rest left to hold and
#: push (the servos' force limit is the arm's static wrench) and to the spline playback draws
#: through the steps (``robots/wrist.WristLimits``)
ACCEL_SHARE = 0.5
#: the spacer lengths between flange and hand ``playback`` tries, shortest first, when none is given [m]
ADAPTER_LENGTHS = (0.0, 0.03, 0.06, 0.09)
