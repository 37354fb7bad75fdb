"""Writing matplotlib figures (PNG, SVG or PDF by the file's suffix) atomically."""

from __future__ import annotations

import io
from pathlib import Path

from ..fileio import atomic_write_bytes

__all__ = ["save_figure", "FORMATS"]

FORMATS = ("png", "svg", "pdf")


def save_figure(fig, path) -> Path:
    path = Path(path)
    fmt = path.suffix.lstrip(".").lower()
    if fmt not in FORMATS:
        raise ValueError(f"plot output '{path}': give a file ending in {', '.join('.' + f for f in FORMATS)}")
    buf = io.BytesIO()
    fig.savefig(buf, format=fmt, dpi=130)
    return atomic_write_bytes(path, buf.getvalue())
