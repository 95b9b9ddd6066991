"""The writers every study shares: atomic JSON, CSV and text (markdown) files.

Each file is written to ``NAME.tmp`` and renamed over ``NAME``, so a study interrupted
mid-write (or read while it runs) never leaves a truncated table. Parent folders are
created as needed.
"""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path
from typing import Any, Callable, Iterable, Sequence

from ..nmpc import MODES
from ..outputs import write_text

__all__ = ["mode_rank", "write_text", "write_json", "write_csv"]


def mode_rank(mode: str) -> int:
    """Sort key of a controller mode in the tables: MODES order, unknown modes last."""
    return MODES.index(mode) if mode in MODES else 99


def write_json(path: str | Path, data: Any, indent: int = 1, default: Callable[[Any], Any] | None = float,
               allow_nan: bool = True) -> Path:
    """Write ``data`` as JSON atomically; ``default`` converts what json cannot (numpy
    scalars: ``float``, the push sweep's choice; the bench passes its own)."""
    return write_text(path, json.dumps(data, indent=indent, default=default, allow_nan=allow_nan))


def write_csv(path: str | Path, records: Iterable[dict], columns: Sequence[str]) -> Path:
    """Write the records as CSV rows of ``columns`` in the given order (None as an empty
    cell, other keys left out) atomically."""
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=columns, extrasaction="ignore", lineterminator="\n")
    writer.writeheader()
    for record in records:
        writer.writerow({k: ("" if record.get(k) is None else record.get(k)) for k in columns})
    return write_text(path, buffer.getvalue())
