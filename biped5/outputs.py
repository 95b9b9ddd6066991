"""Output files of a run: checked before the run starts, written each on its own.

A run can take minutes; an output that cannot be written must be refused before it
starts, and one output that fails must not take the others down with it.
"""

from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path
from typing import Callable

from .errors import Biped5Error


class OutputError(Biped5Error):
    """An output path cannot be written (the message names the option and the reason)."""


def _existing_ancestor(path: Path) -> Path:
    for parent in path.parents:
        if parent.exists():
            return parent
    return Path(path.anchor or ".")


def check_output(path: str | Path | None, option: str, folder: bool = False) -> Path | None:
    """Refuse an output that cannot be written, before any work is done.

    Args:
        path: the output (None: not asked for). Missing parent folders are allowed (they
            are created when writing) if the nearest existing one is a writable folder.
        option: the command-line option that gave it (named in the message).
        folder: the output is a folder (``--plots``) rather than a file.

    Raises:
        OutputError: one line naming ``option``, the path and why it cannot be written.
    """
    if path is None:
        return None
    path = Path(path)
    if path.is_symlink() and not path.exists():
        raise OutputError(f"{option} {path}: a symlink to {os.readlink(path)}, which does not exist")
    if path.exists():
        if folder and not path.is_dir():
            raise OutputError(f"{option} {path}: exists and is not a folder")
        if not folder and path.is_dir():
            raise OutputError(f"{option} {path}: is a folder, a file name is needed")
        if not folder and not os.access(path, os.W_OK):
            raise OutputError(f"{option} {path}: the file exists and is read-only")
    probe_in = path if folder and path.is_dir() else _existing_ancestor(path)
    if not probe_in.is_dir():
        raise OutputError(f"{option} {path}: {probe_in} is a file, not a folder")
    try:  # the only reliable test (root, read-only mounts, /proc): write there
        handle, probe = tempfile.mkstemp(prefix=".biped5-probe-", dir=probe_in)
        os.close(handle)
        os.unlink(probe)
    except OSError as error:
        raise OutputError(f"{option} {path}: cannot write in {probe_in} ({error.strerror})") from None
    return path


def check_distinct(outputs: list[tuple[str, str | Path | None]]) -> None:
    """Refuse two options naming the same file (the later write would replace the first).

    Args:
        outputs: (option, path or None) pairs.
    """
    seen: dict[Path, str] = {}
    for option, path in outputs:
        if path is None:
            continue
        key = Path(path).resolve()
        if key in seen:
            raise OutputError(f"{option} {path}: the same file as {seen[key]}; give each output its own path")
        seen[key] = option


def write_text(path: str | Path, text: str) -> Path:
    """Write ``text`` atomically (to ``NAME.tmp``, then renamed over ``NAME``: a reader
    never sees half a file); parent folders are created. Returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)
    return path


def write_each(writers: list[tuple[str, Path, Callable[[], object]]]) -> int:
    """Call each ``(option, path, write)`` on its own; report each failure in one line on
    stderr and go on with the next. Returns the number of failures."""
    failures = 0
    for option, path, write in writers:
        try:
            write()
        except Exception as error:  # an output failing must not lose the others
            failures += 1
            print(f"biped5: error: {option} {path} not written: {error}", file=sys.stderr)
    return failures
