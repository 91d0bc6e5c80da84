"""Bundle format constants. Any change to the layout bumps SCHEMA_VERSION; old versions stay readable.

v1: a free object (``object_root`` free joint) tracked by its body frame.
v2: adds ``object.kind`` ("free" | "articulated"); an articulated object (a hinged door, the DAPG
    suite's jointed hammer and ball) lists its scene ``joints``, ``roots`` and ``mass_body`` and
    stores ``object_joint_qpos``. A v1 bundle reads as kind "free".
v3: adds ``fidelity`` ("tcdm" | "compiler"; absent = "compiler"), the TCDM profile's
    ``scene_binary`` (the compiled model, exact), ``episode`` (length, end), ``control``
    gravity_compensation / stepping, ``scene_names``, ``robot.tcdm_bodies``, and the arrays
    ``object_com``, ``start_qpos``/``start_qvel``, ``planned_qpos``/``planned_qvel`` and
    ``tcdm_approach_actions``. v1 and v2 bundles read as the compiler profile.
v4: adds ``provenance.tcdm_data`` to TCDM-profile bundles: which TCDM tree was read ("--tcdm-root",
    "TCDM_ROOT", "task file" or "shipped", the raw_data/tcdm copy), and which of the files read
    differ from the shipped copy's sha256 or are not in it. v1-v3 bundles read unchanged (absent).
v5: adds ``manifest.sha256`` beside the manifest (the sha256 of manifest.json's bytes), checked on
    every read; v1-v4 bundles have none and read unchanged. Every version's manifest values are
    checked (``check_values``) before use.
v6: adds ``episode.randomization`` where the task draws its object anew at every reset (TCDM's
    dmanus_sim2real: ``{"kind": "tcdm_sim2real", "geom", "friction", "half_width", "priority",
    "source"}``, drawn by ``runtime/randomize.TaskDraws``). v1-v5 bundles read unchanged (absent:
    no draws).
v7: adds ``robot.wrist_limits`` to compiler-profile bundles: the arm class the wrist stands for and
    its servos' limits (``{"arm", "force_n", "torque_nm", "source"}``, ``robots/wrist.py``; null:
    unlimited). v1-v6 bundles read unchanged (absent: the wrist servos as the scene has them).
v8: adds ``robot.mount``: how the hand bolts onto an arm's flange ("axial" | "palm-back",
    ``constants.MOUNTS``; the robot spec's, read by ``playback``), and ``speed_m_s`` and
    ``turn_rad_s`` to ``robot.wrist_limits``: the wrist's servo targets move no faster than the
    arm's flange (``runtime/kernels.rate_limit``). v1-v7 bundles read unchanged (absent: "axial",
    no rate limit).
v9: adds ``robot.wrist_servo`` where the wrist servos take the stiffness of the arm the wrist
    stands for (``compile --wrist-servo arm``): ``{"arm", "kp_slide_n_m", "kp_hinge_nm_rad",
    "source", "joints": {joint: {"kp", "damping"}}}`` (``robots/wrist.py``). v1-v8 bundles read
    unchanged (absent: the model's servos).
v10: adds ``targets`` to ``robot.wrist_servo``: ``"ramp"``, the wrist's servo set-points move in
    a straight line from the step before's over each control step's physics steps, their velocity
    fed forward (``runtime/kernels.control_step``), or ``"step"``, held for the whole step; the
    servo's damping is its actuator's, and ``joints`` gives ``{joint: {"kp", "kv"}}``. v9 bundles
    read as "step", their damping the joint's (``{"kp", "damping"}``).
v11: adds ``flange_mass_kg`` and ``flange_inertia_kg_m2`` to ``robot.wrist_servo`` and
    ``armature`` to each of its ``joints``: the wrist's slides and hinges carry the arm's own
    inertia at its flange (``robots/wrist.py``). v9 and v10 bundles read unchanged (absent: the
    model's armature, as their scene has it).
v12: adds ``velocity_share`` and ``twist`` to ``robot.wrist_limits``: the wrist's targets move
    within ``velocity_share`` of the arm's flange speed and turning rate, the two from one budget
    (``twist`` "shared": the slide targets' step over ``speed_m_s`` dt plus the hinge targets' over
    ``turn_rad_s`` dt at most ``velocity_share``; ``stepping.WristRate``, ``robots/wrist.py``).
    v8-v11 bundles read unchanged (absent: each at the whole flange speed, bounded apart).
v13: adds ``accel_m_s2``, ``angular_accel_rad_s2``, ``accel_share`` and ``accel_from`` to
    ``robot.wrist_limits``: the arm's flange accelerations carrying the bundle's hand (its joints'
    torques over its mass matrix at the ready posture, ``playback/scene.flange_acceleration``), of
    which the wrist targets' change of step from one control step to the next uses at most
    ``accel_share`` (the slides' change over ``accel_m_s2`` dt^2 plus the hinges' over
    ``angular_accel_rad_s2`` dt^2; ``stepping.rate_limit``). v8-v12 bundles read unchanged
    (absent: no acceleration limit).
v14: ``accel_m_s2`` and ``angular_accel_rad_s2`` also keep within the arm's joint acceleration
    limits where its maker gives them (``ArmSpec.acceleration``, the Panda's; ``accel_from`` says
    so): the flange accelerations whose joint accelerations J^+ alpha reach one of them. The
    layout is v13's; v13 bundles read unchanged (their bounds from the torques alone).
"""

from __future__ import annotations

from pathlib import PurePosixPath

from task_compiler.constants import FIDELITIES  # noqa: F401 - named once there, read (and re-exported) here
from task_compiler.errors import BundleError

