"""The composed scene: the bundle's table and object, an arm from its URDF, and the bundle's hand
at the arm's flange in place of the 6-dof wrist.

The hand's root body is the one that carries the bundle's six wrist joints (3 slides and 3
hinges, TCDM's "free base"). Those joints and their servos are removed and the body, with every
finger, servo, tendon and equality under it, is attached at the flange (``MjSpec`` attach, its
names under ``hand/``). The axial mount puts the hand's first body with geometry (Adroit's
forearm, D'Manus's stand, a URDF hand's palm) at the flange, turned so that the direction from it
to the fingertips at rest runs along the flange's z axis (``mount_transform``): a hand bolted on
axially. The palm-back mount bolts the flange to the back of the palm, the palm's normal along
the flange's z (``palm_back_transform``), as LEAP and Allegro hands are mounted. Both are
measured from the hand's own model (``hand_mount``).

The arm gets position servos with the real arm's stiffness, damping and torque limits
(``arms.ArmSpec``), its joints the real rotor inertia. Gravity is compensated on the arm's joints
(every arm controller does; Franka's and UR's do it inside), and on the hand's where the bundle's
control does. The scene integrates with implicitfast: the arm's stiff servos are not a parity
target, and Euler's explicit damping is unstable at their gains.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from task_compiler.errors import BundleError, TaskCompilerError
from task_compiler.mjutil import is_under
from task_compiler.playback.arms import ArmSpec, arm_mjspec, arm_spec

ARM_PREFIX = "arm/"
HAND_PREFIX = "hand/"  # the bundle's names under the flange (its meshes are still the scene's too)
MOUNT_SITE = "hand_mount"
#: the spacer between flange and hand: a solid aluminium cylinder (2700 kg/m^3) 60 mm across,
#: covering the bolt circles of both arms' flanges (the Panda's ISO 9409-1-31.5, the UR5's
#: ISO 9409-1-50); the lengths ``playback`` tries are ``constants.ADAPTER_LENGTHS``
ADAPTER_BODY = "adapter"
ADAPTER_RADIUS = 0.03
ADAPTER_DENSITY = 2700.0


@dataclass(frozen=True)
class Base:
    """The arm's base on the world: position [m] and yaw about z [rad]."""

    x: float
    y: float
    z: float
    yaw: float

    def matrix(self) -> np.ndarray:
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        T = np.eye(4)
        T[:3, :3] = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
        T[:3, 3] = [self.x, self.y, self.z]
        return T

    def quat(self) -> np.ndarray:
        return np.array([np.cos(self.yaw / 2), 0.0, 0.0, np.sin(self.yaw / 2)])

    @classmethod
    def parse(cls, text: str) -> Base:
        parts = text.split(",")
        if len(parts) != 4:
            raise ValueError(f"--base {text!r}: give X,Y,Z,YAW (metres, radians)")
        return cls(*(float(p) for p in parts))

    def as_list(self) -> list[float]:
        return [self.x, self.y, self.z, self.yaw]


@dataclass
class HandRoot:
    """Where the hand hangs in the bundle: its root body, the wrist joints and servos on it."""

    body: str
    wrist_joints: tuple[str, ...]
    wrist_actuators: tuple[int, ...]  # bundle actuator indices of the wrist servos, in joint order
    hand_actuators: tuple[int, ...]  # the others (the fingers), in bundle order


