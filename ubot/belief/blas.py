"""Run the point-based solvers with one BLAS thread (:func:`blas_threads`).

Their products are small (an ARcube ORIENT backup multiplies a 231 x 50 block by a few
hundred vectors), but numpy's OpenBLAS hands some of them to a second thread, whose
start-up and spin-waiting cost more than they save: on this 2-core machine, shared with
other work, a fresh HSVI on the ARcube ORIENT task (Sec. 5.3.4) ran 16 trials in 2 CPU-s
with two BLAS threads (``time.process_time`` adds the spinning thread's time) and 2.06
wall-s, against 43 trials in 0.9 s on either clock with one.  A single thread is also
what a single-threaded reference solver (SARSOP) is compared with.

The thread count is set through OpenBLAS's own ``*_set_num_threads`` entry points (as
``threadpoolctl`` does, which is not a dependency here), found in the OpenBLAS libraries
this process has loaded; where there are none (another BLAS) :func:`blas_threads` does
nothing.
"""

from __future__ import annotations

import ctypes
from contextlib import contextmanager

__all__ = ["blas_threads"]

#: (get, set) entry points by build: plain OpenBLAS, its 64-bit-integer build, and the
#: ``scipy_openblas`` builds numpy and scipy bundle
_NAMES = [("openblas_get_num_threads", "openblas_set_num_threads"),
          ("openblas_get_num_threads64_", "openblas_set_num_threads64_"),
          ("scipy_openblas_get_num_threads64_", "scipy_openblas_set_num_threads64_"),
          ("scipy_openblas_get_num_threads", "scipy_openblas_set_num_threads")]

_by_path: dict = {}  # library path -> (get, set), or None if it has neither


def _loaded_openblas() -> list:
    """(get, set) functions of every OpenBLAS library mapped into this process (Linux:
    ``/proc/self/maps``, read afresh each time so that a library loaded later is found;
    elsewhere none are)."""
    import numpy  # noqa: F401  (loads numpy's OpenBLAS, if it has one)

    try:
        with open("/proc/self/maps") as f:
            paths = {line.split()[-1] for line in f if "openblas" in line.lower()}
    except OSError:
        return []
    for path in sorted(paths - _by_path.keys()):
        _by_path[path] = None
        if not path.startswith("/"):
            continue
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for get, put in _NAMES:
            if hasattr(lib, get) and hasattr(lib, put):
                g, s = getattr(lib, get), getattr(lib, put)
                g.restype, g.argtypes = ctypes.c_int, []
                s.restype, s.argtypes = None, [ctypes.c_int]
                _by_path[path] = (g, s)
                break
    return [_by_path[p] for p in sorted(paths) if _by_path.get(p) is not None]


@contextmanager
def blas_threads(n: int | None = 1):
    """Within the block OpenBLAS uses at most ``n`` threads (``None``: leave it alone); the
    previous counts are restored on leaving.  Scipy's OpenBLAS is covered only once scipy
    has loaded it (before the block is entered)."""
    libs = [] if n is None else _loaded_openblas()
    before = [get() for get, _ in libs]
    try:
        for (_, put), k in zip(libs, before):
            if k > n:
                put(n)
        yield
    finally:
        for (_, put), k in zip(libs, before):
            if k > n:
                put(k)
