"""MeshCat helpers: a server that never clashes, recordings, standalone pages."""

from __future__ import annotations

import os
from pathlib import Path

from pydrake.geometry import Meshcat, MeshcatParams

from ..fileio import atomic_write_text

__all__ = ["start_meshcat", "write_static_html"]


def start_meshcat(port: int | None = None, camera=((2.2, -2.6, 1.4), (0.0, 0.0, 0.35))) -> Meshcat:
    """A MeshCat server; ``port=None`` lets the OS pick a free port (no clashes in tests).

    ``camera`` is (position, target) in world coordinates; the default frames a robot
    standing at the origin.
    """
    meshcat = Meshcat(MeshcatParams(port=0 if port is None else port))
    if camera is not None:
        meshcat.SetCameraPose(camera_in_world=list(camera[0]), target_in_world=list(camera[1]))
    return meshcat


def write_static_html(meshcat: Meshcat, path: str | os.PathLike) -> Path:
    """Save MeshCat's current scene (and any published recording) as one offline page."""
    return atomic_write_text(path, meshcat.StaticHtml())