def hand_root(model: mujoco.MjModel, manifest: dict, where: Path | None = None) -> HandRoot:
    """The bundle's root body of the hand (the six wrist joints on one body, each a position servo)."""
    wrist = tuple(manifest["robot"]["joints"][:6])
    bodies = {int(model.jnt_bodyid[model.joint(j).id]) for j in wrist}
    if len(bodies) != 1:
        raise BundleError("the hand's six wrist joints are not on one body", where=where, fix="playback needs a bundle whose robot has TCDM's free base (3 slides and 3 hinges on its root body)")
    jids = [model.joint(j).id for j in wrist]
    acts = []
    for jid in jids:
        found = [a for a in range(model.nu) if model.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT and model.actuator_trnid[a, 0] == jid]
        if len(found) != 1:
            raise BundleError(f"wrist joint {model.joint(jid).name} has {len(found)} servos", where=where, fix="playback needs one position servo per wrist joint")
        a = found[0]
        if not (model.actuator_gainprm[a, 0] > 0 and np.isclose(model.actuator_biasprm[a, 1], -model.actuator_gainprm[a, 0])):
            raise BundleError(f"wrist servo {model.actuator(a).name} is not a position servo", where=where, fix="playback reads wrist targets as joint positions")
        acts.append(a)
    others = tuple(a for a in range(model.nu) if a not in acts)
    return HandRoot(model.body(bodies.pop()).name, wrist, tuple(acts), others)


def root_pose_from_wrist(model: mujoco.MjModel, data: mujoco.MjData, root_id: int, wrist_qpos_adr: np.ndarray, q_wrist: np.ndarray) -> np.ndarray:
    """The root body's world pose (4x4) with the wrist joints at ``q_wrist`` (forward kinematics
    on a scratch ``data``; the wrist joints alone move it)."""
    data.qpos[wrist_qpos_adr] = q_wrist
    mujoco.mj_kinematics(model, data)
    T = np.eye(4)
    T[:3, :3] = data.xmat[root_id].reshape(3, 3)
    T[:3, 3] = data.xpos[root_id]
    return T


def hand_base(model: mujoco.MjModel, root_id: int) -> int:
    """The hand's first body with geometry: the root body itself (Adroit's forearm, D'Manus's
    stand), else its first descendant that has geoms (a URDF hand's palm, below our wrist's mount)."""
    queue = [root_id]
    while queue:
        b = queue.pop(0)
        if model.body_geomnum[b] > 0:
            return b
        queue += [c for c in range(model.nbody) if model.body_parentid[c] == b and c != b]
    return root_id


def hand_mount(model: mujoco.MjModel, manifest: dict, root_id: int, kind: str = "axial") -> np.ndarray:
    """The root body's frame in the flange's frame (4x4) for a mount ``kind`` (``constants.MOUNTS``)."""
    from task_compiler.constants import MOUNTS

    tips = [model.site(v[0]).id for v in manifest["robot"]["fingertips"].values()]
    if kind == "axial":
        return mount_transform(model, root_id, tips)
    if kind == "palm-back":
        return palm_back_transform(model, root_id, tips, _object_at_pregrasp(model, manifest, root_id))
    raise TaskCompilerError(f"mount '{kind}' unknown", fix=f"known: {', '.join(MOUNTS)}")


def mount_transform(model: mujoco.MjModel, root_id: int, tip_sites: list[int]) -> np.ndarray:
    """The axial mount: the hand's first body with geometry (``hand_base``) at the flange, the
    direction from it to the fingertips' mean (at the model's rest pose) along the flange's z."""
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    R = data.xmat[root_id].reshape(3, 3)
    base = hand_base(model, root_id)
    p_base = R.T @ (data.xpos[base] - data.xpos[root_id])  # in the root frame
    tips = np.mean([data.site_xpos[s] for s in tip_sites], axis=0)
    a = R.T @ (tips - data.xpos[base])
    a /= np.linalg.norm(a)
    # the rotation taking the root frame's a onto z: the root frame expressed in the flange frame
    z = np.array([0.0, 0.0, 1.0])
    v, c = np.cross(a, z), float(a @ z)
    if np.linalg.norm(v) < 1e-9:
        Rm = np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    else:
        vx = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
        Rm = np.eye(3) + vx + vx @ vx * (1.0 / (1.0 + c))
    T = np.eye(4)
    T[:3, :3] = Rm
    T[:3, 3] = -Rm @ p_base
    return T


