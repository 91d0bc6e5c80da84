"""Every embedded task compiles from the raw_data folder and passes the validation gate."""

from __future__ import annotations

import pytest

from task_compiler.bundle.reader import read_bundle
from task_compiler.bundle.validate import validate
from task_compiler.pipeline import Cache, compile_task
from task_compiler.taskspec import embedded_tasks, load_task_file
from tests.conftest import RAW_DATA

TASKS = embedded_tasks(RAW_DATA)


def test_at_least_three_embedded_tasks():
    assert len(TASKS) >= 3
    for t in TASKS:
        spec = load_task_file(t)
        assert spec.pregrasp, f"{t.name} has no labelled pre-grasp"
        assert "MIT" in spec.licence


@pytest.mark.parametrize("task", TASKS, ids=[t.stem for t in TASKS])
def test_embedded_task_compiles_and_validates(task, shared_cache, out_dir):
    res = compile_task(task, None, out_dir, Cache(shared_cache), allow_warnings=False)
    b = read_bundle(res.bundle)
    rep = validate(b.path, b.manifest, dict(b.arrays))
    assert rep.ok and not rep.warnings, rep.table()
    checks = {c.name: c for c in rep.checks}
    assert checks["pre-grasp: no hand-object contact"].passed
    assert checks["pre-grasp: fingertips near object"].value <= 0.03
    lift = b.arrays["object_pos"][:, 2].max() - b.arrays["object_pos"][0, 2]
    assert lift >= 0.1  # every embedded task lifts its object


def test_crackerbox_is_the_papers_box(shared_cache, out_dir):
    """The compiled crackerbox-lift simulates the YCB cracker box of the paper's real-robot task
    (YCB object 003: 0.060 x 0.158 x 0.210 m, 411 g): the bundle's object geometry and mass."""
    import mujoco
    import numpy as np

    b = read_bundle(compile_task(RAW_DATA / "tasks" / "crackerbox-lift.toml", None, out_dir, Cache(shared_cache)).bundle)
    m = b.manifest["object"]
    assert m["mass_properties"]["mass"] == pytest.approx(0.411)
    model = mujoco.MjModel.from_xml_path(str(b.path / "scene.xml"))
    body = model.body(m["body"]).id
    hulls = [g for g in range(model.ngeom) if model.geom_bodyid[g] == body and model.geom_contype[g]]  # what collides
    assert len(hulls) == 1 and np.allclose(sorted(2 * model.geom_size[hulls[0]]), [0.060, 0.158, 0.210], atol=1e-6)  # its bounding box
    assert sum(p["volume"] for p in m["parts"]) == pytest.approx(0.060 * 0.158 * 0.210)
    assert model.body_mass[body] == pytest.approx(0.411)


@pytest.mark.slow
@pytest.mark.parametrize("robot", ["dhand", "dmanus"])
@pytest.mark.parametrize("task", TASKS, ids=[t.stem for t in TASKS])
def test_embedded_task_compiles_onto_robel_hands(task, robot, shared_cache, out_dir):
    """The Adroit label is transferred (FK -> IK -> clearance refine) and passes the gate."""
    res = compile_task(task, robot, out_dir, Cache(shared_cache))
    b = read_bundle(res.bundle)
    assert b.robot == robot and res.hits.get("retarget") is False
    rep = validate(b.path, b.manifest, dict(b.arrays))
    assert rep.ok, rep.table()
    assert any("solved by IK from the adroit label" in n for n in b.manifest["provenance"]["notes"])
    import warnings

    from gymnasium.utils.env_checker import check_env

    from task_compiler.runtime.env import TaskEnv

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(TaskEnv(b), skip_render_check=True)
    assert not caught, [str(w.message) for w in caught]
