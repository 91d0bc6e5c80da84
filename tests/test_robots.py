"""Robots: every model compiles, steps and is complete; ours match ROBEL/TCDM kinematics."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

from task_compiler.errors import RobotError
from task_compiler.robots import BUILTIN, get_robot
from task_compiler.sources.tcdm_data import shipped_root


def _originals(reference_dir: Path | None):
    out = []
    if reference_dir is None:
        return out
    for name in ("dhand", "dmanus"):
        base = reference_dir / "tcdm" / "envs" / "assets" / "robots" / name / "base.xml"
        if base.is_file():
            out.append((f"{name}-original", lambda n=name, b=base: get_robot(n, b)))
    return out


ROBOTS = [(n, lambda n=n: get_robot(n)) for n in BUILTIN] + _originals(shipped_root())


@pytest.mark.parametrize("name, make", ROBOTS, ids=[r[0] for r in ROBOTS])
def test_every_robot_is_complete_and_steps_cleanly(name, make):
    r = make()
    m = r.build().compile()
    assert [m.joint(i).name for i in range(m.njnt)] == list(r.joints), "spec joints = model joints, in order"
    assert r.wrist_joints == ("ARTx", "ARTy", "ARTz", "ARRx", "ARRy", "ARRz")
    # one position actuator per joint; ctrl ranges as TCDM's actuators.xml has them, within 0.3 of the
    # joint's range (TCDM aims the ARTz slide below its -0.1 joint limit, at -0.3; Adroit's fingers at 0..1.6 on 0..1.571),
    # and covering the joint's range but for TCDM's few mrad of rounding: a servo holds every position
    # the retargeter may choose (within the gate's HOLD_JOINT_DRIFT_MAX)
    assert sorted(m.actuator_trnid[:, 0]) == list(range(m.njnt))
    for i in range(m.nu):
        j = m.actuator_trnid[i, 0]
        lo, hi = m.actuator_ctrlrange[i]
        assert lo < hi and m.jnt_range[j][0] - 0.3 <= lo and hi <= m.jnt_range[j][1] + 0.3, m.actuator(i).name
        if not name.endswith("-original"):  # TCDM's own D'Hand and D'Manus aim ARTz at -0.3..0.5 on -0.1..0.7
            assert lo <= m.jnt_range[j][0] + 0.05 and hi >= m.jnt_range[j][1] - 0.05, f"{m.actuator(i).name} cannot hold its joint's whole range"
        assert m.actuator_biastype[i] == mujoco.mjtBias.mjBIAS_AFFINE
    assert m.actuator("A_ARTz").ctrlrange[0] == -0.3  # TCDM's lower end, on every hand
    for _name, kind, element in r.keypoints:
        getattr(m, kind)(element)
    for site, geom in r.fingertips.values():
        m.site(site), m.geom(geom)
    assert set(r.finger_map.values()) <= set(r.fingertips)
    assert m.body_gravcomp[m.body(r.root_body).id] == 1.0
    d = mujoco.MjData(m)
    rng = np.random.default_rng(0)
    mid, half = m.actuator_ctrlrange.mean(axis=1), np.diff(m.actuator_ctrlrange, axis=1)[:, 0] / 2
    for i in range(1000):
        if i % 50 == 0:
            d.ctrl[:] = mid + 0.2 * half * rng.uniform(-1, 1, m.nu)
        mujoco.mj_step(m, d)
    assert all(w.number == 0 for w in d.warning), [w.number for w in d.warning]


def _fk_errors(ours, theirs, pairs, n=1000, seed=0):
    do, dt = mujoco.MjData(ours), mujoco.MjData(theirs)
    rng = np.random.default_rng(seed)
    errs = {k: [] for k in pairs}
    for _ in range(n):
        for i in range(ours.njnt):
            name = ours.joint(i).name
            v = rng.uniform(*ours.jnt_range[i])
            do.qpos[ours.joint(name).qposadr[0]] = v
            dt.qpos[theirs.joint(name).qposadr[0]] = v
        mujoco.mj_kinematics(ours, do)
        mujoco.mj_kinematics(theirs, dt)
        for a, (kind, b) in pairs.items():
            errs[a].append(np.linalg.norm(do.site(a).xpos - getattr(dt, kind)(b).xpos))
    return {k: np.array(v) for k, v in errs.items()}


@pytest.mark.parametrize(
    "name, tips",
    [
        ("dhand", {"ff_tip": "ffdistal_point", "mf_tip": "mfdistal_point", "pf_tip": "pfdistal_point", "tf_tip": "tfdistal_point"}),
        ("dmanus", {"ff_tip": "ffdistal_point", "rf_tip": "rfdistal_point", "th_tip": "thdistal_point"}),
    ],
)
def test_our_robel_hands_match_the_originals(tcdm_tree, name, tips):
    """1000 random configurations, same joint values by name: fingertip positions of our model vs
    TCDM's original (its *distal_point markers). Median <= 1 mm, max <= 3 mm."""
    base = tcdm_tree / "tcdm" / "envs" / "assets" / "robots" / name / "base.xml"
    if not base.is_file():
        pytest.skip(f"TCDM {name} model absent at {base}")
    spec = mujoco.MjSpec.from_file(str(base))
    spec.compiler.degree = False  # TCDM's D'Hand omits angle="radian"; TCDM loads it into a radian scene
    theirs = spec.compile()
    ours = get_robot(name).build().compile()
    for i in range(ours.njnt):
        assert np.allclose(ours.jnt_range[i], theirs.joint(ours.joint(i).name).range)
        assert np.allclose(ours.jnt_axis[i], theirs.joint(ours.joint(i).name).axis)
    errs = _fk_errors(ours, theirs, {k: ("geom", v) for k, v in tips.items()})
    for k, e in errs.items():
        assert np.median(e) <= 0.001 and e.max() <= 0.003, (k, np.median(e), e.max())


