"""The batched env equals N TaskEnvs (same seeds, same actions, same-step resets) to 1e-9."""

from __future__ import annotations

import numpy as np
import pytest

from tests.helpers import compare_batched


@pytest.fixture
def sphere(sphere_bundle):
    return sphere_bundle


@pytest.mark.slow
def test_batched_equals_taskenvs_over_300_steps_with_resets(sphere):
    assert compare_batched(sphere, 4, 300) >= 4  # episodes ended and were reset along the way


def test_batched_motion_planned_replays_once(sphere, tmp_path):
    """motion_planned: the approach replayed once at construction gives what TaskEnv's replay at
    every reset gives (a simple descent from 5 cm above stands in for a planned approach)."""
    from task_compiler.bundle.reader import read_bundle
    from task_compiler.bundle.writer import derive_bundle

    b = read_bundle(sphere)
    pre = np.asarray(b.arrays["pregrasp_qpos"])
    start = pre.copy()
    start[b.manifest["robot"]["joints"].index("ARTz")] += 0.05
    steps = np.linspace(0, 1, 20)[:, None]
    actions = start[None] + steps * (pre - start)[None]  # the servo targets: the joints, down to the pre-grasp
    planned = derive_bundle(b, tmp_path / "v2", {"approach_start_qpos": start, "approach_actions": actions}, role="test approach")
    assert compare_batched(planned, 3, 120, pregrasp="motion_planned") >= 1


@pytest.mark.parametrize("stem", [pytest.param("duck_lift", marks=pytest.mark.slow), pytest.param("dhand_cup", marks=pytest.mark.slow), "dmanus_crackerbox"])  # make test-fast keeps one
def test_batched_equals_taskenvs_tcdm_profile(tcdm_tree, tmp_path, stem):
    from task_compiler.pipeline import Cache, compile_task

    root = tcdm_tree
    b = compile_task(root / "trajectories" / f"{stem}.npz", None, tmp_path / "out", Cache(tmp_path / "cache"), tcdm_root=root).bundle
    assert compare_batched(b, 3, 300) >= 3
    assert compare_batched(b, 2, 100, pregrasp="motion_planned") >= 2
