"""The wrist's force, torque and speed limits: the 6-dof wrist stands for an arm, and its servos
push no harder, and move it no faster, than that arm can.

In the compiler profile compiled for an arm (``--wrist-arm``, ``[control] wrist_arm``) each wrist
servo is force-limited to what the arm it stands for delivers at its flange: every slide to ``force`` [N], every hinge to ``torque`` [N m]. The figures are
the arm's static flange wrench at its ready posture (``playback/arms.ArmSpec.ready``), the same
along every axis: for a wrench w along one world axis the joints need tau = J^T w, so the
largest |w| is min_j (effort_j - |gravity_j|) / |(J^T e)_j| (the arm's URDF effort limits, less
the torque that holds the arm up at that posture), and the smallest over the three axes is kept.
``tests/test_wrist.py`` recomputes them from the arm's URDF.

The wrist's servo targets move no faster than the same arm's flange at that posture. A flange
twist t needs the joint speeds J^+ t (the least-norm solution, the Panda being redundant), so
the largest |t| along a unit direction e is min_j qd_max_j / |(J^+ e)_j|, and over every
direction min_j qd_max_j / |row j of J^+| (a row's own direction is the worst for that joint):
for a translation the rows of J^+'s first three columns (``speed`` [m/s]), for a rotation its
last three (``turn`` [rad/s]). A twist that both translates at v and turns at w asks joint j for
at most |row_j^v| v + |row_j^w| w <= qd_max_j (v / speed + w / turn), so the two share one budget:
each control step the slide targets' step (its length over the three) over ``speed`` dt plus the
hinge targets' over ``turn`` dt stays within ``share`` (``VELOCITY_SHARE``, 0.75: the share of
each joint's speed that playback's IK gives a step, for the spline through the steps;
``stepping.WristRate``, bundles of schema 12). Bundles of schema 8-11 bound the two apart at the
whole flange speed each: a policy trained on one (dmanus-crackerbox on the UR5's stiffness)
pressed both bounds at every step and its wrist asked the arm for 1.99x of that budget along
its track (2.14x its targets), and no base of playback's search reached the whole track.

The targets speed up no faster than the same arm can accelerate the bundle's hand
(``WristLimits.with_acceleration``, computed at compile from the arm's URDF and the compiled
hand: ``playback/scene.flange_acceleration``): each control step the slide targets' change of
step over ``accel`` dt^2 plus the hinge targets' over ``angular_accel`` dt^2 stays within
``accel_share`` (``ACCEL_SHARE``, 0.5; bundles of schema 13). Where the arm's maker limits its
joints' accelerations (the Panda's), the bound is also within those (schema 14): the Panda's
torques accelerate D'Manus's hand at 5.44 m/s^2, its panda_joint2 at 7.5 rad/s^2 allows 2.33, and
a policy trained on the first bound had playback's IK frames ask that joint for 1.51x its limit.
An arm that cannot even hold the hand at its ready posture (the Panda under Adroit's hand and
forearm) is refused at compile.

The servos' stiffness can stand for the arm too (``--wrist-servo arm``, ``[control] wrist_servo``):
each slide servo gets ``WristServo.kp_slide`` [N/m] and each hinge ``kp_hinge`` [N m/rad], the
arm's flange stiffness at its ready posture, and the damping that makes it critical for the hand
it carries (kv = 2 sqrt(kp M_ii), the joint's diagonal of the mass matrix at the model's rest
posture). The arm's joint servos (``playback/arms.ArmSpec.kp``) hold the flange with the compliance
C = J diag(kp)^-1 J^T; along one world axis, the other five directions free, the flange gives
1 / C_ii, and the softest of the three axes is kept for the slides, the softest of the three
rotations for the hinges (``tests/test_wrist.py`` recomputes them). TCDM's wrist servos are 50 N/m
and 25 N m/rad on D'Manus, 175 N/m and 150 N m/rad on Adroit: 22-160x softer in translation and
2.2-32x in rotation than either arm, so a policy trained on them leans on a wrist that yields to
every contact, which no arm does (docs/playback.md). The default, ``model``, keeps the model's gains.

An arm-stiff servo tracks as an arm's joint controller does (``targets = "ramp"``,
``runtime/kernels.control_step``): its set-points move in a straight line from the step before's
to the new ones over the physics steps, with their velocity v fed forward, so that it pushes
kp (p - q) + kv (v - qd), within the arm's force and torque limit. Its damping is the actuator's
(kv), acting on the tracking error and counted in that limit as a motor's is, and the joint's own
damping is 0. A damping on the joint's motion (the model's way, and this servo's in bundles of
schema 9) brakes every motion: at the UR5's stiffness D'Manus's slides carry kv = 239 N s/m, so
moving at 1 m/s took 239 of the 275.5 N the servo may push, and on the Franka's stiffness the
sphere task's Adroit hand could move no faster than 0.24 m/s. A servo held at each step's target,
in turn, reaches it within part of the step and waits (up to 1.95x the targets' rate on the
UR5's), a motion that an arm following a spline through the same points never makes. An
actuator's damping is integrated implicitly under implicitfast (the compiler profile's
integrator) and explicitly under Euler, where the hand's coupled joints ring: TCDM's D'Manus at
the UR5's stiffness raised a bad-acceleration warning on a hinge within 31 random control steps.
So an arm-stiff wrist needs implicitfast (the TCDM profile's ``--wrist-servo arm`` variant steps
with it), and each joint keeps omega dt <= ``STABLE_OMEGA_DT``.

An arm-stiff wrist also carries the arm's own inertia: an arm's joint torques accelerate its
links and rotors with the hand, so that its flange pushed along one axis, the other directions
free, moves as a mass 1 / (J M^-1 J^T)_ii (M the arm's mass matrix, its joints' armature
included, at the ready posture). Each slide gets the lightest of the three translations as its
armature (``WristServo.flange_mass``: the UR5's 3.925 kg, the Panda's 3.47 kg) and each hinge the
lightest of the three rotations (``flange_inertia``: 0.1084 and 0.0901 kg m^2;
``tests/test_wrist.py`` recomputes them). The servo's force limit then accelerates the hand as
the arm's torques would, to first order: with the slides bare, D'Manus's 3.63 kg hand at the
UR5's 275.5 N reached accelerations that asked the UR5's joints for 2.9-3.4x their torque
limits along the policy's track (inverse dynamics over the IK spline, the best bases of a
playback search; docs/playback.md). The hinges' share also keeps them stable: without an
armature, the three hinges near gimbal lock (the middle one near +-90 deg) have a mode that
carries almost nothing (0.0039 kg m^2 on D'Manus at ARRy = -1.27 rad, against 0.03-0.12 on the
diagonal), and a servo at its torque limit, its damping no longer implicit, swung it from limit
to limit each physics step (+-63 rad/s) until the step diverged: 311 bad-acceleration resets in
the first 81,600 steps of PPO on dmanus-crackerbox at the UR5's stiffness, its limits 10x (a
wrist curriculum's start).

The TCDM profile keeps TCDM's unlimited wrist; ``compile --fidelity tcdm --wrist-arm ARM`` gives
TCDM's model with these limits on its wrist servos (a variant for training within an arm's limits,
its own build key; parity holds for the default only).

A hand with a wrist of its own (joints between the mount and the palm: Adroit's, D'Hand's) keeps
those servos as its model has them (``hand_wrist_joints`` finds them). Limited to the same arm's
``torque`` in memory (bench/bench_penetration.py's last variant; no published rating of D'Hand's is
on record, so that cap would be a bound, not a rating), D'Hand's (kp 1600, damping 100 N m s/rad, as TCDM's) no longer lever the palm into the
table (18.6 -> 5.0 mm, bench/bench_penetration.py; 0 of the 56 compiler bundles past 10 mm), but
at 10.3 N m against that damping they turn at most ~0.1 rad/s and the approach planner fails on
every D'Hand task (docs/playback.md).

Without limits (``wrist_arm = "none"``, TCDM's own model, bundles of schema 6 and older) a wrist
hinge servo reaches 236-280 N m under exploring actions and levers the palm 62-64 mm into the
table (bench/bench_penetration.py).

The compiler profile's default is that unlimited wrist, the one PGDM trained on and Table 4 is held
against. Within an arm's limits PGDM's first policy (its warm start plus noise of std 0.2) lifts
the object by chance rarely or never, where on TCDM's wrist it does: duck-lift on 0.0 % of its
steps with the Franka's limits (bundle schema 12; from schema 13 the Panda is refused under
Adroit's hand and forearm, above) against 7.0 % without (TCDM's own env: 7.6 %), onto D'Hand 1.8 %
against 10.9 %, dmanus-crackerbox 1.1 % against 13.4 % (13.3 %); lifting either limit alone, the
force and torque or the targets' rate, leaves duck-lift at 0.0 % (bench/bench_explore.py). PPO then never finds the lift bonus: compiled within the Franka's
limits duck-lift keeps the hold action's score over 2M steps on D'Hand and lifts nothing in 0.5M on
Adroit, where on the unlimited wrist it reaches 90 % of Table 4 in 0.50M steps (bench_learn,
docs/learning.md). ``--wrist-arm franka|ur5`` compiles a task within an arm's limits, for a policy
meant to be played back on it (``compile --retime`` keeps the reference within its speed).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from task_compiler.constants import ACCEL_SHARE, VELOCITY_SHARE

if TYPE_CHECKING:
    import mujoco


@dataclass(frozen=True)
class WristLimits:
    """The arm class a wrist stands for, and its servos' limits."""

    arm: str
    force: float  # N, each slide servo
    torque: float  # N m, each hinge servo
    source: str
    speed: float | None = None  # m/s, the arm's flange speed (None: unlimited)
    turn: float | None = None  # rad/s, the arm's flange turning rate
    share: float = VELOCITY_SHARE  # the share of them the wrist's targets may use (the arm's joints' share in playback)
    accel: float | None = None  # m/s^2, the arm's flange acceleration with the bundle's hand (``with_acceleration``; None: not limited)
    angular_accel: float | None = None  # rad/s^2, the same for a rotation
    accel_share: float = ACCEL_SHARE  # the share of them the wrist's targets may use

    def cap(self, slide: bool) -> float:
        """A wrist servo's limit: ``force`` for a slide, ``torque`` for a hinge."""
        return self.force if slide else self.torque

    def rates(self) -> tuple[float, float]:
        """The wrist targets' budget: (``share`` of ``speed`` [m/s], of ``turn`` [rad/s]), one
        budget for both (a translation at a fraction f of the first leaves 1 - f of the second)."""
        return self.share * self.speed, self.share * self.turn

    def to_dict(self) -> dict[str, Any]:
        return {
            "arm": self.arm,
            "force_n": self.force,
            "torque_nm": self.torque,
            "speed_m_s": self.speed,
            "turn_rad_s": self.turn,
            "velocity_share": self.share,
            "twist": "shared",
            "accel_m_s2": self.accel,
            "angular_accel_rad_s2": self.angular_accel,
            "accel_share": self.accel_share,
            "accel_from": _ACCEL_FROM,
            "source": self.source,
        }

    def with_acceleration(self, model: mujoco.MjModel, manifest: dict, where: Path | None = None) -> WristLimits:
        """These limits with the arm's flange accelerations carrying the hand of ``model`` (a
        bundle's compiled scene, ``manifest`` its robot table): ``playback/scene.flange_acceleration``
        (needs example-robot-data, the arm's URDF)."""
        from task_compiler.playback.scene import flange_acceleration

        a, w = flange_acceleration(self.arm, model, manifest, where)
        return replace(self, accel=round(a, 4), angular_accel=round(w, 4))


