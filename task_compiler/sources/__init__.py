"""Sources: one module per input format, each yielding a ``Demonstration``.

A source of kind ``K`` (a task's ``source = "K"``) is the module ``task_compiler.sources.K``, which
defines ``SOURCE``, a ``Source``: what its stage's cache key holds and how it loads. Adding a
source is adding that module; nothing else names the kinds. ``get_source`` imports the module
on first use, so a source module keeps heavy imports inside its functions (a cached compile
computes every key and loads nothing).
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from task_compiler.errors import TaskFileError

if TYPE_CHECKING:
    from task_compiler.cache import StageKey
    from task_compiler.types import Demonstration, TaskSpec


@dataclass(frozen=True)
class Source:
    """One input format behind the source stage.

    kind: the task file's ``source`` value (and the module's name).
    stage_version: bump when the reader's output changes for the same input.
    tools: packages whose installed versions enter the stage key.
    load: the task -> its ``Demonstration``.
    key_config: (task, the objects stage's key) -> what besides the task id and control settings
      identifies the input (file hashes, options).
    follows_objects: the key depends on the objects stage's key (a TCDM file names its object model).
    pregrasp_kind: the paper's category of the source's own pre-grasp: "Labeled" (keyframes, TCDM's
      s_0), "MoCap" (GRAB), "Tele-Op" (ADROIT); GrabNet's predictions are "Learned" whatever the source.
    label_needs_repair: the source's joint label is a recorded state that touches its object or
      breaks the hand's couplings (TCDM's), so even on its own robot it goes through the IK repair.
    from_file: a task file's parsed tables -> the typed config (``TaskSpec.config``); None for a
      source that builds its TaskSpec from data (``task_spec``) and is not written as a task file.
    """

    kind: str
    stage_version: int
    tools: tuple[str, ...]
    load: Callable[[TaskSpec], Demonstration]
    key_config: Callable[[TaskSpec, StageKey | None], dict[str, Any]]
    follows_objects: bool = False
    pregrasp_kind: str = "Labeled"
    label_needs_repair: bool = False
    from_file: Callable[[dict[str, Any], Path], Any] | None = None


def get_source(kind: str, where: Path | None = None) -> Source:
    """The registered source of ``kind`` (its module's ``SOURCE``)."""
    fix = 'use source = "animator" (or compile a TCDM task .npz); a new source is a module task_compiler/sources/<kind>.py defining SOURCE'
    if not kind.isidentifier():
        raise TaskFileError(f"source '{kind}' not supported", where=where, fix=fix)
    name = f"{__name__}.{kind}"
    try:
        module = importlib.import_module(name)
    except ModuleNotFoundError as e:
        if e.name != name:
            raise
        raise TaskFileError(f"source '{kind}' not supported", where=where, fix=fix) from None
    src = getattr(module, "SOURCE", None)
    if not isinstance(src, Source):
        raise TaskFileError(f"source '{kind}' not supported ({name} is a helper, not a source)", where=where, fix=fix)
    return src