def palm_back_transform(model: mujoco.MjModel, root_id: int, tip_sites: list[int], toward: np.ndarray) -> np.ndarray:
    """The palm-back mount: the flange on the back of the palm (the hand's first body with
    geometry), its z along the palm's normal and its x along the fingers.

    The palm's normal is the axis along which its geometry is thinnest (the smallest principal
    axis of its geoms' points), turned toward ``toward`` (the object at the pre-grasp, in the root
    frame: a hand closes on the palm's front). The flange sits on the palm's back face under the
    centre of those points; the fingers' direction (palm to the fingertips' mean, at rest) is
    the flange's x, made normal to z."""
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    R, p = data.xmat[root_id].reshape(3, 3), data.xpos[root_id]
    palm = hand_base(model, root_id)
    pts = R.T @ (_body_points(model, data, palm) - p).T  # (3, n) in the root frame
    centre = pts.mean(axis=1)
    _, vecs = np.linalg.eigh(np.cov(pts))
    n = vecs[:, 0]  # the thinnest direction
    if n @ (toward - centre) < 0:
        n = -n
    tips = R.T @ (np.mean([data.site_xpos[s] for s in tip_sites], axis=0) - p)
    x = (tips - centre) - n * float(n @ (tips - centre))
    x /= np.linalg.norm(x)
    Rm = np.vstack([x, np.cross(n, x), n])  # rows: the flange's axes in the root frame
    back = centre + n * float(np.min(n @ (pts - centre[:, None])))
    T = np.eye(4)
    T[:3, :3] = Rm
    T[:3, 3] = -Rm @ back
    return T


def _body_points(model: mujoco.MjModel, data: mujoco.MjData, body: int) -> np.ndarray:
    """(n, 3) world points on a body's geoms: a mesh's vertices, a primitive's bounding-box corners."""
    out = []
    corners = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)], dtype=float)
    for g in range(model.ngeom):
        if model.geom_bodyid[g] != body:
            continue
        Rg, pg = data.geom_xmat[g].reshape(3, 3), data.geom_xpos[g]
        mid = int(model.geom_dataid[g])
        if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH and mid >= 0:
            local = model.mesh_vert[model.mesh_vertadr[mid] : model.mesh_vertadr[mid] + model.mesh_vertnum[mid]]
        else:
            local = corners * model.geom_aabb[g, 3:] + model.geom_aabb[g, :3]
        out.append(local @ Rg.T + pg)
    return np.concatenate(out)


def _object_at_pregrasp(model: mujoco.MjModel, manifest: dict, root_id: int) -> np.ndarray:
    """The tracked object's position in the hand root's frame at the pre-grasp (the scene's key)."""
    from task_compiler.bundle.index import SceneIndex

    ix = SceneIndex.of(model, manifest)
    data = mujoco.MjData(model)
    if ix.pregrasp_key is not None:
        mujoco.mj_resetDataKeyframe(model, data, ix.pregrasp_key)
    mujoco.mj_kinematics(model, data)
    R = data.xmat[root_id].reshape(3, 3)
    return R.T @ (data.xpos[ix.object_body] - data.xpos[root_id])


def _mat_quat(R: np.ndarray) -> np.ndarray:
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R).reshape(9))
    return q


def hand_load(model: mujoco.MjModel, root_id: int) -> tuple[float, np.ndarray, np.ndarray]:
    """The hand's mass [kg], centre of mass and inertia about it [kg m^2, 3 x 3], both in its
    root body's frame, at the model's rest."""
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    mujoco.mj_comPos(model, data)
    R, p = data.xmat[root_id].reshape(3, 3), data.xpos[root_id]
    com = data.subtree_com[root_id]
    inertia = np.zeros((3, 3))
    for b in range(model.nbody):
        if not is_under(model, b, root_id):
            continue
        Rb, r = data.ximat[b].reshape(3, 3), data.xipos[b] - com
        inertia += Rb @ np.diag(model.body_inertia[b]) @ Rb.T + model.body_mass[b] * (r @ r * np.eye(3) - np.outer(r, r))
    return float(model.body_subtreemass[root_id]), R.T @ (com - p), R.T @ inertia @ R