_ACCEL_FROM = (
    "the arm's joint torques (URDF effort less gravity) over its mass matrix with the bundle's hand, "
    "and its joints' acceleration limits where the maker gives them, at the ready posture, smallest over every direction"
)


_DERIVED = (
    "static flange wrench at the ready posture from the URDF's effort limits less gravity, smallest over the world axes; "
    "flange speed at the ready posture from the URDF's velocity limits, smallest over every direction (example-robot-data 6.0.0)"
)

#: by arm class (the arms of task-compiler playback); "none" leaves the wrist servos unlimited
WRIST_ARMS: dict[str, WristLimits] = {
    "franka": WristLimits("franka", 96.3, 10.3, f"Franka Panda: {_DERIVED}", speed=0.623, turn=2.465),
    "ur5": WristLimits("ur5", 275.5, 27.8, f"UR5: {_DERIVED}", speed=0.898, turn=2.578),
}


@dataclass(frozen=True)
class WristServo:
    """The wrist servos' stiffness as the arm's flange has it (``--wrist-servo arm``)."""

    arm: str
    kp_slide: float  # N/m, each slide servo
    kp_hinge: float  # N m/rad, each hinge servo
    flange_mass: float  # kg, each slide's armature: the arm's own inertia felt at its flange along one axis
    flange_inertia: float  # kg m^2, each hinge's armature: the same about one axis
    source: str

    targets: str = "ramp"  # how the servo targets move within a control step ("ramp": as an arm's controller interpolates its set-points)

    def to_dict(self) -> dict[str, Any]:
        return {
            "arm": self.arm,
            "kp_slide_n_m": self.kp_slide,
            "kp_hinge_nm_rad": self.kp_hinge,
            "flange_mass_kg": self.flange_mass,
            "flange_inertia_kg_m2": self.flange_inertia,
            "targets": self.targets,
            "source": self.source,
        }


