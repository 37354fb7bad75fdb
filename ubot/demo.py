"""The main job (``ubot demo`` / ``make demo``).

Builds uBot-6 and uBot-7, shows each named posture of Sec. 3.2 in a MeshCat
recording and writes the standalone page ``out/demo.html``; then records uBot-7
balancing under the MPC through a 60 N push (``out/balance.html``).  It fails (exit 1)
if a posture's measured floor contacts differ from the ones it should have or the
robot falls.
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
    from .diagrams.balancing import BalanceScenario, simulate_balance

    balance_meshcat = start_meshcat()
    result = simulate_balance(BalanceScenario("ubot7", "mpc", duration=3.0, pushes=[(1.0, 60.0, 0.1)],
                                              commands=[(0.0, 0.0, 0.0), (1.8, 0.5, 0.0)]),
                              meshcat=balance_meshcat, record=True)
    balance_page = write_static_html(balance_meshcat, out.with_name("balance.html"))
    summary = result.summary()
    print(f"wrote {balance_page.resolve()}: uBot-7, MPC, 60 N push at 1 s, then 0.5 m/s; max pitch error "
          f"{summary['max_abs_pitch_error_deg']:.1f} deg, fell: {summary['fell']}")
    if failures:
        print(f"demo FAILED: {len(failures)} posture(s) touch the floor with the wrong bodies")
        return 1
    if result.fell:
        print("demo FAILED: uBot-7 fell while balancing")
        return 1
    return 0