#: The one schema version constant. Readers accept SUPPORTED_SCHEMAS.
SCHEMA_VERSION = 14
SUPPORTED_SCHEMAS = (1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14)
OBJECT_KINDS = ("free", "articulated")

MANIFEST = "manifest.json"
MANIFEST_HASH = "manifest.sha256"
SCENE = "scene.xml"
REFERENCE = "reference.npz"
VALIDATION = "validation.json"
LATEST = "LATEST"

#: Required arrays of reference.npz and their shapes (N frames, nq robot joints).
REQUIRED_ARRAYS = {
    "time": "(N,) [s]",
    "object_pos": "(N, 3) [m], task frame",
    "object_quat": "(N, 4) wxyz, unit, sign-continuous",
    "pregrasp_qpos": "(nq,) robot joint values [rad | m], manifest robot.joints order",
}
#: Optional arrays filled by later stages.
OPTIONAL_ARRAYS = {
    "approach_start_qpos": "(nq,) robot qpos where the approach starts",
    "approach_actions": "(K, nu) actuator targets replayed from approach_start_qpos",
    "approach_reached_qpos": "(nq,) robot qpos the planned approach reached (verified in simulation)",
    "hand_qpos": "(N, nq) robot hand trajectory (retargeted demonstration)",
    "human_keypoints": "(N, 21, 3) [m] MANO-order hand keypoints, task frame",
    "contact_targets": "(N, F, 3) [m] fingertip contact targets, task frame",
    "object_joint_qpos": "(N, J) an articulated object's joint values (manifest object.joints order); required for kind 'articulated'",
    "object_com": "(N, 3) [m] the reference of the object's centre of mass (what the reward tracks); absent: object_pos + R(q) com",
    "start_qpos": "(nq_all,) the whole scene's qpos at reset, initialized mode (TCDM's s_0, robot and object)",
    "start_qvel": "(nv_all,) ... and its qvel",
    "planned_qpos": "(nq_all,) the whole scene's qpos at reset, motion_planned mode (TCDM's s_0)",
    "planned_qvel": "(nv_all,) ... and its qvel",
    "tcdm_approach_actions": "(K, nu) the TCDM file's planned approach actions, kept for the record",
}


def fidelity(manifest: dict) -> str:
    """The bundle's profile: "tcdm" (TCDM's own task, step for step) or "compiler" (v1/v2 bundles)."""
    return manifest.get("fidelity") or "compiler"


def mount(manifest: dict, where=None) -> str:
    """How the bundle's hand bolts onto an arm's flange ("axial" for v1-v7 bundles)."""
    from task_compiler.constants import MOUNTS

    value = manifest["robot"].get("mount") or "axial"
    if value not in MOUNTS:
        raise BundleError(f"manifest robot.mount = {value!r} unknown", where=where, fix=f"known: {', '.join(MOUNTS)}; recompile the task")
    return value


def episode(manifest: dict, n_frames: int) -> dict:
    """Episode length [control steps of reference] and how it ends ("terminate" | "truncate")."""
    ep = manifest.get("episode") or {}
    return {"length": int(ep.get("length", n_frames)), "end": ep.get("end", "truncate")}


def object_kind(manifest: dict) -> str:
    """The object's kind; v1 bundles (no field) hold a free object."""
    return manifest.get("object", {}).get("kind") or "free"


def check_relpath(rel: str, where: str) -> PurePosixPath:
    """A bundle-relative POSIX path that cannot escape the bundle folder."""
    p = PurePosixPath(rel)
    if not rel or p.is_absolute() or ".." in p.parts or "\\" in rel or rel.startswith("~") or ":" in p.parts[0]:
        raise BundleError(
            f"path '{rel}' escapes the bundle or is not a relative POSIX path",
            where=where,
            fix="the bundle is corrupt or hand-edited: recompile the task",
        )
    return p


#: (lowest, highest) a manifest's numbers may take; outside, the bundle is refused before use.
BOUNDS = {
    ("control", "timestep"): (1e-5, 0.1),
    ("control", "substeps"): (1, 1000),
    ("reward", "lambda1"): (0.0, 1e6),
    ("reward", "lambda2"): (0.0, 1e6),
    ("reward", "alpha"): (0.0, 1e6),
    ("reward", "beta"): (0.0, 1e6),
    ("reward", "zeta"): (0.0, 10.0),
    ("reward", "omega"): (1e-6, 100.0),
}


def check_values(manifest: dict, where: str) -> None:
    """The manifest's control and reward values are numbers of the right type within ``BOUNDS``, and
    the sections the runtime reads are there; else a one-line error naming the key."""
    import math

    for section in ("control", "reward", "robot", "object"):
        if not isinstance(manifest.get(section), dict):
            raise BundleError(f"manifest has no '{section}' section", where=where, fix="recompile the task (the manifest was edited or is incomplete)")
    for (section, key), (lo, hi) in BOUNDS.items():
        value = manifest[section].get(key)
        if section == "reward" and key not in manifest[section]:
            raise BundleError(f"manifest {section}.{key} is missing", where=where, fix="recompile the task")
        if value is None:
            raise BundleError(f"manifest {section}.{key} is missing", where=where, fix="recompile the task")
        integer = key == "substeps"
        if isinstance(value, bool) or not isinstance(value, int if integer else (int, float)) or not math.isfinite(value) or not lo <= value <= hi:
            kind = "a whole number" if integer else "a number"
            raise BundleError(f"manifest {section}.{key} = {value!r} is not {kind} in [{lo:g}, {hi:g}]", where=where, fix="recompile the task (the manifest was edited)")
    length = (manifest.get("episode") or {}).get("length")
    if length is not None and (isinstance(length, bool) or not isinstance(length, int) or length < 2):
        raise BundleError(f"manifest episode.length = {length!r} is not a whole number >= 2", where=where, fix="recompile the task")
