"""The versions a run was made with: bit-for-bit reruns need the same ones."""

from __future__ import annotations

import hashlib
from importlib import metadata
from pathlib import Path

#: Distributions whose versions decide a run's numbers.
DISTRIBUTIONS = ("biped5", "pin", "proxsuite", "numpy")


def software_versions() -> dict[str, str]:
    """{name: version} of biped5 and the libraries that compute a walk ("unknown" when a
    distribution's metadata is missing, e.g. a source tree on ``PYTHONPATH``)."""
    versions = {}
    for name in DISTRIBUTIONS:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = "unknown"
    return versions


def file_sha256(path: str | Path) -> str:
    """SHA-256 of a file's bytes (the robot description a run used: a log records its path
    and this, so a rerun can tell whether the file changed since)."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()
