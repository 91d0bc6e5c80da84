"""Robots: the Adroit model, and (with reference data) its match to TCDM's original."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from task_compiler.robots import get_robot


def test_adroit_spec():
    r = get_robot("adroit")
    m = r.build().compile()
    assert r.nq == 30 and m.nq == 30 and m.nu == 30
    assert [m.joint(i).name for i in range(m.njnt)] == list(r.joints)
    for i in range(m.nu):
        j = m.actuator_trnid[i, 0]
        lo, hi = m.actuator_ctrlrange[i]
        jlo, jhi = m.jnt_range[j]
        assert jlo <= lo < hi <= jhi, m.actuator(i).name
        assert m.actuator_biastype[i] == mujoco.mjtBias.mjBIAS_AFFINE  # position servo
    assert set(m.actuator_trnid[:, 0]) == set(range(m.njnt))
    for site, geom in r.fingertips.values():
        m.site(site), m.geom(geom)
    assert np.all(m.body_gravcomp[1:] == 1.0)


def test_adroit_steps_without_warnings():
    m = get_robot("adroit").build().compile()
    d = mujoco.MjData(m)
    rng = np.random.default_rng(0)
    mid = m.actuator_ctrlrange.mean(axis=1)
    half = np.diff(m.actuator_ctrlrange, axis=1)[:, 0] / 2
    for i in range(1000):
        if i % 50 == 0:
            d.ctrl[:] = mid + 0.3 * half * rng.uniform(-1, 1, m.nu)
        mujoco.mj_step(m, d)
    assert all(w.number == 0 for w in d.warning)


@pytest.mark.reference
def test_adroit_matches_tcdm_original(reference_data):
    """Same joint values by name -> the same fingertip positions as TCDM's adroit base.xml."""
    base = reference_data / "tcdm" / "tcdm" / "envs" / "assets" / "robots" / "adroit" / "base.xml"
    if not base.is_file():
        pytest.skip(f"TCDM adroit model absent at {base}")
    theirs = mujoco.MjModel.from_xml_path(str(base))
    ours = get_robot("adroit").build().compile()
    dt, do = mujoco.MjData(theirs), mujoco.MjData(ours)
    rng = np.random.default_rng(1)
    names = [ours.joint(i).name for i in range(ours.njnt)]
    errs = []
    for _ in range(200):
        for n in names:
            lo, hi = ours.joint(n).range
            v = rng.uniform(lo, hi)
            do.qpos[ours.joint(n).qposadr[0]] = v
            dt.qpos[theirs.joint(n).qposadr[0]] = v
        mujoco.mj_kinematics(ours, do)
        mujoco.mj_kinematics(theirs, dt)
        for tip in ("S_fftip", "S_mftip", "S_rftip", "S_lftip", "S_thtip"):
            errs.append(np.linalg.norm(do.site(tip).xpos - dt.site(tip).xpos))
    assert np.max(errs) < 1e-6
