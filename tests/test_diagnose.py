"""eval --diagnose: one episode traced, where the object leaves the track and how, the picture strip."""

from __future__ import annotations

import numpy as np
import pytest

from task_compiler.cli import main
from task_compiler.train.diagnose import Trace, render_strip, trace_episode
from tests.helpers import rewrite_manifest


@pytest.fixture
def bundle(sphere_bundle):
    return sphere_bundle


def _trace(height, target, contacts, dx) -> Trace:
    n = len(dx)
    z = np.zeros(n)
    return Trace(
        dx=np.asarray(dx, float),
        rot=z,
        reward=z,
        object_term=z,
        lifted=np.zeros(n, bool),
        height=np.asarray(height, float),
        target_height=np.asarray(target, float),
        hand_contacts=np.asarray(contacts),
        table_contacts=np.zeros(n, int),
        tip_distance=z,
        length=n,
        success=0.0,
        error=0.0,
        end="the reference's end",
        start_contacts=0,
        start_tip_distance=0.0,
        start_error=0.0,
    )


def test_how_the_object_leaves_the_track():
    on_track = _trace([0, 0.01, 0.02], [0, 0.01, 0.02], [2, 2, 2], [0.001, 0.002, 0.003])
    assert on_track.leaves_track() is None and on_track.how() == "stays on the track"
    never = _trace([0, 0, 0], [0, 0.02, 0.05], [0, 0, 0], [0.001, 0.02, 0.05])
    assert never.leaves_track() == 1 and never.how().startswith("never lifted")
    dropped = _trace([0, 0.03, 0.0], [0, 0.03, 0.06], [3, 3, 0], [0.001, 0.002, 0.06])
    assert dropped.leaves_track() == 2 and dropped.how().startswith("dropped")
    carried = _trace([0, 0.03, 0.05], [0, 0.03, 0.03], [3, 3, 3], [0.001, 0.002, 0.03])
    assert carried.how().startswith("carried off")
    pushed = _trace([0, 0.0, 0.0], [0, 0.0, 0.0], [1, 1, 0], [0.001, 0.002, 0.03])
    assert pushed.how().startswith("pushed")
    assert any("leaves the track at step 3" in line for line in carried.summary())


def test_the_wrist_line_says_what_the_servos_took_against_the_arms():
    from task_compiler.robots.wrist import WRIST_ARMS

    tr = _trace([0, 0], [0, 0], [1, 1], [0.001, 0.002])
    tr.wrist_force = np.array([[10.0, 0, 0, 5.0, 0, 0], [50.0, 0, 20.0, 1.0, 0, 12.0]])
    tr.wrist_speed = np.array([[0.1, 0, 0, 0.5, 0, 0], [0.7, 0, 0, 0, 0, 3.0]])
    tr.wrist_slide = np.array([True] * 3 + [False] * 3)
    line = tr.summary()[-1]
    assert line.startswith("wrist: peak servo force 50.0 / 0.0 / 20.0 N (slides), torque 5.0 / 0.0 / 12.0 N m (hinges); peak joint speed 0.70 / 0.00 / 0.00 m/s, 0.50 / 0.00 / 3.00 rad/s")
    assert "servo peak is 1.2x the franka's, 0.4x the ur5's force or torque limit" in line  # 12 / 10.3 N m; 12 / 27.8 N m
    tr.wrist_limits = WRIST_ARMS["franka"].to_dict()
    assert tr.summary()[-1].endswith("the franka's limits 96.3 N, 10.3 N m, 0.623 m/s, 2.465 rad/s at the flange (servo peak 1.17x its force or torque limit)")


def test_steps_on_the_track_and_the_frames_the_last_step_holds():
    tr = _trace([0] * 5, [0] * 5, [1] * 5, [0.02, 0.001, 0.002, 0.03, 0.001])
    assert tr.on_track() == [(1, 2), (4, 4)]
    assert "on the track (within 1 cm) on 3 of 5 steps: steps 2-3, 5" in tr.summary()
    assert not any("TCDM's metric counts" in line for line in tr.summary())
    tr.held_frames, tr.held_hits, tr.held_error = 3, 1, 0.012
    held = [line for line in tr.summary() if "TCDM's metric counts" in line]
    assert held and "counts 8 reference frames" in held[0] and "within 1 cm of 1 of them (12.0 mm off" in held[0] and held[0].endswith("success 4 of 8")


