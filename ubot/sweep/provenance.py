"""Which code made a row: ``git describe`` (or the package version) and a hash of the
``ubot`` sources, so rows from different code are told apart and a worker running other
code than the driver is refused before it produces anything."""

from __future__ import annotations

import functools
import hashlib
import subprocess
from importlib import metadata
from pathlib import Path

__all__ = ["source_hash", "code_version"]

PACKAGE = Path(__file__).resolve().parents[1]


@functools.lru_cache(maxsize=1)
def source_hash() -> str:
    """SHA-256 (first 16 hex digits) over the relative path and bytes of every
    ``ubot/**/*.py``, in sorted order: equal on two machines iff the sources are equal."""
    h = hashlib.sha256()
    for path in sorted(PACKAGE.rglob("*.py")):
        if "__pycache__" in path.parts:
            continue
        h.update(path.relative_to(PACKAGE).as_posix().encode())
        h.update(b"\0")
        h.update(path.read_bytes())
        h.update(b"\0")
    return h.hexdigest()[:16]


@functools.lru_cache(maxsize=1)
def code_version() -> dict:
    """``{"describe": <git describe --always --dirty, or 'ubot <version>'>, "sources": source_hash()}``."""
    describe = None
    try:
        out = subprocess.run(["git", "describe", "--always", "--dirty"], cwd=PACKAGE, capture_output=True,
                             text=True, timeout=10)
        if out.returncode == 0 and out.stdout.strip():
            describe = out.stdout.strip()
    except (OSError, subprocess.SubprocessError):
        pass
    if describe is None:
        try:
            describe = f"ubot {metadata.version('ubot')}"
        except metadata.PackageNotFoundError:
            describe = "ubot (unversioned)"
    return {"describe": describe, "sources": source_hash()}
