"""Bundles: the compiler's output and the only contract with the runtime (docs/bundle.md)."""

from task_compiler.bundle.reader import Bundle, read_bundle, resolve_bundle
from task_compiler.bundle.schema import SCHEMA_VERSION

__all__ = ["Bundle", "SCHEMA_VERSION", "read_bundle", "resolve_bundle"]