def with_adapter(mount: np.ndarray, length: float) -> np.ndarray:
    """The hand's mount moved ``length`` along the flange's z: bolted on a spacer that long."""
    T = mount.copy()
    T[2, 3] += length
    return T


def add_adapter(flange, length: float, prefix: str = ""):
    """The spacer as a body on the flange (its own mass and inertia, from its geom); returns the
    body the hand is bolted to (the flange itself where ``length`` is 0)."""
    if length <= 0:
        return flange
    body = flange.add_body(name=prefix + ADAPTER_BODY)
    body.add_geom(type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[ADAPTER_RADIUS, length / 2, 0.0], pos=[0.0, 0.0, length / 2], density=ADAPTER_DENSITY, rgba=[0.6, 0.6, 0.65, 1.0])
    return body


def arm_ik_model(arm: ArmSpec, mount: np.ndarray, load: tuple[float, np.ndarray, np.ndarray] | None = None, adapter: float = 0.0) -> mujoco.MjModel:
    """The arm alone, its base at the origin, with a site where the hand's root body sits and,
    given ``load`` (``hand_load``), the hand there as one rigid body of its mass and inertia (for
    the torques that hold it up and move it); ``mount`` is the hand's place on the flange
    (``with_adapter`` for a spacer of ``adapter`` m, whose body is added). Its contacts are off:
    the model is for kinematics and torques (``ik.torque_demand``'s inverse dynamics), and the
    composed scene, which holds what the arm could touch, counts contacts (``arm_contacts``); on,
    the hulls of the Panda's link5 and link7, 5.2 mm into each other at some postures, added
    their contact force to the torques (22.9x the limits along a track that takes 1.02x)."""
    s = arm_mjspec(arm.name)
    s.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
    fl = s.body(arm.flange)
    add_adapter(fl, adapter)
    fl.add_site(name=MOUNT_SITE, pos=mount[:3, 3], quat=_mat_quat(mount[:3, :3]))
    if load is not None and load[0] > 0:
        R = mount[:3, :3]
        moments, axes = np.linalg.eigh(R @ load[2] @ R.T)  # principal axes in the flange frame
        if np.linalg.det(axes) < 0:
            axes[:, 0] *= -1.0
        fl.add_body(name="hand_load", pos=R @ load[1] + mount[:3, 3], mass=load[0], inertia=np.maximum(moments, 1e-6), quat=_mat_quat(axes))
    return s.compile()


def carrying(arm: ArmSpec, model: mujoco.MjModel, manifest: dict, where: Path | None = None) -> mujoco.MjModel:
    """``arm_ik_model`` with the hand of a bundle's compiled ``model`` on the flange itself, as
    the bundle's robot mounts it (``hand_mount``), rigid (``hand_load``)."""
    root = model.body(hand_root(model, manifest, where).body).id
    return arm_ik_model(arm, hand_mount(model, manifest, root, manifest["robot"].get("mount", "axial")), hand_load(model, root))


def at_posture(m: mujoco.MjModel, arm: ArmSpec, q) -> tuple[mujoco.MjData, np.ndarray]:
    """The IK model ``m`` at rest at the joint angles ``q``, and the 6 x n Jacobian (translation,
    rotation) of the hand's root there (``MOUNT_SITE``)."""
    d = mujoco.MjData(m)
    n = len(arm.joints)
    d.qpos[:n] = q
    mujoco.mj_forward(m, d)
    jp, jr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
    mujoco.mj_jacSite(m, d, jp, jr, m.site(MOUNT_SITE).id)
    return d, np.vstack([jp, jr])[:, :n]