def test_adroit_matches_tcdm_original(tcdm_tree):
    """Same joint values by name -> the same fingertip positions as TCDM's adroit base.xml."""
    base = tcdm_tree / "tcdm" / "envs" / "assets" / "robots" / "adroit" / "base.xml"
    if not base.is_file():
        pytest.skip(f"TCDM adroit model absent at {base}")
    theirs = mujoco.MjModel.from_xml_path(str(base))
    ours = get_robot("adroit").build().compile()
    errs = _fk_errors(ours, theirs, {t: ("site", t) for t in ("S_fftip", "S_mftip", "S_rftip", "S_lftip", "S_thtip")}, n=200, seed=1)
    assert max(e.max() for e in errs.values()) < 1e-6


def test_user_robot_spec(tmp_path):
    """A two-finger gripper described by a spec file: no code change."""
    (tmp_path / "pinch.xml").write_text("""
<mujoco model="pinch">
  <worldbody>
    <body name="mount" pos="0 -0.5 0.3">
      <inertial pos="0 0 0" mass="0.5" diaginertia="0.001 0.001 0.001"/>
      <joint name="ARTx" type="slide" axis="1 0 0" range="-0.3 0.3" damping="20"/>
      <joint name="ARTy" type="slide" axis="0 1 0" range="-0.3 0.3" damping="20"/>
      <joint name="ARTz" type="slide" axis="0 0 1" range="-0.3 0.3" damping="20"/>
      <joint name="ARRx" axis="1 0 0" range="-1.5 1.5" damping="20"/>
      <joint name="ARRy" axis="0 1 0" range="-1.5 1.5" damping="20"/>
      <joint name="ARRz" axis="0 0 1" range="-1.5 1.5" damping="20"/>
      <geom type="box" size="0.03 0.03 0.01" mass="0.2"/>
      <body name="left" pos="0.02 0 -0.01">
        <joint name="L" axis="0 1 0" range="0 1"/>
        <geom name="left_tip" type="capsule" fromto="0 0 0 0 0 -0.05" size="0.008" mass="0.02"/>
        <site name="left_tip" pos="0 0 -0.05"/>
      </body>
      <body name="right" pos="-0.02 0 -0.01">
        <joint name="R" axis="0 1 0" range="-1 0"/>
        <geom name="right_tip" type="capsule" fromto="0 0 0 0 0 -0.05" size="0.008" mass="0.02"/>
        <site name="right_tip" pos="0 0 -0.05"/>
      </body>
    </body>
  </worldbody>
</mujoco>""")
    (tmp_path / "pinch.toml").write_text("""
name = "pinch"
model = "pinch.xml"
root_body = "mount"
wrist_joints = ["ARTx", "ARTy", "ARTz", "ARRx", "ARRy", "ARRz"]
[fingertips]
th = ["left_tip", "left_tip"]
ff = ["right_tip", "right_tip"]
[finger_map]
thumb = "th"
index = "ff"
[actuators]
kp = 5.0
""")
    r = get_robot(str(tmp_path / "pinch.toml"))
    m = r.build().compile()
    assert r.name == "pinch" and r.finger_joints == ("L", "R") and m.nu == 8
    assert [k[0] for k in r.keypoints] == ["wrist", "th_tip", "ff_tip"]


