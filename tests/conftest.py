"""Shared fixtures. Tests never write into the repository: outputs and caches go to tmp folders."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
RAW_DATA = REPO / "raw_data"

os.environ.setdefault("TASK_COMPILER_PROGRESS", "0")
os.environ.setdefault("MUJOCO_GL", "egl")
# one OpenMP thread per test process (xdist runs one per core): a process forked after torch's
# OpenMP pool has two threads hangs in libgomp (the sweep's local workers are forked)
os.environ.setdefault("OMP_NUM_THREADS", "1")


@pytest.fixture(scope="session")
def shared_cache(tmp_path_factory) -> Path:
    """One pipeline cache for the session, so each object is decomposed once."""
    return tmp_path_factory.mktemp("cache")


@pytest.fixture(scope="session")
def sphere_bundle(tmp_path_factory, shared_cache) -> Path:
    """The short sphere task compiled once per test session (read-only: a test that changes a
    bundle copies it or derives a new version in its own tmp folder)."""
    from tests.helpers import compiled_sphere

    return compiled_sphere(tmp_path_factory.mktemp("sphere"), shared_cache)


@pytest.fixture
def out_dir(tmp_path) -> Path:
    return tmp_path / "compiled_tasks"


@pytest.fixture(scope="session")
def reference_data() -> Path:
    """../shared/data (TCDM task files, models): TASK_COMPILER_REFERENCE, else ../shared/data beside the repo."""
    found = find_reference_data()
    if found is None:
        pytest.skip("reference data absent: set TASK_COMPILER_REFERENCE to ../shared/data (.ci/run does)")
    return found


@pytest.fixture(scope="session")
def tcdm_tree() -> Path:
    """TCDM's data as the project ships it (raw_data/tcdm: task files, object and robot models),
    there on every checkout; tests that need TCDM's code use ``reference_data``."""
    from task_compiler.sources.tcdm_data import shipped_root

    root = shipped_root()
    if root is None:
        pytest.fail("raw_data/tcdm is missing from the checkout (git checkout raw_data/tcdm)")
    return root


def find_reference_data() -> Path | None:
    """TASK_COMPILER_REFERENCE (the package's resolver), else ../shared/data beside the checkout."""
    from task_compiler.paths import reference_data_dir

    beside = REPO.parent / "shared" / "data"
    return reference_data_dir() or (beside if beside.is_dir() else None)


def pytest_collection_modifyitems(config, items):
    """Every test that needs ../shared (the ``reference_data`` fixture, directly or through another
    fixture) carries the ``reference`` marker, so ``-m "not reference"`` is the suite a machine
    without ../shared runs."""
    for item in items:
        if "reference_data" in getattr(item, "fixturenames", ()):
            item.add_marker(pytest.mark.reference)
