"""Real-time factor of the bare plant: 10 s of simulation at a 1 ms step per robot.

Scenarios: 'passive' (no control at all: released from the balancing posture with
zero torques, the robot falls and comes to rest on the floor) and 'prone' (lying
prone, joints held by Drake's implicit PD).  Later benchmarks compare against these.
"""

from __future__ import annotations

import time

import numpy as np
from tqdm import tqdm

from ..argtypes import finite_float
from . import BenchResult

DESCRIPTION = __doc__
VARIANTS = ("ubot6", "ubot7")
SCENARIOS = ("passive", "prone")
KEYS = {}
for _v in VARIANTS:
    for _s in SCENARIOS:
        KEYS[f"{_v}_{_s}_rtf"] = f"{_v}, {_s}: simulated seconds per wall-clock second"
        KEYS[f"{_v}_{_s}_wall_s"] = f"{_v}, {_s}: wall-clock time of the run [s]"
        KEYS[f"{_v}_{_s}_steps_per_s"] = f"{_v}, {_s}: 1 ms plant steps per wall-clock second"
KEYS["duration_s"] = "simulated time per run [s]"


def add_arguments(parser) -> None:
    parser.add_argument("--duration", type=finite_float(0.0, lo_open=True, what="--duration"), default=10.0,
                        help="simulated seconds per run (default 10)")


def simulate_scenario(variant: str, scenario: str, duration: float) -> dict:
    """Run one scenario; returns wall time, real-time factor and the base's final height."""
    from pydrake.systems.analysis import Simulator

    from ..diagrams.station import MakeUbotStation, RobotConfig, StationConfig, hold_inputs
    from ..plant.postures import apply_posture, posture

    station = MakeUbotStation(StationConfig(robots=[RobotConfig(variant, pd=scenario != "passive")],
                                            sensors=False))
    model = station.models[variant]
    context = station.diagram.CreateDefaultContext()
    plant_context = station.plant.GetMyMutableContextFromRoot(context)
    apply_posture(model, plant_context, posture(model, "balancing" if scenario == "passive" else "prone"))
    hold_inputs(station, context)
    simulator = Simulator(station.diagram, context)
    simulator.Initialize()
    start = time.perf_counter()
    simulator.AdvanceTo(duration)
    wall = time.perf_counter() - start
    z = station.plant.EvalBodyPoseInWorld(plant_context, model.base).translation()[2]
    return {"wall_s": wall, "rtf": duration / wall, "steps_per_s": duration / 1e-3 / wall, "base_z": float(z)}


def run(args) -> BenchResult:
    duration = float(args.duration)
    if not np.isfinite(duration) or duration <= 0:
        raise ValueError(f"--duration = {args.duration} must be a positive number of seconds")
    figures = {"duration_s": duration}
    rows = []
    cases = [(v, s) for v in VARIANTS for s in SCENARIOS]
    for v, s in tqdm(cases, desc="bench plant", unit="run", leave=False):
        r = simulate_scenario(v, s, duration)
        for k in ("rtf", "wall_s", "steps_per_s"):
            figures[f"{v}_{s}_{k}"] = r[k]
        rows.append([v, s, duration, r["wall_s"], r["rtf"], r["steps_per_s"], r["base_z"]])
    return BenchResult(["variant", "scenario", "sim [s]", "wall [s]", "real-time factor", "steps/s",
                        "final base z [m]"], rows, figures)