def flange_acceleration(arm_name: str, model: mujoco.MjModel, manifest: dict, where: Path | None = None) -> tuple[float, float]:
    """The arm's largest flange accelerations carrying the bundle's hand (translation [m/s^2],
    rotation [rad/s^2]) at its ready posture (``ArmSpec.ready``), the hand on the flange itself as
    the bundle's robot mounts it (``hand_mount``), rigid (``hand_load``). From rest a flange
    acceleration alpha (6: linear, angular) needs the joint accelerations J^+ alpha and the torques
    tau = M J^+ alpha (M the arm's mass matrix with the hand, its joints' armature included), which
    must stay within each joint's effort less the torque that holds the arm and hand up there.
    Along a unit direction e the largest |alpha| is min_j room_j / |(M J^+ e)_j|, and over every
    direction min_j room_j / |row j| (a row's own direction is the worst for that joint): for a
    translation the rows of M J^+'s first three columns, for a rotation its last three. Where the
    maker limits the joints' accelerations (``ArmSpec.acceleration``: the Panda's) the same holds
    of J^+ alpha against them, and the smaller of the two is kept (the Panda with D'Manus: 2.33
    m/s^2 from panda_joint2's 7.5 rad/s^2 against 5.44 from its torques)."""
    arm = arm_spec(arm_name)
    root = model.body(hand_root(model, manifest, where).body).id
    m = carrying(arm, model, manifest, where)
    d, J = at_posture(m, arm, arm.ready)
    n = len(arm.joints)
    M = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, M)
    A = M[:n, :n] @ np.linalg.pinv(J)
    room = np.array(arm.effort) - np.abs(d.qfrc_bias[:n])
    if np.any(room <= 0):
        j = int(np.argmin(room))
        hand = f"this {manifest['robot']['name']} hand ({hand_load(model, root)[0]:.2f} kg)"
        why = f"the {arm.name} cannot hold {hand} at its ready posture: {arm.joints[j]} needs {abs(d.qfrc_bias[j]):.1f} of its {arm.effort[j]:g} N m"
        raise BundleError(why, where=where, fix="compile for a stronger arm (--wrist-arm ur5), or the wrist unlimited (--wrist-arm none)")
    lin, ang = np.min(room / np.linalg.norm(A[:, :3], axis=1)), np.min(room / np.linalg.norm(A[:, 3:], axis=1))
    if arm.acceleration is not None:
        P, acc = np.linalg.pinv(J), np.array(arm.acceleration)
        lin, ang = min(lin, np.min(acc / np.linalg.norm(P[:, :3], axis=1))), min(ang, np.min(acc / np.linalg.norm(P[:, 3:], axis=1)))
    return float(lin), float(ang)


@dataclass
class Composed:
    model: mujoco.MjModel
    arm: ArmSpec
    base: Base
    arm_qpos: np.ndarray  # qpos addresses of the arm joints
    arm_dof: np.ndarray
    arm_act: np.ndarray  # actuator ids of the arm servos
    hand_act: np.ndarray  # composed actuator id of each bundle finger actuator (HandRoot.hand_actuators order)
    root_body: int
    compensated: np.ndarray  # dof addresses under gravity compensation
    mount: np.ndarray
    xml: str
    adapter: float = 0.0  # the spacer's length between flange and hand [m]
    mount_kind: str = "axial"  # how the hand is bolted on (constants.MOUNTS)