_STIFFNESS = "flange stiffness at the ready posture from the arm's joint servo stiffness (playback/arms.ArmSpec.kp), softest world axis with the other directions free"
_INERTIA = "flange inertia at the ready posture, 1 / (J M^-1 J^T)_ii, the lightest world axis and rotation, the joints' armature included (playback/arms.ArmSpec)"
WRIST_SERVOS: dict[str, WristServo] = {
    "franka": WristServo("franka", 8038.0, 810.8, 3.47, 0.0901, f"Franka Panda: {_STIFFNESS} (libfranka setDefaultBehavior); {_INERTIA} (example-robot-data 6.0.0, MuJoCo Menagerie panda.xml)"),
    "ur5": WristServo("ur5", 3922.0, 333.3, 3.925, 0.1084, f"UR5: {_STIFFNESS} (MuJoCo Menagerie ur5e.xml); {_INERTIA} (example-robot-data 6.0.0, MuJoCo Menagerie ur5e.xml)"),
}
WRIST_SERVO_CHOICES = ("model", "arm")
#: the largest sqrt(kp / M_ii) x timestep an arm-stiff wrist joint may have (implicitfast: explicit spring, implicit damping)
STABLE_OMEGA_DT = 1.0

DEFAULT_WRIST_ARM = "none"  # TCDM's wrist, as PGDM trained on it: the arms' limits keep PGDM's first policy from lifting (above)
WRIST_ARM_CHOICES = (*WRIST_ARMS, "none")


