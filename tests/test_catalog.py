"""The TCDM-50 catalog and compiling by task id."""

from __future__ import annotations

import pytest

from task_compiler import catalog, resolve
from task_compiler.cli import main
from task_compiler.types import TaskId


def test_catalog_holds_the_benchmark():
    assert len(catalog.CATALOG) == 50 and len(catalog.suite("tcdm30")) == 30 and len(catalog.suite("tcdm50")) == 50
    by = {k: sum(t.trajectory == k for t in catalog.CATALOG.values()) for k in catalog.TRAJECTORY_SOURCES}
    assert by == {"grab": 40, "adroit": 3, "animator": 7}
    t = catalog.get("flute_pass1")  # TCDM's file spelling parses too
    assert str(t.id) == "flute-pass1" and t.grab_sequence == "flute_pass_1" and t.tcdm_file == "flute_pass1.npz" and t.tcdm30
    assert catalog.get("toothpaste-lift").grab_sequence == "toothpaste_lift"
    d = catalog.get("dmanus-crackerbox")
    assert (d.robot, d.object, d.pregrasp) == ("dmanus", "crackerbox", "Labeled")
    assert catalog.get("door-open").tcdm_file is None and catalog.get("door-open").pregrasp == "Tele-Op"
    assert all(t.paper is not None for t in catalog.CATALOG.values())  # Table 4: all 50
    assert catalog.get("banana-pass1").paper == (99.7, 4.11e-04) and catalog.get("dmanus-coffeecan").paper == (62.9, 1.46e-03)
    assert str(TaskId.parse("Flute_Pass1")) == "flute-pass1"


def test_list_catalog_and_missing_data_errors(monkeypatch, capsys, tmp_path, shared_cache):
    """With no data variable set, a TCDM task compiles from the shipped copy (raw_data/tcdm), from
    any folder; an ADROIT task without its demos, or a TCDM_ROOT that is no TCDM tree, is a
    one-line error naming the fix."""
    import json

    assert main(["list", "--catalog"]) == 0
    out = capsys.readouterr().out
    assert out.count("\n") == 51 and "flute-pass1" in out and "not entered" not in out and "99.7 %" in out
    for var in ("TCDM_ROOT", "GRAB_ROOT", "MANO_DIR", "ADROIT_DATA"):
        monkeypatch.delenv(var, raising=False)
    monkeypatch.setenv("TASK_COMPILER_CACHE", str(shared_cache))
    monkeypatch.chdir(tmp_path)
    assert main(["compile", "flute-pass1", "--out", str(tmp_path / "out")]) == 0
    m = json.loads(next((tmp_path / "out" / "flute-pass1" / "adroit").glob("v*/manifest.json")).read_text())
    assert m["fidelity"] == "tcdm" and m["provenance"]["tcdm_data"]["origin"] == "shipped" and m["provenance"]["tcdm_data"]["matches_shipped"]
    capsys.readouterr()
    assert main(["compile", "door-open"]) == 2
    assert "ADROIT_DATA" in capsys.readouterr().err
    monkeypatch.setenv("TCDM_ROOT", str(tmp_path / "nowhere"))
    assert main(["compile", "flute-pass1", "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "nowhere" in err and "not a TCDM tree" in err and "unset it" in err
    with pytest.raises(Exception, match="not a TCDM task"):
        catalog.get("nonsense-task")


@pytest.mark.slow
def test_compile_by_id_from_the_tcdm_file(tcdm_tree, monkeypatch, tmp_path, shared_cache, capsys):
    monkeypatch.setenv("TCDM_ROOT", str(tcdm_tree))
    monkeypatch.setenv("TASK_COMPILER_CACHE", str(shared_cache))
    monkeypatch.chdir(tmp_path)
    assert main(["compile", "banana-pass1", "--robot", "dmanus", "--out", str(tmp_path / "out")]) == 0
    assert (tmp_path / "out" / "banana-pass1" / "dmanus" / "LATEST").is_file()
    capsys.readouterr()


@pytest.mark.slow
def test_compile_all_summary(tcdm_tree, tmp_path, shared_cache, monkeypatch):
    """compile-all over a two-task suite (monkeypatched) prints the table; missing data is a row."""
    from task_compiler import compile_all

    monkeypatch.setattr(catalog, "suite", lambda name: [catalog.get("banana-pass1"), catalog.get("door-open")])
    monkeypatch.delenv("ADROIT_DATA", raising=False)
    rows = compile_all.compile_suite("tcdm30", "dmanus", tmp_path / "out", shared_cache, jobs=1, data=resolve.DataPaths(tcdm_root=str(tcdm_tree)))
    assert [(r.task, r.status) for r in rows] == [("banana-pass1", "written"), ("door-open", "no data")]
    table = compile_all.summary(rows, 1.0)
    assert "2 tasks in 1 s: 1 written, 1 no data" in table


@pytest.mark.reference
def test_table4_equals_the_papers_file(reference_data):
    """Every figure entered in the catalog is the one in ../shared's copy of Table 4 (and no row is missing)."""
    rows = [line.rstrip("\n").split("\t") for line in (reference_data / "pgdm" / "table4.tsv").read_text().splitlines() if line and not line.startswith("#")][1:]
    assert len(rows) == 50
    for tid, pre, _traj, succ, err in rows:
        t = catalog.get("dmanus-coffeecan" if tid == "dmanus-coffecan" else tid)
        assert t.paper == (float(succ), float(err)) and t.paper_pregrasp == pre
