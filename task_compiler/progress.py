"""Progress reporting for long steps (tqdm on stderr; quiet when not a terminal unless forced)."""

from __future__ import annotations

import os
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager

from tqdm import tqdm

from task_compiler.constants import ENV_PROGRESS  # noqa: F401 - named once there, read (and re-exported) here


def _enabled() -> bool:
    """Bars on a terminal, unless TASK_COMPILER_PROGRESS forces them on (1) or off (0)."""
    v = os.environ.get(ENV_PROGRESS)
    if v == "1":
        return True
    if v == "0":
        return False
    return sys.stderr.isatty()


@contextmanager
def spinner(desc: str) -> Iterator[Callable[[], None]]:
    """A bar of unknown length showing elapsed seconds; call the yielded function to refresh it."""
    bar = tqdm(desc=desc, total=None, disable=not _enabled(), leave=False, bar_format="{desc}: {elapsed}", file=sys.stderr)
    try:
        yield lambda: bar.update(0) or bar.refresh()
    finally:
        bar.close()


def bar(iterable, desc: str, total: int | None = None):
    """tqdm over an iterable, on stderr."""
    return tqdm(iterable, desc=desc, total=total, disable=not _enabled(), leave=False, file=sys.stderr)