def check_wrist_arm(arm: object, where: Path | None, asked: str = "wrist_arm") -> str:
    """``arm`` if it names an arm class (or "none"), else a one-line error naming ``where`` and the choices."""
    from task_compiler.errors import TaskFileError

    if arm not in WRIST_ARM_CHOICES:
        raise TaskFileError(f"{asked} {arm!r} unknown", where=where, fix=f"use one of {', '.join(WRIST_ARM_CHOICES)}")
    return str(arm)


def check_wrist_servo(value: object, arm: str, where: Path | None, asked: str = "wrist_servo") -> str:
    """``value`` if it is a servo choice that the wrist's arm allows, else a one-line error."""
    from task_compiler.errors import TaskFileError

    if value not in WRIST_SERVO_CHOICES:
        raise TaskFileError(f"{asked} {value!r} unknown", where=where, fix=f"use one of {', '.join(WRIST_SERVO_CHOICES)}")
    if value == "arm" and arm == "none":
        why = f"{asked} arm takes the stiffness of the arm the wrist stands for; wrist_arm is none"
        raise TaskFileError(why, where=where, fix="give the wrist an arm (--wrist-arm franka or ur5), or drop the arm servo")
    return str(value)


def wrist_servo(arm: str, servo: str) -> WristServo | None:
    """The arm's wrist servo gains where ``servo`` is "arm"; None keeps the model's."""
    return WRIST_SERVOS[arm] if servo == "arm" and arm != "none" else None


