"""The append-only results file: one JSON object per line, one line per trial.

Rows are written with a single ``write`` per batch (the rows of the tasks that finished
together, :meth:`ResultsFile.append_many`) and then flushed and ``fsync``-ed, so a crash
(driver killed, machine off) loses at most the batch being written, whose trials the
next run runs again.  Opening the
file again reads every row; a last line cut short by such a crash is moved to
``<file>.broken`` and cut from the file, so its trial is simply run again.  A broken
line anywhere else is not a crash's doing and is refused with its line number.  While a
sweep runs, the file is locked (``flock``): a second driver on the same file is refused.

Row fields.  Stable (equal, bit for bit, whichever path ran the trial): ``key``,
``sweep``, ``config``, ``trial``, ``seed``, ``record``.  Volatile (differ between runs
and machines; left out of every comparison): ``code`` (git describe, source hash),
``wall_s``, ``host``, ``pid``, ``finished_utc``, ``volatile`` (timings a trial reports,
e.g. planning time).
"""

from __future__ import annotations

import fcntl
import json
import os
from dataclasses import dataclass
from pathlib import Path

__all__ = ["ResultsFile", "Recovery", "STABLE_FIELDS", "VOLATILE_FIELDS", "stable", "encode_row", "read_rows"]

STABLE_FIELDS = ("key", "sweep", "config", "trial", "seed", "record")
VOLATILE_FIELDS = ("code", "wall_s", "host", "pid", "finished_utc", "volatile")


def stable(row: dict) -> dict:
    """The part of a row that must not depend on where or when the trial ran."""
    return {k: row[k] for k in STABLE_FIELDS}


def encode_row(row: dict) -> bytes:
    """One line of strict JSON (no NaN/Infinity) ending in a newline."""
    try:
        text = json.dumps(row, separators=(",", ":"), allow_nan=False)
    except ValueError as exc:
        raise ValueError(f"trial {row.get('key')!r}: a field is not finite and cannot be written as JSON "
                         f"({exc}); record {row.get('record')!r}") from None
    return (text + "\n").encode()


@dataclass(frozen=True)
class Recovery:
    """A last line cut short: its 1-based number, its bytes, where they were kept."""
    line: int
    nbytes: int
    saved_to: Path

    def __str__(self) -> str:
        return (f"line {self.line} ({self.nbytes} bytes) was cut short, e.g. by a crash while it was written; "
                f"kept in {self.saved_to} and its trial runs again")


