"""The command line's arguments: one adder per command (the commands themselves: cli.py)."""

from __future__ import annotations

import argparse

from task_compiler import __version__
from task_compiler.constants import ADAPTER_LENGTHS, BASELINES, FIDELITIES, IK_BACKENDS, LAUNCHERS, MOUNTS, PREGRASP_CHOICES, SUITES, TCDM_START_VELOCITIES, VEC_ENVS
from task_compiler.robots.wrist import WRIST_ARM_CHOICES, WRIST_SERVO_CHOICES
from task_compiler.types import PREGRASP_CLEARANCE


class _Parser(argparse.ArgumentParser):
    """argparse with its errors in one line (the usage is one ``-h`` away), exit code 2."""

    def error(self, message: str):
        self.exit(2, f"error: {self.prog}: {message}; see {self.prog} -h\n")


def count(text: str) -> int:
    """A whole number >= 1 (steps, episodes, seeds, envs, samples, pixels)."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"{v} must be at least 1")
    return v


def millimetres(text: str) -> float:
    """A length 0 to 500 mm, returned in metres."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number of millimetres") from None
    if not 0 <= v <= 500:
        raise argparse.ArgumentTypeError(f"{v:g} mm is outside 0 to 500 mm")
    return v / 1000


def pixels(text: str) -> int:
    """An image side: 1 to 8192 pixels (MuJoCo's offscreen buffer is sized to it)."""
    v = count(text)
    if v > 8192:
        raise argparse.ArgumentTypeError(f"{v} pixels is more than the 8192 an offscreen buffer takes; give at most 8192")
    return v


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="task-compiler", description="Compile demonstrations into dexterous manipulation task bundles.")
    p.add_argument("--version", action="version", version=f"task-compiler {__version__}")
    p.add_argument("--debug", action="store_true", help="show tracebacks")
    p.add_argument("-v", "--verbose", action="store_true", help="log progress messages")
    # the same flags after the command name (task-compiler compile X --debug)
    flags = _Parser(add_help=False)
    flags.add_argument("--debug", action="store_true", default=argparse.SUPPRESS, help="show tracebacks")
    flags.add_argument("-v", "--verbose", action="store_true", default=argparse.SUPPRESS, help="log progress messages")
    _sub = p.add_subparsers(dest="command", required=True)

    class _Sub:
        def add_parser(self, *a, **k):
            return _sub.add_parser(*a, parents=[flags], **k)

    sub = _Sub()
    for add in (
        _add_compile,
        _add_compile_all,
        _add_list,
        _add_status,
        _add_cache,
        _add_validate,
        _add_show,
        _add_render,
        _add_train,
        _add_eval,
        _add_retarget,
        _add_plan,
        _add_plot,
        _add_sweep,
        _add_playback,
    ):
        add(sub)
    return p


def _add_task_flags(sp) -> None:
    """The task argument and how to take it from a demonstration."""
    sp.add_argument("task", help="embedded task id (raw_data/tasks/<id>.toml), a TCDM-50 id (task-compiler list --catalog), a task .toml or a TCDM task .npz")
    sp.add_argument("--robot", help="robot name (default: the task file's): adroit, dhand, dmanus, allegro, leap, inspire (URDFs: HANDS_ROOT), urdf:PATH, or a spec .toml")
    sp.add_argument("--hand-spec", help="with --robot urdf:PATH: the hand's spec (fingertip links, finger map; robots/urdf.py)")
    sp.add_argument("--adroit-env", choices=("door", "hammer", "relocate", "pen"), help="the ADROIT environment (default: detected from the data)")
    sp.add_argument("--demo", type=int, help="which demonstration (default: the best by the task's success measure)")
    sp.add_argument("--grab-sequence", help="the GRAB sequence file (default: the task's sequence, first subject found under GRAB_ROOT/grab/)")
    sp.add_argument("--max-seconds", type=float, help="longest manipulation window taken from a demonstration [s]")