def stiffen_wrist(spec: mujoco.MjSpec, wrist_joints: Iterable[str], servo: WristServo | None, where: Path | None = None) -> None:
    """Give the position servos of the wrist joints (by name) in ``spec`` the arm's stiffness and
    critical damping on the actuator for what each joint carries (``WristServo``; the joint's own
    damping 0; None: the model's kept), and each joint at least the arm's own inertia at its flange
    as its armature. The model must integrate with implicitfast (an actuator's damping is explicit under
    Euler); a joint too light for the stiffness at its timestep is refused."""
    import mujoco

    from task_compiler.errors import BundleError

    if servo is None:
        return
    wrist = list(wrist_joints)
    if spec.option.integrator != mujoco.mjtIntegrator.mjINT_IMPLICITFAST:
        name = mujoco.mjtIntegrator(spec.option.integrator).name
        why = f"an arm-stiff wrist's damping needs the implicitfast integrator; the model steps with {name}"
        raise BundleError(why, where=where, fix="set the model's integrator to implicitfast, or keep the model's wrist servo (--wrist-servo model)")
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    M = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, M)
    bound = STABLE_OMEGA_DT
    for act in spec.actuators:
        if act.target not in wrist:
            continue
        jt = spec.joint(act.target)
        kp = servo.kp_slide if jt.type == mujoco.mjtJoint.mjJNT_SLIDE else servo.kp_hinge
        dof = int(model.jnt_dofadr[model.joint(act.target).id])
        slide = jt.type == mujoco.mjtJoint.mjJNT_SLIDE
        armature = max(float(model.dof_armature[dof]), servo.flange_mass if slide else servo.flange_inertia)  # the arm moves with the hand
        jt.armature = armature
        inertia = float(M[dof, dof] + armature)
        omega_dt = float(np.sqrt(kp / inertia) * model.opt.timestep)
        if omega_dt > bound:
            raise BundleError(
                f"wrist joint {act.target} carries {inertia:.3g} (kg or kg m^2): at the {servo.arm}'s stiffness {kp:g} its servo rings at {omega_dt:.2f} rad per physics step (at most {bound:g})",
                where=where,
                fix="keep the model's wrist servo (--wrist-servo model), or shorten the control timestep",
            )
        kv = 2.0 * float(np.sqrt(kp * inertia))
        act.gainprm[0] = kp
        act.biasprm[1] = -kp
        act.biasprm[2] = -kv
        jt.damping = [0.0, 0.0, 0.0]  # MuJoCo 4: linear, then higher-order terms; the servo's damping is the actuator's


def servo_record(model: mujoco.MjModel, wrist_joints: Iterable[str]) -> dict[str, dict[str, float]]:
    """Each wrist joint's servo stiffness and damping (the actuator's kv) and the joint's armature
    in a compiled model (the manifest's ``robot.wrist_servo.joints``)."""
    import mujoco

    out = {}
    for name in wrist_joints:
        j = model.joint(name).id
        act = next(a for a in range(model.nu) if model.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT and model.actuator_trnid[a, 0] == j)
        out[name] = {"kp": float(model.actuator_gainprm[act, 0]), "kv": round(float(-model.actuator_biasprm[act, 2]), 6), "armature": float(model.dof_armature[model.jnt_dofadr[j]])}
    return out


def wrist_limits(arm: str) -> WristLimits | None:
    """The limits of one arm class; None for "none"."""
    return None if arm == "none" else WRIST_ARMS[arm]


def hand_wrist_joints(model: mujoco.MjModel, wrist_joints: Iterable[str], tip_geoms: Iterable[str]) -> list[str]:
    """The hand's own wrist in a compiled model: the joints of the bodies from the palm (the deepest
    body every fingertip geom hangs from) up to the mount, the 6 mount joints left out."""
    from task_compiler.mjutil import palm_body

    mount = set(wrist_joints)
    b = palm_body(model, [int(model.geom_bodyid[model.geom(g).id]) for g in tip_geoms])
    found: list[str] = []
    while b > 0:
        names = [model.joint(j).name for j in range(model.body_jntadr[b], model.body_jntadr[b] + model.body_jntnum[b])]
        if mount & set(names):
            break
        found = names + found
        b = int(model.body_parentid[b])
    return found


def limit_wrist(spec: mujoco.MjSpec, wrist_joints: Iterable[str], limits: WristLimits | None) -> None:
    """Force-limit the actuators driving the wrist joints (by name) in ``spec`` (a tighter limit the
    model already has is kept)."""
    import mujoco

    if limits is None:
        return
    wrist = set(wrist_joints)
    for act in spec.actuators:
        if act.target not in wrist:
            continue
        cap = limits.cap(spec.joint(act.target).type == mujoco.mjtJoint.mjJNT_SLIDE)
        lo, hi = float(act.forcerange[0]), float(act.forcerange[1])
        limited = act.forcelimited == mujoco.mjtLimited.mjLIMITED_TRUE or (act.forcelimited == mujoco.mjtLimited.mjLIMITED_AUTO and lo < hi)
        if limited:
            act.forcerange = [max(lo, -cap), min(hi, cap)]
        else:
            act.forcerange = [-cap, cap]
        act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
