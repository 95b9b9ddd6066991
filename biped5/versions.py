"""The versions a run was made with: bit-for-bit reruns need the same ones."""

from __future__ import annotations

import functools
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
    versions["biped5_source"] = source_digest()
    return versions


@functools.lru_cache(maxsize=1)
def source_digest() -> str:
    """The first 16 hex digits of the SHA-256 over biped5's own source files (its Python
    modules and the kernel's C++, by path, in path order): the code a run was made with, a
    source tree's commit in effect, whether or not it is a git checkout. A log records it, so
    a rerun can tell whether the code changed since (then rerun it on the code that made it)."""
    package = Path(__file__).resolve().parent
    digest = hashlib.sha256()
    for path in sorted(p for p in package.rglob("*") if p.suffix in (".py", ".cpp", ".hpp")):
        digest.update(path.relative_to(package).as_posix().encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()[:16]


def file_sha256(path: str | Path) -> str:
    """SHA-256 of a file's bytes (the robot description a run used: a log records its path
    and this, so a rerun can tell whether the file changed since)."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()