def compose(bundle, arm_name: str, base: Base, adapter: float = 0.0, mount: str = "axial") -> Composed:
    """The composed scene for ``bundle`` (a read Bundle) with ``arm_name`` at ``base``, the hand
    mounted ``mount`` (``constants.MOUNTS``) on a spacer ``adapter`` m long (0: on the flange itself)."""
    arm = arm_spec(arm_name)
    scene_xml = bundle.scene_path
    m0 = mujoco.MjModel.from_xml_path(str(scene_xml))
    manifest = bundle.manifest
    hr = hand_root(m0, manifest, bundle.path)
    mount_kind, mount = mount, with_adapter(hand_mount(m0, manifest, m0.body(hr.body).id, mount), adapter)
    bolted = sorted({hr.body, m0.body(hand_base(m0, m0.body(hr.body).id)).name})  # the bodies at the flange
    finger_names = [m0.actuator(a).name for a in hr.hand_actuators]

    from task_compiler.robots.mjcf import absolutize_assets

    scene = mujoco.MjSpec.from_file(str(scene_xml))
    src = mujoco.MjSpec.from_file(str(scene_xml))
    for sp in (scene, src):  # the written scene.xml names the bundle's meshes by their absolute paths
        absolutize_assets(sp, scene_xml.parent)
    for k in list(src.keys):
        src.delete(k)
    wrist_names = set(hr.wrist_joints)
    for a in list(src.actuators):
        if a.target in wrist_names:
            src.delete(a)
    for j in list(src.joints):
        if j.name in wrist_names:
            src.delete(j)
    root = scene.body(hr.body)
    parent = root.parent
    in_hand = _subtree_names(scene, root)
    for k in list(scene.keys):
        scene.delete(k)
    for group in (scene.actuators, scene.tendons, scene.equalities, scene.excludes, scene.sensors):
        for el in list(group):
            if _refers(el, in_hand):
                scene.delete(el)
    scene.delete(root)

    arm_s = arm_mjspec(arm.name)
    base_frame = parent.add_frame(pos=[base.x, base.y, base.z], quat=base.quat())
    base_frame.attach_body(arm_s.body(arm.base), ARM_PREFIX, "")
    flange = scene.body(ARM_PREFIX + arm.flange)
    flange.add_site(name=MOUNT_SITE, pos=mount[:3, 3], quat=_mat_quat(mount[:3, :3]))
    spacer = add_adapter(flange, adapter, ARM_PREFIX)
    mount_frame = spacer.add_frame(pos=mount[:3, 3], quat=_mat_quat(mount[:3, :3]))
    hand = src.body(hr.body)
    hand.pos, hand.quat = [0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0]  # its place on the wrist's mount: now the flange's
    mount_frame.attach_body(hand, HAND_PREFIX, "")
    # the flange's last two links never touch the hand's bodies bolted to them (its root and its
    # first body with geometry); links two apart on the
    # chain never touch each other either, but MuJoCo collides their meshes' convex hulls, and
    # the Panda's link5 hull covers link7 (Menagerie decomposes link5 for this reason)
    chain = [flange]
    while chain[-1].parent.name.startswith(ARM_PREFIX):
        chain.append(chain[-1].parent)
    if spacer is not flange:  # the spacer is the chain's last link (its parent, the flange, never collides with it)
        chain.insert(0, spacer)
    for ln in chain[:2]:
        for hb in bolted:
            scene.add_exclude(bodyname1=ln.name, bodyname2=HAND_PREFIX + hb)
    for a, b in zip(chain, chain[2:]):
        scene.add_exclude(bodyname1=a.name, bodyname2=b.name)
    scene.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    for j, kp, eff in zip(arm.joints, arm.kp, arm.effort):
        jn = ARM_PREFIX + j
        a = scene.add_actuator(name=f"{ARM_PREFIX}A_{j}", target=jn, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        a.gaintype, a.biastype = mujoco.mjtGain.mjGAIN_FIXED, mujoco.mjtBias.mjBIAS_AFFINE
        a.gainprm[0] = kp
        a.biasprm[:3] = [0.0, -kp, 0.0]
        a.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        a.forcerange = [-eff, eff]
        a.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE  # the target carries the fed-forward velocity (replay.py)
    model = scene.compile()

    arm_jid = [model.joint(ARM_PREFIX + j).id for j in arm.joints]
    arm_qpos = np.array([model.jnt_qposadr[j] for j in arm_jid])
    arm_dof = np.array([model.jnt_dofadr[j] for j in arm_jid])
    arm_act = np.array([model.actuator(f"{ARM_PREFIX}A_{j}").id for j in arm.joints])
    # servo damping: the arm's, or critical at the ready posture (2 sqrt(kp M_ii))
    if arm.kv is not None:
        kv = np.array(arm.kv)
    else:
        d = mujoco.MjData(model)
        d.qpos[arm_qpos] = arm.ready
        mujoco.mj_forward(model, d)
        M = np.zeros((model.nv, model.nv))
        mujoco.mj_fullM(model, d, M)
        kv = 2.0 * np.sqrt(np.array(arm.kp) * M[arm_dof, arm_dof])
    model.actuator_biasprm[arm_act, 2] = -kv
    hand_act = np.array([model.actuator(HAND_PREFIX + n).id for n in finger_names])
    root_id = model.body(HAND_PREFIX + hr.body).id
    hand_dofs = [d for d in range(model.nv) if is_under(model, int(model.dof_bodyid[d]), root_id)]
    gc = manifest["control"].get("gravity_compensation")
    comp = list(arm_dof) + (hand_dofs if isinstance(gc, dict) and gc.get("kind") == "qfrc_bias" else [])
    return Composed(model, arm, base, arm_qpos, arm_dof, arm_act, hand_act, root_id, np.array(sorted(comp), dtype=int), mount, scene.to_xml(), adapter, mount_kind)


def _subtree_names(spec: mujoco.MjSpec, root) -> set[str]:
    """Names of the bodies, joints, geoms and sites under ``root`` (itself included)."""
    names, stack = set(), [root]
    while stack:
        b = stack.pop()
        names.add(b.name)
        for kind in (mujoco.mjtObj.mjOBJ_JOINT, mujoco.mjtObj.mjOBJ_GEOM, mujoco.mjtObj.mjOBJ_SITE):
            names.update(e.name for e in b.find_all(kind))
        stack.extend(b.bodies)
    names.discard("")
    return names


def _refers(el, names: set[str]) -> bool:
    """Whether an actuator, tendon, equality, exclude or sensor names something in ``names``."""
    for attr in ("target", "name1", "name2", "bodyname1", "bodyname2", "objname", "refname"):
        v = getattr(el, attr, None)
        if isinstance(v, str) and v in names:
            return True
    wraps = getattr(el, "path", None)
    if wraps is not None:  # a tendon: its joints or sites
        try:
            return any(getattr(w, "target", None) in names for w in wraps)
        except TypeError:
            return False
    return False


def arm_contacts(c: Composed, states: np.ndarray | None = None):
    """A function (base, postures) -> how many of the postures put an arm link into the table,
    the hand or the object (a penetrating contact), with the arm's base moved to ``base`` on
    ``c``'s own model. ``states``: the rest of the scene in the composed scene's qpos, one row
    per posture (the fingers and the object where the rollout had them at that frame; the last
    row stands for any posture after it), or one row for all; None: the model's qpos0."""
    m = c.model
    link0 = m.body(ARM_PREFIX + c.arm.base).id
    arm_bodies = {b for b in range(m.nbody) if m.body(b).name.startswith(ARM_PREFIX)}
    d = mujoco.MjData(m)
    rows = np.atleast_2d(m.qpos0 if states is None else states)

    def count(base: Base, postures: np.ndarray) -> int:
        m.body_pos[link0] = [base.x, base.y, base.z]
        m.body_quat[link0] = base.quat()
        n = 0
        for k, q in enumerate(postures):
            d.qpos[:] = rows[min(k, len(rows) - 1)]
            d.qpos[c.arm_qpos] = q
            mujoco.mj_fwdPosition(m, d)
            for i in range(d.ncon):
                con = d.contact[i]
                b1, b2 = int(m.geom_bodyid[con.geom1]), int(m.geom_bodyid[con.geom2])
                if (b1 in arm_bodies) != (b2 in arm_bodies) and con.dist < 0:
                    n += 1
                    break
        return n

    return count
