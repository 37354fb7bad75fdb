"""MeshCat helpers: a server that never clashes, recordings, standalone pages."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from pydrake.geometry import Meshcat, MeshcatParams

__all__ = ["start_meshcat", "write_static_html", "atomic_write_text"]


def start_meshcat(port: int | None = None, camera=((2.2, -2.6, 1.4), (0.0, 0.0, 0.35))) -> Meshcat:
    """A MeshCat server; ``port=None`` lets the OS pick a free port (no clashes in tests).

    ``camera`` is (position, target) in world coordinates; the default frames a robot
    standing at the origin.
    """
    meshcat = Meshcat(MeshcatParams(port=0 if port is None else port))
    if camera is not None:
        meshcat.SetCameraPose(camera_in_world=list(camera[0]), target_in_world=list(camera[1]))
    return meshcat


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` to ``path`` through a temporary file and a rename: a reader never
    sees a half-written file, and a failure leaves any old file untouched."""
    path = Path(path)
    if path.is_dir():
        raise IsADirectoryError(f"output path '{path}' is a directory; give a file name")
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def write_static_html(meshcat: Meshcat, path: str | os.PathLike) -> Path:
    """Save MeshCat's current scene (and any published recording) as one offline page."""
    return atomic_write_text(path, meshcat.StaticHtml())