class ResultsFile:
    """``with ResultsFile(path, sweep) as rf: rf.rows ...; rf.append(row)``."""

    def __init__(self, path: str | os.PathLike, sweep: str):
        self.path, self.sweep = Path(path), sweep
        self.rows: dict[str, dict] = {}
        self.recovery: Recovery | None = None
        self.duplicates_skipped = 0
        self._fh = None

    # -- opening: lock, read, recover -------------------------------------------------
    def open(self) -> "ResultsFile":
        if self.path.is_dir():
            raise IsADirectoryError(f"results file '{self.path}' is a directory")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fh = open(self.path, "a+b")
        try:
            fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            fh.close()
            raise OSError(f"results file '{self.path}' is locked: another sweep is writing it") from None
        self._fh = fh
        try:
            self._read()
        except BaseException:
            self.close()
            raise
        return self

    def _parse(self, text: bytes) -> dict:
        row = json.loads(text)
        if not isinstance(row, dict):
            raise ValueError("not a JSON object")
        missing = [k for k in STABLE_FIELDS if k not in row]
        if missing:
            raise ValueError(f"missing field(s) {missing}")
        if row["sweep"] != self.sweep:
            raise ValueError(f"field 'sweep' = {row['sweep']!r}, but this is the {self.sweep!r} sweep's file")
        return row

    def _read(self) -> None:
        self._fh.seek(0)
        data = self._fh.read()
        lines = data.split(b"\n")
        complete = data.endswith(b"\n") or not data
        if complete:
            lines = lines[:-1]
        # the last line with content: the only one a crash can have cut short
        last = max((i for i, ln in enumerate(lines) if ln.strip()), default=-1)
        offset = 0
        for i, text in enumerate(lines):
            start, offset = offset, offset + len(text) + 1
            if not text.strip():
                continue
            try:
                row = self._parse(text)
            except (ValueError, UnicodeDecodeError) as exc:  # json.JSONDecodeError is a ValueError
                if i != last:
                    raise ValueError(f"{self.path}:{i + 1}: broken row ({exc}); only the last line can be cut "
                                     "short by a crash, so this file was changed by something else: "
                                     "remove or repair that line") from None
                self._cut(start, data[start:], i + 1)
                return
            if row["key"] in self.rows:
                self.duplicates_skipped += 1
                continue
            self.rows[row["key"]] = row
        if not complete:
            self._write(b"\n")  # the last row is whole; only its newline was lost

    def _cut(self, start: int, broken: bytes, lineno: int) -> None:
        saved = self.path.with_name(self.path.name + ".broken")
        with open(saved, "ab") as f:
            f.write(broken.rstrip(b"\n") + b"\n")
            f.flush()
            os.fsync(f.fileno())
        os.truncate(self.path, start)
        os.fsync(self._fh.fileno())
        self.recovery = Recovery(lineno, len(broken), saved)

    # -- appending ----------------------------------------------------------------------
    def _write(self, data: bytes) -> None:
        self._fh.seek(0, os.SEEK_END)
        self._fh.write(data)
        self._fh.flush()
        os.fsync(self._fh.fileno())

    def append(self, row: dict) -> bool:
        """Write ``row`` unless its key is already in the file; True if written."""
        return self.append_many([row])[0]

    def append_many(self, rows: list[dict]) -> list[bool]:
        """Write every row whose key is not yet in the file (nor earlier in ``rows``) in one
        ``write`` + ``fsync``; per row, True if written.  A row of another sweep refuses the
        whole batch before anything is written."""
        if self._fh is None:
            raise RuntimeError(f"results file '{self.path}' is not open")
        for row in rows:
            if row["sweep"] != self.sweep:
                raise ValueError(f"row {row['key']!r} is from sweep {row['sweep']!r}, not {self.sweep!r}")
        fresh, written = {}, []
        for row in rows:
            new = row["key"] not in self.rows and row["key"] not in fresh
            if new:
                fresh[row["key"]] = row
            else:
                self.duplicates_skipped += 1
            written.append(new)
        if fresh:
            self._write(b"".join(encode_row(r) for r in fresh.values()))
            self.rows.update(fresh)
        return written

    def close(self) -> None:
        if self._fh is not None:
            fcntl.flock(self._fh.fileno(), fcntl.LOCK_UN)
            self._fh.close()
            self._fh = None

    def __enter__(self) -> "ResultsFile":
        return self.open()

    def __exit__(self, *exc) -> None:
        self.close()


def read_rows(path: str | os.PathLike, sweep: str | None = None) -> list[dict]:
    """Every row of a results file, read-only (for plots); a cut-short last line is skipped
    with no change to the file (the next sweep run repairs it)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"results file '{path}' does not exist (run 'ubot sweep' first)")
    data = path.read_bytes().split(b"\n")
    rows, seen = [], set()
    last = max((i for i, ln in enumerate(data) if ln.strip()), default=-1)
    for i, text in enumerate(data):
        if not text.strip():
            continue
        try:
            row = json.loads(text)
            if not isinstance(row, dict) or any(k not in row for k in STABLE_FIELDS):
                raise ValueError(f"not a row (needs fields {list(STABLE_FIELDS)})")
        except ValueError as exc:
            if i == last:
                continue
            raise ValueError(f"{path}:{i + 1}: broken row ({exc})") from None
        if sweep is not None and row["sweep"] != sweep:
            raise ValueError(f"{path}:{i + 1}: field 'sweep' = {row['sweep']!r}, expected {sweep!r}")
        if row["key"] not in seen:
            seen.add(row["key"])
            rows.append(row)
    return rows
