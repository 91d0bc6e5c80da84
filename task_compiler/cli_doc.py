"""The command line's reference, generated from the parser: the README's table of commands and
docs/cli.md (every command's ``--help``). ``python -m task_compiler.cli_doc --write`` rewrites both;
``tests/test_cli.py`` checks that they agree with the parser.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
from pathlib import Path

BEGIN, END = "<!-- cli:begin (python -m task_compiler.cli_doc --write) -->", "<!-- cli:end -->"
WIDTH = "100"
TAIL = """Every command takes `--debug` (traceback) and `-v`. Errors are one line naming the file and the
fix, with exit code 2 (`error: raw_data/tasks/x.toml: keyframe times not strictly increasing:
keyframe 2 t = 1.0 <= keyframe 1 t = 1.0; sort the keyframes by time and remove duplicates`).
`TASK` is an embedded task id, a catalog id or a path; `BUNDLE` is a version folder or a
`compiled_tasks/<task>/<robot>` folder (its LATEST).

Environment: `TASK_COMPILER_CACHE` (default `~/.cache/task-compiler`), `TASK_COMPILER_OUTPUT`
(default `./compiled_tasks`), `TASK_COMPILER_RAW_DATA` (default `./raw_data`, else the package's
own), `TCDM_ROOT` (a TCDM clone; default the shipped copy in `raw_data/tcdm`), `GRAB_ROOT` and
`MANO_DIR` (your GRAB and MANO copies), `ADROIT_DATA` (DAPG / D4RL / Minari demonstrations),
`HANDS_ROOT` (the URDF hands), `TASK_COMPILER_REFERENCE` (reference data for the tests),
`TASK_COMPILER_PROGRESS=1|0` (progress bars on or off; default on a terminal).
"""


def _commands() -> list[tuple[str, argparse.ArgumentParser, str]]:
    from task_compiler.cli_args import build_parser

    p = build_parser()
    sub = next(a for a in p._actions if isinstance(a, argparse._SubParsersAction))
    helps = {c.dest: c.help or "" for c in sub._choices_actions}
    return [(name, sp, helps.get(name, "")) for name, sp in sub.choices.items()]


@contextlib.contextmanager
def _width():
    old = os.environ.get("COLUMNS")
    os.environ["COLUMNS"] = WIDTH
    try:
        yield
    finally:
        if old is None:
            del os.environ["COLUMNS"]
        else:
            os.environ["COLUMNS"] = old


def readme_table() -> str:
    """The README's block: one row per command, its help line."""
    rows = ["| command | what it does |", "|---|---|"] + [f"| `task-compiler {n}` | {h} |" for n, _, h in _commands()]
    return "\n".join([BEGIN, *rows, END])


def cli_markdown() -> str:
    """docs/cli.md: every command's full help, then the conventions."""
    parts = ["# Command line", "", "Generated from the parser (`python -m task_compiler.cli_doc --write`); every command's `--help`.", ""]
    with _width():
        for name, sp, h in _commands():
            parts += [f"## {name}", "", h[:1].upper() + h[1:] + ".", "", "```", sp.format_help().rstrip(), "```", ""]
    parts += ["## Conventions", "", TAIL]
    return "\n".join(parts)


def readme_block(text: str) -> str | None:
    """The generated block as it stands in a README's text (None without the markers)."""
    if BEGIN not in text or END not in text:
        return None
    return text[text.index(BEGIN) : text.index(END) + len(END)]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="write the README's command table and docs/cli.md from the parser")
    ap.add_argument("--write", action="store_true", help="rewrite them (default: print docs/cli.md)")
    ap.add_argument("--repo", default=str(Path(__file__).resolve().parent.parent))
    args = ap.parse_args(argv)
    if not args.write:
        print(cli_markdown())
        return 0
    repo = Path(args.repo)
    readme = repo / "README.md"
    text = readme.read_text()
    old = readme_block(text)
    if old is None:
        print(f"error: {readme}: no {BEGIN} ... {END} block; add the two markers where the table goes", file=sys.stderr)
        return 2
    readme.write_text(text.replace(old, readme_table()))
    (repo / "docs" / "cli.md").write_text(cli_markdown())
    return 0


if __name__ == "__main__":
    sys.exit(main())
