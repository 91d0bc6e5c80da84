"""The README's promises: its Python example runs as written, and its command table and
docs/cli.md are the parser's."""

from __future__ import annotations

import re

import pytest

from task_compiler import cli_doc
from tests.conftest import REPO


def _python_block() -> str:
    text = (REPO / "README.md").read_text()
    section = text[text.index("## In Python") :]
    return re.search(r"```python\n(.*?)```", section, re.S).group(1)


def test_the_cli_reference_is_the_parsers():
    """README's table and docs/cli.md, as `python -m task_compiler.cli_doc --write` makes them."""
    assert cli_doc.readme_block((REPO / "README.md").read_text()) == cli_doc.readme_table()
    assert (REPO / "docs" / "cli.md").read_text() == cli_doc.cli_markdown()
    for name in ("compile", "train", "eval", "sweep", "plan", "retarget"):
        assert f"`task-compiler {name}`" in cli_doc.readme_table()
    assert "--tcdm-root" in cli_doc.cli_markdown() and "--preset" in cli_doc.cli_markdown()


def test_readme_and_docs_stay_short_and_in_the_products_voice():
    text = (REPO / "README.md").read_text()
    assert len(text.splitlines()) <= 200
    for p in [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]:
        hits = [line for line in p.read_text().splitlines() if re.search(r"(?i)session|this issue", line)]
        assert not hits, (p.name, hits[:3])


@pytest.mark.slow
def test_the_python_example_runs(tmp_path, monkeypatch, shared_cache, capsys):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("TASK_COMPILER_CACHE", str(shared_cache))
    exec(compile(_python_block(), "README.md", "exec"), {"__name__": "readme"})
    out = capsys.readouterr().out
    assert re.search(r"success \d\.\d\d, error \d+\.\d mm", out) and "policy:" in out
    assert (tmp_path / "runs" / "demo" / "policy.zip").is_file()
