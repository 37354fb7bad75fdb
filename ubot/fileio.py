"""File output at the bottom of the house: every writer (ATG, .pomdp, maps, benches,
pages) goes through :func:`atomic_write_text`, so no reader ever sees a half-written file."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

__all__ = ["atomic_write_text", "atomic_write_bytes", "read_json_document"]


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` to ``path`` through a temporary file and a rename: a reader never
    sees a half-written file, and a failure leaves any old file untouched."""
    return atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """:func:`atomic_write_text` for bytes (images, archives)."""
    path = Path(path)
    if path.is_dir():
        raise IsADirectoryError(f"output path '{path}' is a directory; give a file name")
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def read_json_document(path: str | os.PathLike, fmt: str, error: type[Exception] = ValueError) -> dict:
    """Read a JSON object whose ``"format"`` field is ``fmt``; ``error`` (named with the file)
    for an unreadable file, bad JSON (with its line) or another format."""
    import json

    path = Path(path)
    try:
        doc = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError) as e:
        raise error(f"{path}: cannot read ({e})") from None
    except json.JSONDecodeError as e:
        raise error(f"{path}: not JSON ({e.msg} at line {e.lineno})") from None
    if not isinstance(doc, dict) or doc.get("format") != fmt:
        raise error(f"{path}: field 'format' must be {fmt!r}")
    return doc
