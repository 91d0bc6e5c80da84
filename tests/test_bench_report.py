"""docs/benchmarks.md is the benches' results rendered, and the harness writes what it renders."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent


def test_benchmarks_page_is_the_rendered_results():
    import report

    assert (REPO / "docs" / "benchmarks.md").read_text() == report.render(), "docs/benchmarks.md differs from bench/results: run make bench-report"


def test_results_written_with_header_and_rendered(tmp_path, monkeypatch):
    import _common
    import report

    monkeypatch.setattr(report, "REPO", tmp_path)
    res = _common.Results("probe", "Compiling", "A probe's title", results=tmp_path)
    res.add("widgets per second", 1234.5678, "widgets/s", "one thread")
    res.add("files at parity", "49/50")
    res.add("identical", True)
    path = res.write(raw=[1, 2, 3])
    rec = json.loads(path.read_text())
    for key in ("command", "date", "machine", "cpu", "commit", "versions", "load"):
        assert key in rec, key
    assert rec["raw"] == [1, 2, 3] and rec["section"] == "Compiling"
    (tmp_path / "raw-log.json").write_text(json.dumps({"rows": []}))  # no figures: left out
    page = report.render(tmp_path)
    assert "## Compiling" in page and "### A probe's title" in page
    assert "| widgets per second | 1235 widgets/s (one thread) |" in page
    assert "| files at parity | 49/50 |" in page and "| identical | yes |" in page
    assert "## Stress" not in page  # a section with no results file is left out


def test_results_refuse_what_the_report_cannot_place(tmp_path):
    import _common
    import report

    with pytest.raises(ValueError, match="section"):
        _common.Results("x", "Benchmarks of everything", "t", results=tmp_path)
    empty = _common.Results("x", "Compiling", "t", results=tmp_path)
    with pytest.raises(ValueError, match="no figures"):
        empty.write()
    (tmp_path / "bad.json").write_text("{not json")
    with pytest.raises(SystemExit, match="bad.json"):
        report.render(tmp_path)


def test_units_and_numbers_read_as_written():
    import report

    assert report.value_text({"value": 3.6e-15, "unit": ""}) == "3.6e-15"
    assert report.value_text({"value": 97.3, "unit": "%"}) == "97.3 %"
    assert report.value_text({"value": 12, "unit": "s", "note": "2 workers"}) == "12 s (2 workers)"
    assert report.cell("a | b\nc") == "a \\| b c"