def _add_data_flags(sp) -> None:
    """Where the user's raw data is (each falls back to its environment variable)."""
    sp.add_argument("--tcdm-root", help="a TCDM clone to read TCDM's task files and models from (default TCDM_ROOT, else the copy in raw_data/tcdm)")
    sp.add_argument("--adroit-data", help="ADROIT demonstrations for door-open, hammer-strike, spheremedium-relocate: a DAPG .pickle, a D4RL .hdf5 or a Minari dataset folder (default ADROIT_DATA)")
    sp.add_argument("--grab-root", help="your GRAB download (holds grab/ and tools/; default GRAB_ROOT)")
    sp.add_argument("--mano-dir", help="folder with mano/MANO_RIGHT.pkl, your licensed copy (default MANO_DIR)")


def _add_store_flags(sp) -> None:
    """Where bundles, the cache and the embedded tasks are."""
    sp.add_argument("--out", help="bundle root (default: ./compiled_tasks or TASK_COMPILER_OUTPUT)")
    sp.add_argument("--cache", help="pipeline cache (default: ~/.cache/task-compiler or TASK_COMPILER_CACHE)")
    sp.add_argument("--raw-data", help="folder of embedded tasks (default: TASK_COMPILER_RAW_DATA, ./raw_data, else the package's own)")


def _add_compile(sub) -> None:
    sp = sub.add_parser("compile", help="compile a task into a bundle")
    _add_task_flags(sp)
    _add_data_flags(sp)
    _add_store_flags(sp)
    sp.add_argument("--strict", action="store_true", help="fail on validation warnings too")
    sp.add_argument("--plan", action="store_true", help="also plan and verify the approach to the pre-grasp (a new bundle version with approach_* arrays)")
    sp.add_argument("--allow-outside", action="store_true", help="let a task file's mesh lie outside its folder")
    sp.add_argument(
        "--fidelity",
        choices=FIDELITIES,
        default=None,
        help="a TCDM task file: tcdm (default on its own robot: TCDM's models, physics and s_0, step for step) or compiler (our models, repaired pre-grasp)",
    )
    sp.add_argument(
        "--wrist-arm",
        choices=WRIST_ARM_CHOICES,
        help="the arm the wrist servos stand for: their force, torque, speed and acceleration limits, the last with this hand (needs example-robot-data; "
        "default: the task file's [control] wrist_arm, else none: unlimited, as TCDM's wrist; "
        "the TCDM profile keeps TCDM's unlimited wrist unless this names an arm)",
    )
    sp.add_argument("--retime", action="store_true", help="the reference retimed within the wrist's arm's speed, from rest (default: [control] retime); in the TCDM profile with --wrist-arm")
    sp.add_argument(
        "--wrist-servo",
        choices=WRIST_SERVO_CHOICES,
        help="the wrist servos' stiffness: the model's (default: [control] wrist_servo, else model) or arm, "
        "the flange stiffness and inertia of the arm --wrist-arm names, critically damped, its set-points ramped over each step",
    )
    sp.add_argument(
        "--pregrasp-clearance",
        type=float,
        metavar="M",
        help=f"the least hand-object distance a solved pre-grasp keeps [m] (default: the task file's [pregrasp] clearance, else {PREGRASP_CLEARANCE:g}); compiler profile",
    )
    sp.add_argument(
        "--tcdm-start-velocity",
        choices=TCDM_START_VELOCITIES,
        help="the TCDM profile's motion_planned start: the file's velocity (default; TCDM's env, which stores the planned positions there too) or at rest",
    )
    sp.add_argument("--tcdm-decompose", choices=("as-is", "coacd"), default="as-is", help="a TCDM object's collision: its convex pieces as TCDM simulated them (default), or coacd on its visual mesh")
    sp.add_argument("--grasp", help="GrabNet predictions (.npz, format in sources/grabnet.py): the pre-grasp comes from them (Learned)")
    sp.add_argument("--grasp-index", type=int, help="which prediction (default: each is solved, the best by the pre-grasp score wins)")
    sp.add_argument("--allow-warnings", action="store_false", dest="strict", help="keep bundles with warnings (default)")


def _add_compile_all(sub) -> None:
    sp = sub.add_parser("compile-all", help="compile a TCDM suite in parallel and print a summary table")
    _add_store_flags(sp)
    _add_data_flags(sp)
    sp.add_argument("--suite", choices=SUITES, default="tcdm30")
    sp.add_argument("--robot", help="one robot for every task (default: each task's own)")
    sp.add_argument("-j", "--jobs", type=count, default=2, help="worker processes (default 2; with --launcher ray: a local Ray's CPUs)")
    sp.add_argument("--tasks", help="comma-separated catalog ids: these instead of the whole suite")
    _add_launcher_flags(sp)


