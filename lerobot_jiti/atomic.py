"""Atomic file writes: write a temporary sibling, then rename it over the target.

Readers (other training processes, forkserver workers, a user's editor) never see a half-written file, and
a crash mid-write leaves the previous version in place.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from pathlib import Path


def atomic_write(path: Path, write: Callable[[Path], None]) -> None:
    """Call `write(tmp)` on a temporary sibling of `path`, then rename it to `path` (parents are created)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        write(tmp)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def atomic_write_text(path: Path, text: str) -> None:
    atomic_write(path, lambda tmp: tmp.write_text(text))


def write_result(output: Path, result: dict, markdown: str) -> None:
    """A report's result as JSON at `output` and its Markdown table beside it (.md), each atomically."""
    atomic_write_text(output, json.dumps(result, indent=2) + "\n")
    atomic_write_text(Path(output).with_suffix(".md"), markdown)
