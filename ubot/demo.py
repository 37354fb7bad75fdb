"""The main job (``ubot demo`` / ``make demo``).

Builds uBot-6 and uBot-7, shows each named posture of Sec. 3.2 in a MeshCat
recording and writes the standalone page ``out/demo.html``.  It fails (exit 1) if a
posture's measured floor contacts differ from the ones it should have.
"""

from __future__ import annotations

import time
from pathlib import Path

from .bench import format_table
from .diagrams.posture_tour import record_posture_tour
from .diagrams.visualize import start_meshcat, write_static_html

__all__ = ["run_demo"]


def run_demo(out: Path = Path("out/demo.html"), serve: float = 0.0) -> int:
    meshcat = start_meshcat()
    start = time.perf_counter()
    station, frames = record_posture_tour(meshcat)
    rows, failures = [], []
    for f in frames:
        ok = f.contacts == f.expected
        if not ok:
            failures.append(f)
        rows.append([f"{f.time:.0f} s", f.robot, f.posture, ", ".join(sorted(c.replace("_collision", "")
                                                                         for c in f.contacts)),
                     "ok" if ok else "MISMATCH"])
    print(format_table(["at", "robot", "posture", "floor contacts (measured)", "check"], rows))
    path = write_static_html(meshcat, out)
    print(f"\nwrote {path.resolve()} ({path.stat().st_size / 1e6:.1f} MB) in "
          f"{time.perf_counter() - start:.1f} s: open it in a browser and press play")
    if serve > 0:
        print(f"live MeshCat at {meshcat.web_url()} for {serve:.0f} s", flush=True)
        time.sleep(serve)
    if failures:
        print(f"demo FAILED: {len(failures)} posture(s) touch the floor with the wrong bodies")
        return 1
    return 0