def _add_launcher_flags(sp) -> None:
    sp.add_argument("--launcher", default="local", choices=LAUNCHERS, help="where the jobs run (ray, slurm: the 'scale' extra; slurm-local: submitit's LocalExecutor)")
    sp.add_argument("--address", help="--launcher ray: a running cluster ('auto', or HEAD:6379); default a local Ray")
    sp.add_argument("--partition", help="--launcher slurm: the SLURM partition")
    sp.add_argument("--time-min", type=count, default=24 * 60, help="--launcher slurm: each job's time limit [min]")


def _add_sweep(sub) -> None:
    sp = sub.add_parser("sweep", help="train tasks x seeds (resumable run folders) and summarise them beside Table 4")
    _add_data_flags(sp)
    sp.add_argument("--tasks", required=True, help="a suite (tcdm30, tcdm50) or comma-separated task ids / files")
    sp.add_argument("--robot", help="one robot for every task (default: each task's own)")
    sp.add_argument("--seeds", type=count, default=3)
    sp.add_argument("--steps", type=count, required=True)
    sp.add_argument("--out", required=True, help="the sweep folder (bundles/, runs/<task>/seed<k>/, summary.*); on a filesystem every worker sees")
    sp.add_argument("--cache", help="pipeline cache (default TASK_COMPILER_CACHE or ~/.cache/task-compiler)")
    sp.add_argument("--n-envs", type=count, default=32, help="envs per run (TCDM's 32)")
    sp.add_argument("--cpus-per-run", type=float, default=1.0, help="CPUs each run asks of Ray or SLURM")
    sp.add_argument("-j", "--jobs", type=count, help="--launcher local: runs at once (default: the CPU count); ray: a local Ray's CPUs")
    sp.add_argument("--checkpoint-every", type=count, default=20_480, help="env steps between checkpoints (what a killed run loses at most)")
    sp.add_argument("--eval-episodes", type=count, default=5)
    _add_launcher_flags(sp)


def _add_list(sub) -> None:
    sp = sub.add_parser("list", help="list compiled bundles and their versions")
    _add_store_flags(sp)
    sp.add_argument("--embedded", action="store_true", help="list the embedded task files instead")
    sp.add_argument("--catalog", action="store_true", help="list the TCDM-50 catalog (ids, objects, sources, TCDM-30)")


def _add_status(sub) -> None:
    sp = sub.add_parser("status", help="say which stages of a task are stale and why")
    _add_task_flags(sp)
    _add_data_flags(sp)
    _add_store_flags(sp)


def _add_cache(sub) -> None:
    sp = sub.add_parser("cache", help="check the stage cache (verify) or remove damaged and stale entries (clean)")
    sp.add_argument("action", choices=("verify", "clean"))
    sp.add_argument("--cache", help="cache folder (default TASK_COMPILER_CACHE or ~/.cache/task-compiler)")


def _add_validate(sub) -> None:
    sp = sub.add_parser("validate", help="verify a bundle's hashes and run the validation gate")
    sp.add_argument("bundle", help="bundle folder (a version, or task/robot for its LATEST)")
    sp.add_argument("--strict", action="store_true", help="fail on warnings too")


def _add_show(sub) -> None:
    sp = sub.add_parser("show", help="summarise a bundle; --png renders its pre-grasp")
    sp.add_argument("bundle")
    sp.add_argument("--json", action="store_true", help="print the whole manifest")
    sp.add_argument("--png", help="write a picture of the pre-grasp to this file")
    sp.add_argument("--camera", default="front", help="scene camera: front, side, top (default front)")


def _add_render(sub) -> None:
    sp = sub.add_parser("render", help="PNG of the pre-grasp and MP4 of the goal trajectory")
    sp.add_argument("bundle")
    sp.add_argument("-o", "--out", help="output path prefix (default renders/<task>-<robot>-<version>)")
    sp.add_argument("--camera", default="front")
    sp.add_argument("--width", type=pixels, default=640)
    sp.add_argument("--height", type=pixels, default=480)
    sp.add_argument("--format", default="mp4", choices=["mp4", "gif"])
    sp.add_argument("--no-video", action="store_true", help="only the PNG")