def test_trace_of_an_episode_shorter_than_its_reference(bundle, tmp_path):
    """A task file whose length is shorter than its frames (TCDM's duck_lift: 21 of 38): the
    frames past the last step count in the metric, held against the last step's position."""
    import json
    import shutil

    short = tmp_path / "short"
    shutil.copytree(bundle, short)
    m = json.loads((short / "manifest.json").read_text())
    frames = len(np.load(short / "reference.npz")["object_pos"])
    m["episode"] = {**m.get("episode", {}), "length": 8}
    rewrite_manifest(short, m)
    tr = trace_episode(short, None)
    assert frames > 8 and tr.steps == 7 and tr.steps + tr.held_frames == frames - 1
    hits = int(np.count_nonzero(tr.dx <= 0.01)) + tr.held_hits
    assert tr.success == pytest.approx(hits / (tr.steps + tr.held_frames))
    assert any(line.endswith(f"success {hits} of {tr.steps + tr.held_frames}") for line in tr.summary())


def test_trace_of_the_hold_policy_matches_evaluate(bundle, tmp_path):
    from task_compiler.train.evaluate import evaluate

    tr = trace_episode(bundle, None)
    ev = evaluate(bundle, None, episodes=1)
    assert tr.success == pytest.approx(ev.success_mean) and tr.error == pytest.approx(ev.err_mean)
    assert tr.steps == ev.length_mean and len(tr.qpos) == tr.steps
    assert np.all(tr.dx >= 0) and np.all(tr.hand_contacts >= 0) and tr.start_tip_distance >= 0
    # the ball lifts 10 cm; holding the pre-grasp leaves it on the table while the target rises
    assert tr.target_height.max() > 0.09 and tr.height.max() < 0.02
    assert tr.how().startswith("never lifted")
    assert tr.held_frames == 0  # the episode runs the whole reference
    assert tr.wrist_force.shape == tr.wrist_speed.shape == (tr.steps, 6) and tr.wrist_slide.sum() == 3
    assert tr.wrist_limits is None and "(the wrist unlimited; its servo peak is" in tr.summary()[-1]  # the default wrist
    png = render_strip(bundle, tr, tmp_path / "strip.png", frames=3, size=(160, 120))
    from PIL import Image

    w, h = Image.open(png).size
    assert h == 120 and w in (3 * 160, 4 * 160)  # 3 frames, plus the step where it leaves the track


def test_cli_diagnose(bundle, tmp_path, capsys):
    assert main(["eval", str(bundle), "hold", "--episodes", "1", "--diagnose", "--png", str(tmp_path / "d.png")]) == 0
    out = capsys.readouterr().out
    assert "leaves the track at step" in out and "start state:" in out and (tmp_path / "d.png").is_file()
    assert main(["eval", str(bundle), "hold", "--png", str(tmp_path / "e.png")]) == 2
    assert "add --diagnose" in capsys.readouterr().err and not (tmp_path / "e.png").exists()


def test_strip_near_plane_keeps_the_object_in_a_large_scene(bundle, tmp_path, monkeypatch):
    """TCDM's scenes have a 58 m extent, and MuJoCo's near plane is znear x extent: the strip must
    draw such a scene as it draws a small one, not with everything nearer than ~0.6 m cut away."""
    from PIL import Image

    import task_compiler.runtime.env as env_mod

    tr = trace_episode(bundle, None)
    small = np.asarray(Image.open(render_strip(bundle, tr, tmp_path / "small.png", frames=2, size=(160, 120))), float)

    class LargeScene(env_mod.TaskEnv):
        def __init__(self, *a, **kw):
            super().__init__(*a, **kw)
            self.model.stat.extent = 60.0

    monkeypatch.setattr(env_mod, "TaskEnv", LargeScene)
    large = np.asarray(Image.open(render_strip(bundle, tr, tmp_path / "large.png", frames=2, size=(160, 120))), float)
    assert small.shape == large.shape
    # the same picture (0 pixels differ here); without the near-plane mend 34 % of them differ
    assert np.mean(np.abs(small - large).max(axis=-1) > 30) < 0.02
