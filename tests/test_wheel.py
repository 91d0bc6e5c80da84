"""The built wheel carries the data: installed into a fresh venv, it lists and compiles from any folder."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

from tests.conftest import REPO


@pytest.mark.slow
def test_the_wheel_compiles_flute_pass1_from_any_folder(tmp_path):
    """``pip wheel`` of the checkout, installed (without its dependencies, which the test's own
    environment lends through a .pth) into a new venv: ``list --catalog``, ``list --embedded`` and
    ``compile flute-pass1`` work from a folder outside the checkout, with no data variable set,
    reading the TCDM data the wheel ships."""
    dist, venv, work = tmp_path / "dist", tmp_path / "venv", tmp_path / "elsewhere"
    work.mkdir()
    pip = [sys.executable, "-m", "pip", "-q", "--disable-pip-version-check"]
    subprocess.run(pip + ["wheel", "--no-deps", "-w", str(dist), str(REPO)], check=True, capture_output=True)
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    py = venv / "bin" / "python"
    subprocess.run(pip + ["--python", str(py), "install", "--no-deps", str(next(dist.glob("*.whl")))], check=True, capture_output=True)
    site = subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"], check=True, capture_output=True, text=True).stdout.strip()
    (Path(site) / "_deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    env = {k: v for k, v in os.environ.items() if k not in ("TCDM_ROOT", "TASK_COMPILER_REFERENCE", "TASK_COMPILER_RAW_DATA", "PYTHONPATH")}
    env["TASK_COMPILER_CACHE"] = str(tmp_path / "cache")

    def run(*args: str) -> str:
        r = subprocess.run([str(venv / "bin" / "task-compiler"), *args], cwd=work, env=env, capture_output=True, text=True, timeout=600)
        assert r.returncode == 0, r.stderr
        return r.stdout

    where = subprocess.run([str(py), "-c", "import task_compiler; print(task_compiler.__file__)"], cwd=work, env=env, check=True, capture_output=True, text=True).stdout
    assert where.startswith(str(venv))  # the wheel's package, not the checkout's
    assert run("list", "--catalog").count("\n") == 51
    assert "crackerbox-lift" in run("list", "--embedded")
    run("compile", "flute-pass1", "--out", str(work / "out"))
    m = json.loads(next((work / "out" / "flute-pass1" / "adroit").glob("v*/manifest.json")).read_text())
    rec = m["provenance"]["tcdm_data"]
    assert rec["origin"] == "shipped" and rec["matches_shipped"] and rec["root"].startswith(str(venv))