def _add_train(sub) -> None:
    sp = sub.add_parser("train", help="train PPO on a bundle (the paper's hyper-parameters)")
    sp.add_argument("bundle")
    sp.add_argument("--steps", type=count, required=True, help="environment steps")
    sp.add_argument("--seed", type=int, default=0)
    sp.add_argument("--out", default="runs/ppo", help="run folder: checkpoints, TensorBoard logs, policy.zip")
    sp.add_argument("--n-envs", type=count, default=None, help="parallel envs (default: the preset's, pgdm TCDM's 32, fast 20; batched in this process, physics on all cores)")
    sp.add_argument("--vec-env", choices=VEC_ENVS, default="batched", help="batched (default; the pgdm baseline) or TaskEnvs in subprocesses (every baseline)")
    sp.add_argument("--baseline", default="pgdm", choices=BASELINES)
    sp.add_argument("--pregrasp", default="auto", choices=PREGRASP_CHOICES, help="auto (PGDM's): motion_planned where the bundle has an approach, else initialized")
    sp.add_argument("--eval-every", type=count, default=20_480, help="env steps between deterministic evaluations")
    sp.add_argument("--checkpoint-every", type=count, default=20_480)
    sp.add_argument("--resume", action="store_true", help="continue from the run folder's latest checkpoint")
    sp.add_argument("--overwrite", action="store_true", help="start anew in a run folder that holds a run (its policy, checkpoints and logs are removed)")
    sp.add_argument("--init-policy", metavar="ZIP", help="start from this policy (policy.zip or a checkpoint; same robot): fine-tuning, e.g. within an arm's limits (--wrist-arm)")
    sp.add_argument("--wrist-curriculum", type=curriculum, metavar="K0,STEPS", help="the wrist's arm limits (compile --wrist-arm) times K0 at first, down to the arm's own by STEPS (geometric)")
    sp.add_argument("--no-warm-start", action="store_true", help="do not start the policy mean at the pre-grasp")
    sp.add_argument("--preset", default="pgdm", help="PPO settings by name (pgdm: the paper's Table 3; fast: the fork's trainer, normalised observations, a KL-adapted rate; docs/learning.md)")
    sp.add_argument(
        "--set",
        dest="ppo_set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override one PPO setting (repeatable): learning_rate=3e-4, normalize_obs=true, state_dependent_std=true, net_arch=400,300",
    )
    sp.add_argument("--plot", action="store_true", help="write learning_curves.png at the end")


def curriculum(text: str) -> tuple[float, int]:
    """``--wrist-curriculum 20,1000000``: (start scale, span in env steps)."""
    try:
        k0, span = text.split(",")
        return float(k0), int(float(span))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not K0,STEPS (e.g. 20,1000000)") from None


def _box(text: str) -> tuple[float, float]:
    """``--box 24,0.5``: (half-width [m], sliding friction)."""
    try:
        w, f = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: give HALF_WIDTH_MM,FRICTION (e.g. 24,0.5)") from None
    return w / 1000.0, f


def _add_eval(sub) -> None:
    sp = sub.add_parser("eval", help="evaluate a policy: TCDM success and error")
    sp.add_argument("bundle")
    sp.add_argument("policy", help="policy.zip from train, or 'hold' (keep the pre-grasp)")
    sp.add_argument("--episodes", type=count, default=10)
    sp.add_argument("--seed", type=int, default=0)
    sp.add_argument("--pregrasp", default="auto", choices=PREGRASP_CHOICES, help="the episode start; auto: the one the policy was trained from")
    sp.add_argument("--video", help="record the first episode to this .mp4 or .gif")
    sp.add_argument("--box", type=_box, help="HALF_WIDTH_MM,FRICTION: one box of a task that draws its box at every reset (dmanus-sim2real), held at every episode")
    sp.add_argument("--diagnose", action="store_true", help="trace one episode: where the object leaves the track and how, the start state, the reward terms")
    sp.add_argument("--png", help="with --diagnose: frames of the traced episode, the reference as a green ball")


