"""Where the project's given data lives: ``../shared/`` beside the checkout (read-only).

``UBOT_SHARED`` overrides the folder.  CI lays a copy of ``shared/`` beside its clone,
so the default finds it there too.
"""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["shared_dir"]


def shared_dir(*parts: str) -> Path:
    """``shared/`` (or a path inside it); raises ``FileNotFoundError`` naming where it looked."""
    env = os.environ.get("UBOT_SHARED")
    root = Path(env) if env else Path(__file__).resolve().parents[1].parent / "shared"
    path = root.joinpath(*parts)
    if not path.exists():
        raise FileNotFoundError(f"{path} not found: the project's shared data sits in ../shared beside the "
                                "checkout (set UBOT_SHARED to use another folder)")
    return path
