"""CLI: thin commands, one-line errors with the fix, non-zero exits."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from task_compiler.cli import main
from tests.conftest import RAW_DATA
from tests.helpers import sphere_task_with_pregrasp


@pytest.fixture
def env(monkeypatch, shared_cache, out_dir):
    monkeypatch.setenv("TASK_COMPILER_CACHE", str(shared_cache))
    monkeypatch.setenv("TASK_COMPILER_OUTPUT", str(out_dir))
    monkeypatch.setenv("TASK_COMPILER_RAW_DATA", str(RAW_DATA))
    return out_dir


def test_compile_validate_show_list_status(env, tmp_path, capsys):
    task = sphere_task_with_pregrasp(tmp_path)
    assert main(["compile", str(task)]) == 0
    out = capsys.readouterr().out
    assert "written:" in out and "pre-grasp: no hand-object contact" in out
    bundle = env / "test-sphere" / "adroit"
    assert main(["validate", str(bundle)]) == 0
    assert "valid" in capsys.readouterr().out
    assert main(["compile", str(task)]) == 0
    assert "up to date" in capsys.readouterr().out
    assert main(["show", str(bundle)]) == 0
    assert "test-sphere on adroit  v1" in capsys.readouterr().out
    assert main(["list"]) == 0
    assert "test-sphere" in capsys.readouterr().out
    assert main(["status", str(task)]) == 0
    assert capsys.readouterr().out.split() == ["source", "fresh", "objects", "fresh", "bundle", "fresh"]
    assert main(["list", "--embedded"]) == 0
    assert "crackerbox-lift" in capsys.readouterr().out


def test_validate_fails_on_tampered_bundle(env, tmp_path, capsys):
    task = sphere_task_with_pregrasp(tmp_path)
    main(["compile", str(task)])
    bundle = env / "test-sphere" / "adroit" / "v1"
    (bundle / "scene.xml").write_text((bundle / "scene.xml").read_text() + " ")
    capsys.readouterr()
    assert main(["validate", str(bundle)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and "scene.xml' does not match its sha256" in err and "recompile" in err
    assert len(err.splitlines()) == 1


def test_unknown_task_lists_known(env, capsys):
    assert main(["compile", "no-such-task"]) == 2
    err = capsys.readouterr().err
    assert "task 'no-such-task' not found" in err and "crackerbox-lift" in err


def test_bad_task_file_exit_code_and_debug(env, tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("[task\n")
    assert main(["compile", str(bad)]) == 2
    assert "not valid TOML" in capsys.readouterr().err
    from task_compiler.errors import TaskFileError

    with pytest.raises(TaskFileError):
        main(["--debug", "compile", str(bad)])


def test_console_script_runs(env):
    exe = Path(sys.executable).parent / "task-compiler"
    if not exe.exists():
        pytest.skip("console script not installed (pip install -e .)")
    r = subprocess.run([str(exe), "validate", "/nonexistent"], capture_output=True, text=True, env=os.environ.copy())
    assert r.returncode == 2 and r.stderr.startswith("error: /nonexistent: no bundle here")


def test_render_png(env, tmp_path, capsys):
    pytest.importorskip("PIL")
    task = sphere_task_with_pregrasp(tmp_path)
    main(["compile", str(task)])
    png = tmp_path / "pg.png"
    code = main(["show", str(env / "test-sphere" / "adroit"), "--png", str(png)])
    err = capsys.readouterr().err
    if code != 0 and "offscreen rendering failed" in err:
        pytest.skip(f"no offscreen GL here: {err.strip()}")
    assert code == 0
    from PIL import Image

    img = Image.open(png)
    assert img.size == (640, 480)
    pixels = np.asarray(img).reshape(-1, np.asarray(img).shape[-1])
    assert len(np.unique(pixels, axis=0)) > 100  # a real picture, not a blank frame


@pytest.mark.slow
def test_compile_with_plan(env, tmp_path, capsys, monkeypatch):
    """compile --plan: validation, then the approach; a verified plan is a new version, an
    unverified one a warning (an error with --strict); a second run finds it planned (the CEM
    at 3 of its 8 iterations, for time: the approach still verifies)."""
    from task_compiler.bundle.reader import read_bundle
    from task_compiler.plan import run as plan_run

    full = plan_run.plan_bundle
    monkeypatch.setattr(plan_run, "plan_bundle", lambda path, **k: full(path, **{"iterations": 3, **k}))

    task = sphere_task_with_pregrasp(tmp_path, task_id="plan-sphere")
    rc = main(["compile", str(task), "--plan"])
    out, err = capsys.readouterr()
    b = read_bundle(env / "plan-sphere" / "adroit")
    assert rc == 0 and "approach " in out, err
    # the planner is deterministic and this task's approach verifies (README: 9/9 embedded bundles)
    assert "approach_actions" in b.arrays, f"the plan did not verify: {err}"
    assert b.version == "v2" and b.manifest["approach"]["verification"]["phase_failed"] is None
    assert main(["compile", str(task), "--plan"]) == 0
    assert "already planned" in capsys.readouterr().out


def test_an_unverified_plan_is_a_warning_and_an_error_with_strict(env, tmp_path, capsys, monkeypatch):
    """A plan that does not verify leaves the bundle runnable (pregrasp='initialized'): a warning
    naming the failed phase, rc 0; with --strict rc 1 (the planner's outcome stubbed: failed in "fingers")."""
    from task_compiler.plan import run as plan_run
    from task_compiler.plan.approach import Verification

    failed = plan_run.PlanResult(None, Verification(0.2, 0.03, 0.0, 0.0, False, "fingers"), 0.1, (40, 30))
    monkeypatch.setattr(plan_run, "plan_bundle", lambda *a, **k: failed)
    task = sphere_task_with_pregrasp(tmp_path, task_id="unverified-sphere")
    assert main(["compile", str(task), "--plan"]) == 0
    err = capsys.readouterr().err
    assert "warning:" in err and "not verified (failed in fingers)" in err
    assert main(["compile", str(task), "--plan", "--strict"]) == 1
    err = capsys.readouterr().err
    assert "error:" in err and "drop --strict" in err


def test_read_only_output_is_a_one_line_error_and_an_up_to_date_compile_writes_nothing(tmp_path, capsys, monkeypatch):
    """An up-to-date compile writes nothing (LATEST untouched: it needs no write access); a folder it
    cannot write is one line naming it and the fix (simulated: the session and CI run as root)."""
    task = str(RAW_DATA / "tasks" / "sphere-pass.toml")
    out, cache = tmp_path / "out", tmp_path / "cache"
    assert main(["compile", task, "--out", str(out), "--cache", str(cache)]) == 0
    latest = out / "sphere-pass" / "adroit" / "LATEST"
    before = latest.stat()
    assert main(["compile", task, "--out", str(out), "--cache", str(cache)]) == 0
    after = latest.stat()
    assert (before.st_ino, before.st_mtime_ns) == (after.st_ino, after.st_mtime_ns)
    capsys.readouterr()

    def denied(self, *a, **k):
        raise PermissionError(13, "Permission denied", str(self))

    monkeypatch.setattr("pathlib.Path.mkdir", denied)
    assert main(["compile", task, "--out", str(tmp_path / "ro"), "--cache", str(tmp_path / "c2")]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "permission denied" in err and "--out" in err and "internal error" not in err


def test_user_mistakes_are_one_line_errors_not_internal_ones(tmp_path, capsys, monkeypatch, sphere_bundle):
    """A file where --out or --cache should be a folder, an unknown MUJOCO_GL, plot before any
    curve is logged: exit 2 with one line naming the input and the fix."""
    afile = tmp_path / "afile"
    afile.write_text("")
    for flag in ("--out", "--cache"):
        assert main(["compile", "sphere-pass", flag, str(afile)]) == 2
        err = capsys.readouterr().err.strip()
        assert "a file stands where a folder is needed" in err and "afile" in err and "\n" not in err
    for cmd, says in (
        (["plan", str(sphere_bundle), "--steps", "-3"], "--steps: -3 must be at least 1"),
        (["plan", str(sphere_bundle), "--population", "0"], "--population: 0 must be at least 1"),
        (["render", str(sphere_bundle), "--width", "0"], "--width: 0 must be at least 1"),
        (["render", str(sphere_bundle), "--width", "100000"], "more than the 8192 an offscreen buffer takes"),
        (["sweep", "--tasks", "sphere-pass", "--seeds", "0", "--steps", "64", "--out", str(tmp_path / "s")], "--seeds: 0 must be at least 1"),
    ):
        with pytest.raises(SystemExit) as e:
            main(cmd)
        err = capsys.readouterr().err.strip()
        assert e.value.code == 2 and says in err and "\n" not in err and "EGL" not in err, err
    monkeypatch.setenv("MUJOCO_GL", "bogus")
    assert main(["list"]) == 2
    err = capsys.readouterr().err.strip()
    assert "MUJOCO_GL='bogus'" in err and "egl" in err and "\n" not in err
    monkeypatch.delenv("MUJOCO_GL")
    (tmp_path / "run" / "tb").mkdir(parents=True)
    from torch.utils.tensorboard import SummaryWriter

    SummaryWriter(str(tmp_path / "run" / "tb")).close()  # an event file with no scalar in it
    assert main(["plot", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err.strip()
    assert "no learning curve logged yet" in err and "\n" not in err