def _add_retarget(sub) -> None:
    sp = sub.add_parser("retarget", help="retarget keypoints, a TCDM task's or a bundle's pre-grasp onto a robot")
    sp.add_argument("input", help="keypoint .npz (keypoints, names, fps), TCDM task .npz, or a bundle folder")
    sp.add_argument("--robot", required=True, help="adroit, dhand, dmanus, allegro, leap, inspire (URDFs: HANDS_ROOT), urdf:PATH (with --hand-spec), or a robot spec .toml")
    sp.add_argument("--hand-spec", help="with --robot urdf:PATH: the hand's spec (robots/urdf.py)")
    sp.add_argument("--robot-model", help="TCDM's original model (robots/<name>/base.xml or its folder) for dhand/dmanus")
    sp.add_argument("--source", help="for keypoint files: mano (default) or the robot whose keypoint names they use")
    sp.add_argument("--tcdm-root", help="a TCDM clone for a task file's object (default TCDM_ROOT, else the copy in raw_data/tcdm)")
    sp.add_argument("--clearance", type=float, default=PREGRASP_CLEARANCE, help="pre-grasp hand-object clearance [m]")
    sp.add_argument("--ik", default="mink", choices=IK_BACKENDS, help="IK backend for keypoint files (pink, placo: the 'ik' extra; no collision avoidance, so pre-grasps take mink)")
    sp.add_argument("-o", "--out", required=True, help="output .npz (a .json report is written beside it)")


def _add_plan(sub) -> None:
    sp = sub.add_parser("plan", help="plan the approach to a bundle's pre-grasp; writes a new bundle version")
    sp.add_argument("bundle")
    sp.add_argument("--steps", type=count, default=40, help="control steps of the approach (TCDM: 40)")
    sp.add_argument("--seed", type=int, default=0)
    sp.add_argument("--iterations", type=count, default=8, help="CEM iterations")
    sp.add_argument("--population", type=count, default=None, help="CEM samples per iteration (default 48)")


def _add_plot(sub) -> None:
    sp = sub.add_parser("plot", help="learning curves (PNG) from a training run's TensorBoard logs")
    sp.add_argument("run", help="the train --out folder")
    sp.add_argument("--png")
    sp.add_argument("--title")


_ADAPTERS_MM = ", ".join(f"{1000 * v:g}" for v in ADAPTER_LENGTHS)


def _add_playback(sub) -> None:
    sp = sub.add_parser("playback", help="a policy's rollout as an arm trajectory plus hand targets, replayed on the arm in simulation")
    sp.add_argument("bundle")
    sp.add_argument("policy", help="policy.zip from train, or 'hold' (keep the start)")
    sp.add_argument("--arm", default="franka", choices=["franka", "ur5"], help="the arm the hand is mounted on (example-robot-data's URDF: the 'arms' extra)")
    sp.add_argument("--base", help="the arm's base X,Y,Z,YAW [m, rad] (default: placed so the whole track is reached with joint margin)")
    sp.add_argument(
        "--adapter", type=millimetres, help=f"length of the spacer between flange and hand [mm] (default: the shortest of {_ADAPTERS_MM} mm with which no arm link touches the hand, table or object)"
    )
    sp.add_argument("--mount", choices=MOUNTS, help="how the hand is bolted on: axially, or on the back of its palm (default: the bundle's robot.mount, its hand spec's)")
    sp.add_argument(
        "--track",
        default="auto",
        choices=["auto", "reached", "commanded"],
        help="the wrist poses the arm follows: where the floating wrist went, or its servo targets; "
        "auto: the targets where the wrist servos are the arm's (compile --wrist-servo arm), else where it went (docs/playback.md)",
    )
    sp.add_argument("--pregrasp", default="auto", choices=PREGRASP_CHOICES, help="the episode start; auto: the one the policy was trained from")
    sp.add_argument("--seed", type=int, default=0)
    sp.add_argument("--episodes", type=count, default=1, help="episodes from seeds SEED, SEED+1, ... (dmanus-sim2real draws a box for each); OUT/episode<k> each")
    sp.add_argument("--out", required=True, help="folder for trajectory.npz, trajectory.json, report.json and scene.xml")
    sp.add_argument("--png", help="also draw the composed scene at the start and a strip of the replay to this PNG")