def test_bad_robot_inputs(tmp_path):
    with pytest.raises(RobotError, match="robot 'dmanu' unknown; known: adroit, dhand, dmanus"):
        get_robot("dmanu")
    with pytest.raises(RobotError, match="robot model not found"):
        get_robot("dmanus", tmp_path / "nope.xml").build()
    (tmp_path / "bad.toml").write_text('name = "x"\n')
    with pytest.raises(RobotError, match="robot spec lacks 'model'"):
        get_robot(str(tmp_path / "bad.toml"))


def test_actuators_file_reader(tmp_path):
    """add_actuators: position and general elements with their keys, a class's defaults, and
    one-line errors naming the file for a missing joint or an undefined class."""
    from task_compiler.robots.mjcf import add_actuators

    xml = """<mujoco><default><default class="big"><position kp="30" ctrlrange="-2 2"/></default></default>
      <worldbody><body><joint name="a" axis="1 0 0"/><joint name="b" axis="0 1 0"/><joint name="c" axis="0 0 1"/>
      <geom size="0.1" mass="1"/></body></worldbody></mujoco>"""
    acts = tmp_path / "actuators.xml"
    acts.write_text(
        '<mujoco><actuator><position joint="a" kp="5" ctrlrange="-1 1" forcerange="-3 3"/><position name="pb" class="big" joint="b"/>'
        '<general name="gc" joint="c" gainprm="7" biastype="affine" biasprm="0 -7 0" ctrlrange="-0.5 0.5"/></actuator></mujoco>'
    )
    spec = mujoco.MjSpec.from_string(xml)
    add_actuators(spec, acts)
    m = spec.compile()
    assert [m.actuator(i).name for i in range(m.nu)] == ["A_a", "pb", "gc"]
    assert m.actuator_gainprm[:, 0].tolist() == [5.0, 30.0, 7.0] and m.actuator_biasprm[2, 1] == -7.0
    assert m.actuator_ctrlrange.tolist() == [[-1, 1], [-2, 2], [-0.5, 0.5]] and m.actuator_forcerange[0].tolist() == [-3, 3]
    for bad, says in (('<position kp="5"/>', "has no joint"), ('<position joint="a" class="nope"/>', "class 'nope'")):
        acts.write_text(f"<mujoco><actuator>{bad}</actuator></mujoco>")
        with pytest.raises(RobotError) as e:
            add_actuators(mujoco.MjSpec.from_string(xml), acts)
        assert says in str(e.value) and "actuators.xml" in str(e.value)
