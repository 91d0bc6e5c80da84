"""Animator keyframes: interpolation properties and every bad-file error."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pytest

from task_compiler.errors import TaskFileError
from task_compiler.sources import animator
from task_compiler.taskspec import load_task_file

HEAD = """
schema = 1
[task]
id = "kf-test"
[object]
shape = "box"
size = [0.1, 0.1, 0.1]
[trajectory]
{traj}
"""


def _task(tmp_path: Path, keyframes: str, traj: str = "") -> Path:
    p = tmp_path / "kf-test.toml"
    p.write_text(HEAD.format(traj=traj) + keyframes)
    return p


def _kf(t, pos, extra=""):
    return f"[[trajectory.keyframes]]\nt = {t}\nposition = {pos}\n{extra}\n"


GOOD = _kf(0.0, "[0, 0, 0.05]") + _kf(0.5, "[0, 0, 0.05]", "euler = [0, 0, 0]") + _kf(1.5, "[0.1, 0, 0.25]", "euler = [0, 0, 90]") + _kf(2.0, "[0.1, 0, 0.25]", "euler = [0, 0, 90]")


def load(path):
    return animator.load(load_task_file(path))


def test_resampled_at_control_rate_and_hits_keyframes(tmp_path):
    demo = load(_task(tmp_path, GOOD))
    tr = demo.trajectory
    assert np.allclose(np.diff(tr.time), 0.04)
    assert tr.time[-1] == pytest.approx(2.0)
    # keyframes at 0, 0.5 (frame 12.5 -> not on grid), 1.5 (frame 37.5), 2.0 (frame 50)
    assert np.allclose(tr.position[0], [0, 0, 0.05])
    assert np.allclose(tr.position[-1], [0.1, 0, 0.25])
    assert np.allclose(np.linalg.norm(tr.quaternion, axis=1), 1.0)
    # final yaw 90 degrees about z: wxyz = (cos 45, 0, 0, sin 45)
    assert np.allclose(tr.quaternion[-1], [np.sqrt(0.5), 0, 0, np.sqrt(0.5)], atol=1e-9)


def test_pchip_holds_stay_flat(tmp_path):
    tr = load(_task(tmp_path, GOOD)).trajectory
    assert tr.position[:, 2].max() <= 0.25 + 1e-12  # no overshoot above the last keyframe
    hold = tr.time <= 0.5
    assert np.allclose(tr.position[hold], [0, 0, 0.05])


def test_cubic_spline_option_overshoots_but_is_smooth(tmp_path):
    tr = load(_task(tmp_path, GOOD, 'position_interpolation = "cubic"')).trajectory
    assert tr.position[:, 2].max() > 0.25  # documented: a clamped spline overshoots holds


def test_quaternion_sign_continuity():
    q = np.array([[1, 0, 0, 0], [-0.999, -0.0447, 0, 0], [0.99, 0.141, 0, 0]], dtype=float)
    out = animator.make_sign_continuous(q / np.linalg.norm(q, axis=1, keepdims=True))
    assert np.all(np.sum(out[1:] * out[:-1], axis=1) > 0)


def test_slightly_off_unit_quaternion_is_normalised_with_warning(tmp_path, caplog):
    kfs = _kf(0.0, "[0, 0, 0.05]", "quat = [1.01, 0, 0, 0]") + _kf(1.0, "[0, 0, 0.1]")
    with caplog.at_level(logging.WARNING):
        tr = load(_task(tmp_path, kfs)).trajectory
    assert "normalised" in caplog.text
    assert np.allclose(tr.quaternion[0], [1, 0, 0, 0])


@pytest.mark.parametrize(
    "keyframes, message",
    [
        (_kf(0.0, "[0, 0, 0.05]") + _kf(1.0, "[0, 0, 0.1]") + _kf(1.0, "[0, 0, 0.2]"), "not strictly increasing: keyframe 2"),
        (_kf(0.0, "[0, 0, 0.05]") + _kf(1.0, "[0, 0, 0.1]") + _kf(0.5, "[0, 0, 0.2]"), "not strictly increasing"),
        (_kf(0.0, "[0, 0, 0.05]") + _kf(1.0, "[0, nan, 0.1]"), "is not a finite number"),
        (_kf(0.0, "[0, 0, 0.05]") + _kf("inf", "[0, 0, 0.1]"), "t = inf is not a finite number"),
        (_kf(0.0, "[0, 0, 0.05]", "quat = [2, 0, 0, 0]") + _kf(1.0, "[0, 0, 0.1]"), "not a unit quaternion"),
        (_kf(0.0, "[0, 0, 0.05]", "quat = [0, 0, 0, 0]") + _kf(1.0, "[0, 0, 0.1]"), "not a unit quaternion"),
        (_kf(0.0, "[0, 0, 0.05]", "quat = [1, 0, 0]") + _kf(1.0, "[0, 0, 0.1]"), "'quat' must be a list of 4"),
        (_kf(0.0, "[0, 0, 0.05]", "quat = [1, 0, 0, 0]\neuler = [0, 0, 0]") + _kf(1.0, "[0, 0, 0.1]"), "both quat and euler"),
        (_kf(0.0, "[0, 0]") + _kf(1.0, "[0, 0, 0.1]"), "'position' must be a list of 3"),
        (_kf(0.0, "[0, 0, 0.05]"), "at least 2 keyframes"),
        (_kf(0.2, "[0, 0, 0.05]") + _kf(1.0, "[0, 0, 0.1]"), "keyframe 0 has t = 0.2"),
    ],
)
def test_bad_keyframes_give_one_line_errors(tmp_path, keyframes, message):
    path = _task(tmp_path, keyframes)
    with pytest.raises(TaskFileError) as e:
        load(path)
    text = str(e.value)
    assert message in text
    assert str(path) in text and "\n" not in text
    assert ";" in text  # carries a fix


def test_unknown_interpolation_refused(tmp_path):
    with pytest.raises(TaskFileError, match="position_interpolation 'bezier' unknown; known: pchip, cubic, linear"):
        load(_task(tmp_path, GOOD, 'position_interpolation = "bezier"'))


def test_object_must_start_resting_on_table(tmp_path):
    tr = load(_task(tmp_path, GOOD)).trajectory  # box 0.1 m, centre at 0.05: bottom at 0
    cube = np.array([[x, y, z] for x in (-0.05, 0.05) for y in (-0.05, 0.05) for z in (-0.05, 0.05)])
    animator.check_resting(tr, cube, "t.toml")
    floating = load(_task(tmp_path, GOOD.replace("[0, 0, 0.05]", "[0, 0, 0.10]", 1))).trajectory
    with pytest.raises(TaskFileError, match=r"lowest point is at z = 50.0 mm.*set keyframe 0 position z to 0.0500"):
        animator.check_resting(floating, cube, "t.toml")


def test_bad_toml_and_missing_sections(tmp_path):
    p = tmp_path / "broken.toml"
    p.write_text("[task\nid = 1")
    with pytest.raises(TaskFileError, match="not valid TOML"):
        load_task_file(p)
    p.write_text('[task]\nid = "x-y"\n')
    with pytest.raises(TaskFileError, match=r"missing \[object\] section"):
        load_task_file(p)
    p.write_text('[task]\nid = "x-y"\n[object]\nshape = "blob"\n')
    with pytest.raises(TaskFileError, match="object shape 'blob' unknown; known: sphere, box"):
        load_task_file(p)
    with pytest.raises(TaskFileError, match="task file not found"):
        load_task_file(tmp_path / "nope.toml")


@pytest.mark.parametrize(
    "old, new, named",
    [
        ("position = [0.0, 0.0, 0.14]", "position = [0.0, nan, 0.14]", "trajectory.keyframes[2].position[1]"),
        ("t = 0.4", "t = inf", "trajectory.keyframes[1].t"),
        ("radius = 0.04", "radius = -inf", "object.radius"),
        ("t = 1.0", "t = 1e9", "1e+09 s"),
    ],
)
def test_non_finite_and_absurd_numbers_are_named(tmp_path, old, new, named):
    """NaN / Inf anywhere in a task file, or a keyframe at 1e9 s, is a one-line error naming the key
    (not a JSON or memory error deep in a stage); status says the same."""
    from task_compiler.cli import main
    from tests.helpers import sphere_task_text

    f = tmp_path / "bad.toml"
    text = sphere_task_text("bad-task", "")
    assert old in text
    f.write_text(text.replace(old, new, 1))
    cmds = [["compile", str(f), "--out", str(tmp_path / "o"), "--cache", str(tmp_path / "c")]]
    if "e9" not in new:  # status reads the file, not the keyframes' times
        cmds.append(["status", str(f), "--out", str(tmp_path / "o"), "--cache", str(tmp_path / "c")])
    for cmd in cmds:
        import io
        from contextlib import redirect_stderr

        err = io.StringIO()
        with redirect_stderr(err):
            assert main(cmd) == 2
        line = err.getvalue().strip()
        assert "\n" not in line and named in line and "internal error" not in line, line


@pytest.mark.parametrize(
    "old, new, says",
    [
        ('id = "ids-case"', 'id = "Ids-Case"', 'write id = "ids-case"'),
        ("radius = 0.04", "radius = 0.04\nradiu = 0.05", "object key 'radiu' is not a parameter of shape 'sphere'"),
        ('shape = "sphere"\nradius = 0.04', 'shape = "mesh"\nfile = "ball.stl"\nscale = -1', "mesh scale -1 must be one or three positive numbers"),
        ("radius = 0.04", 'radius = "abc"', "radius = 'abc' must be 1 positive number"),  # was an internal ValueError
    ],
)
def test_task_ids_unknown_keys_and_scales_are_refused(tmp_path, old, new, says):
    from task_compiler.taskspec import load_task_file
    from tests.helpers import sphere_task_text

    text = sphere_task_text("ids-case", "")
    assert old in text
    f = tmp_path / "t.toml"
    f.write_text(text.replace(old, new, 1))
    with pytest.raises(TaskFileError) as e:
        load_task_file(f)
    assert says in str(e.value) and "\n" not in str(e.value)


def test_a_changed_description_is_a_new_build(tmp_path):
    from task_compiler.pipeline import Cache, compile_task
    from tests.helpers import sphere_task_with_pregrasp

    f = sphere_task_with_pregrasp(tmp_path, task_id="desc-case")
    f.write_text(f.read_text().replace('licence = "MIT (test fixture)"', 'licence = "MIT (test fixture)"\ndescription = "one"'))
    assert 'description = "one"' in f.read_text()
    a = compile_task(f, None, tmp_path / "o", Cache(tmp_path / "c"))
    f.write_text(f.read_text().replace('description = "one"', 'description = "two"'))
    b = compile_task(f, None, tmp_path / "o", Cache(tmp_path / "c"))
    assert (a.bundle.name, b.bundle.name, b.status) == ("v1", "v2", "written")


@pytest.mark.parametrize("where", ["../outside.stl", "/etc/passwd", "../../../../etc/passwd"])
def test_mesh_paths_stay_in_the_task_folder(tmp_path, where):
    """A mesh path may not leave the task file's folder unless asked (--allow-outside)."""
    from task_compiler.taskspec import load_task_file
    from tests.helpers import sphere_task_text

    d = tmp_path / "task"
    d.mkdir()
    f = d / "m.toml"
    f.write_text(sphere_task_text("mesh-case", "").replace('shape = "sphere"\nradius = 0.04', f'shape = "mesh"\nfile = "{where}"'))
    with pytest.raises(TaskFileError, match="outside the task file's folder.*--allow-outside"):
        load_task_file(f)
    assert load_task_file(f, allow_outside=True).object.params["file"].endswith(where.rsplit("/", 1)[-1])


def test_a_short_quaternion_gets_a_usable_example(tmp_path):
    """A 3-value quat: the fix shows the identity quaternion (it used to suggest [0, 0, 0, 0])."""
    from task_compiler.sources.animator import parse_keyframes
    from task_compiler.taskspec import load_task_file
    from tests.helpers import sphere_task_text

    f = tmp_path / "q.toml"
    f.write_text(sphere_task_text("quat-case", "").replace("t = 0.4\nposition = [0.0, 0.0, 0.04]", "t = 0.4\nposition = [0.0, 0.0, 0.04]\nquat = [1.0, 0.0, 0.0]", 1))
    assert "quat = [1.0, 0.0, 0.0]" in f.read_text()
    with pytest.raises(TaskFileError) as e:
        parse_keyframes(load_task_file(f))
    assert "[1.0, 0.0, 0.0, 0.0]" in str(e.value) and "[0.0, 0.0, 0.0, 0.0]" not in str(e.value)
