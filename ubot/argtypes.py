"""``argparse`` value types for the command line: each refuses a bad value with a one-line
message naming it (argparse then exits with status 2 before anything runs).

Numbers must be finite (``nan`` and ``inf`` are refused) and inside their documented
range; output paths must be writable *before* a simulation starts.
"""

from __future__ import annotations

import argparse
import math
import os
import re
import tempfile
from pathlib import Path

__all__ = ["finite_float", "positive_int", "port", "output_file", "NEGATIVE_VALUE"]

#: Arguments that start like a negative number (``-0.5@1``, ``-60N@1s``) are values, not options.
NEGATIVE_VALUE = re.compile(r"^-(\d|\.\d)")


def _number(text: str, what: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{what} {text!r} is not a number") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"{what} {text!r} must be a finite number")
    return v


def finite_float(lo: float | None = None, hi: float | None = None, lo_open: bool = False, hi_open: bool = False,
                 what: str = "value"):
    """A type for a finite float in [lo, hi] (an open end with ``lo_open`` / ``hi_open``)."""
    def convert(text: str) -> float:
        v = _number(text, what)
        if lo is not None and (v < lo or (lo_open and v == lo)):
            raise argparse.ArgumentTypeError(f"{what} {v:g} must be {'>' if lo_open else '>='} {lo:g}")
        if hi is not None and (v > hi or (hi_open and v == hi)):
            raise argparse.ArgumentTypeError(f"{what} {v:g} must be {'<' if hi_open else '<='} {hi:g}")
        return v

    convert.__name__ = what  # argparse names the type in its messages
    return convert


def positive_int(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if n < 1:
        raise argparse.ArgumentTypeError(f"{n} must be >= 1")
    return n


def port(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"port {text!r} is not an integer") from None
    if not 1024 <= n <= 65535:  # MeshCat refuses (aborts on) privileged ports
        raise argparse.ArgumentTypeError(f"port {n} must be within 1024..65535")
    return n


def output_file(text: str) -> str:
    """A file path that can be written now: not a directory, and its folder (or the
    nearest existing ancestor, the folders being created on writing) takes a new file."""
    if not text.strip():
        raise argparse.ArgumentTypeError("empty output path")
    path = Path(text)
    if path.is_dir():
        raise argparse.ArgumentTypeError(f"output path '{text}' is a directory; give a file name")
    folder = path.parent if str(path.parent) else Path(".")
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    if not folder.is_dir():
        raise argparse.ArgumentTypeError(f"cannot write '{text}': '{folder}' is not a directory")
    try:
        fd, probe = tempfile.mkstemp(dir=folder, prefix=".ubot-write-check.")
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise argparse.ArgumentTypeError(f"cannot write '{text}': {exc.strerror or exc} in '{folder}'") from None
    if path.exists() and not os.access(path, os.W_OK):
        raise argparse.ArgumentTypeError(f"cannot write '{text}': the file is read-only")
    return text
