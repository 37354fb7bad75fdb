"""Real-time factor of every Table 3.3 transition and of prone-scooting (uBot-6, full contact simulation).

The six transitions run as one chain (balancing -> 4-point hand -> prone -> 4-point
elbow -> prone -> 4-point hand -> balancing), each starting where the last one ended;
then a straight scoot in the 4-point elbow stance at the experiments' 0.625 m/s
(Sec. 3.3.4).  Besides speed, each row reports whether the target posture was reached
(measured floor contacts), and the largest peak and RMS arm torque as multiples of
Table 3.2's continuous torque (the transitions allow 1.5x peaks).  The baseline is
the bare plant lying prone with its joints held (``ubot bench plant``): the ratio says
what the controllers and the moving contacts cost.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.math import RigidTransform
from tqdm import tqdm

from ..plant.posture_graph import TABLE_3_3
from ..argtypes import finite_float
from . import BenchResult

DESCRIPTION = __doc__
CHAIN = (("balancing", "four_point_hand"), ("four_point_hand", "prone"), ("prone", "four_point_elbow"),
         ("four_point_elbow", "prone"), ("prone", "four_point_hand"), ("four_point_hand", "balancing"))


def _key(a: str, b: str) -> str:
    return f"{a}_to_{b}"


KEYS = {}
for _a, _b in CHAIN:
    _k = _key(_a, _b)
    KEYS[f"{_k}_rtf"] = f"{_a} -> {_b}: simulated seconds per wall-clock second"
    KEYS[f"{_k}_sim_s"] = (f"{_a} -> {_b}: design duration [s]: the references' length at the speed limit "
                          "(a fifth of Table 3.2's joint speeds; not Table 3.3's time)")
    KEYS[f"{_k}_executed_s"] = (f"{_a} -> {_b}: measured duration [s]: until the supervisor's last phase of it "
                                "converged")
    KEYS[f"{_k}_contacts_reached_s"] = (f"{_a} -> {_b}: measured: simulated time until the floor contacts were the "
                                        "target's for good [s] (-1: never)")
    KEYS[f"{_k}_reached"] = f"{_a} -> {_b}: 1 if the measured floor contacts are the target's, else 0"
    KEYS[f"{_k}_peak_torque_ratio"] = f"{_a} -> {_b}: largest |arm torque| / continuous torque"
    KEYS[f"{_k}_rms_torque_ratio"] = f"{_a} -> {_b}: largest RMS arm torque / continuous torque"
    KEYS[f"{_k}_work_J"] = f"{_a} -> {_b}: positive mechanical work of the actuators [J]"
    KEYS[f"{_k}_work_vs_table_3_3"] = f"{_a} -> {_b}: that work / Table 3.3's mean (electrical) energy"
KEYS.update({
    "scoot_rtf": "straight scoot: simulated seconds per wall-clock second",
    "scoot_sim_s": "straight scoot: planned duration [s] (distance / speed), simulated",
    "scoot_distance_m": "straight scoot: distance driven by the axle [m]",
    "scoot_heading_drift_deg": "straight scoot: heading change [deg]",
    "chain_rtf": "all six transitions: simulated seconds per wall-clock second",
    "baseline_prone_rtf": "baseline: bare plant lying prone, joints held (bench plant)",
    "chain_vs_baseline": "chain_rtf / baseline_prone_rtf",
    "transition_duration_rel_error_max": "largest |measured mean duration - Table 3.3's mean| / Table 3.3's mean over "
                                         "the six edges (measured over --perturbed starts)",
    "transition_duration_std_min_s": "smallest spread (std) of an edge's measured duration over the perturbed "
                                     "starts [s]: > 0 shows the durations are not a timer",
    "perturbed_runs": "runs of every edge from its own perturbed start (the duration statistics)",
    "perturbed_failures": "edge runs from perturbed starts that did not reach their target (left out of the means)",
    "perturbed_timeouts": "edge runs that reached their target but had a phase end on the supervisor's timeout "
                          "(left out of the means: their length is the timer's)",
    "perturbed_lift_max_m": "largest lift of a perturbed start out of the floor [m] (its arms moved into it)",
})
for _a, _b in CHAIN:
    _k = _key(_a, _b)
    KEYS[f"{_k}_executed_mean_s"] = (f"{_a} -> {_b}: measured duration, mean over the perturbed starts that "
                                     "reached the target [s] (-1: fewer than two did)")
    KEYS[f"{_k}_executed_std_s"] = f"{_a} -> {_b}: measured duration, std over those starts [s] (-1: fewer than two)"


def add_arguments(parser) -> None:
    parser.add_argument("--scoot-distance", type=finite_float(0.0, lo_open=True, what="--scoot-distance"), default=2.0,
                        help="straight scoot length [m] (default 2)")
    parser.add_argument("--perturbed", type=int, default=5,
                        help="runs of every edge from its source posture with every shoulder and elbow joint moved by "
                             f"U(-{PERTURBATION}, {PERTURBATION}) rad, seeded (default 5): each edge's measured "
                             "duration, mean +- std, beside Table 3.3")
    parser.add_argument("--seed", type=int, default=0, help="seed of the start perturbations (default 0)")


#: [rad] the perturbed starts move every arm joint by U(-PERTURBATION, PERTURBATION)
PERTURBATION = 0.1


class _PerturbedStarts:
    """Starts of a posture with every shoulder and elbow joint moved by U(-PERTURBATION,
    PERTURBATION) rad ([q; v]), lifted so that nothing starts inside the floor: a perturbed arm
    can put a hand up to 6 cm into it (the head is left alone: tilted 0.1 rad prone it starts
    in the floor).  The penetration is the scene graph's, on a station of the same robot."""

    def __init__(self, rng):
        from ..diagrams.station import MakeUbotStation, StationConfig

        self.rng = rng
        self.station = MakeUbotStation(StationConfig(sensors=False))
        self.context = self.station.diagram.CreateDefaultContext()
        self.lifts = []  # [m] how far each start was raised

    def __call__(self, name: str) -> np.ndarray:
        from ..plant.postures import apply_posture, posture

        plant = self.station.plant
        model = next(iter(self.station.models.values()))
        ctx = plant.GetMyMutableContextFromRoot(self.context)
        apply_posture(model, ctx, posture(model, name))
        arms = [n for n in model.actuated_joints if "shoulder" in n or "elbow" in n]
        model.set_joint_positions(ctx, {n: model.joint(n).get_angle(ctx)
                                        + float(self.rng.uniform(-PERTURBATION, PERTURBATION)) for n in arms})
        query = plant.get_geometry_query_input_port().Eval(ctx)
        depth = max([p.depth for p in query.ComputePointPairPenetration()], default=0.0)
        if depth > 5e-4:
            X = plant.GetFreeBodyPose(ctx, model.base)
            plant.SetFreeBodyPose(ctx, model.base, RigidTransform(X.rotation(), X.translation() + [0, 0, depth]))
        self.lifts.append(max(depth, 0.0))
        return plant.GetPositionsAndVelocities(ctx, model.instance).copy()


def _heading(plant, model, state) -> float:
    ctx = plant.CreateDefaultContext()
    plant.SetPositionsAndVelocities(ctx, model.instance, state)
    R = plant.EvalBodyPoseInWorld(ctx, model.base).rotation().matrix()
    f = np.cross(R[:, 1], [0.0, 0.0, 1.0])
    return math.atan2(f[1], f[0])


def run(args) -> BenchResult:
    from ..diagrams.postures import simulate_steps
    from ..plant.build import make_plant
    from ..systems.scooting import EXPERIMENT_SCOOT_SPEED
    from ..systems.transitions import TransitionLibrary
    from .plant import simulate_scenario

    distance = float(args.scoot_distance)
    if not (math.isfinite(distance) and 0 < distance <= 20):
        raise ValueError(f"--scoot-distance = {args.scoot_distance} must be in (0, 20] m")
    plant, _, model = make_plant("ubot6")
    lib = TransitionLibrary(model)
    figures, rows = {}, []
    with tqdm(total=3, desc="bench postures", unit="run", leave=False) as bar:
        chain = simulate_steps("ubot6", [lib.plan(a, b) for a, b in CHAIN])
        bar.update()
        for s in chain.steps:
            k = _key(s.source, s.target)
            peak, rms = s.worst_joint("peak"), s.worst_joint("rms")
            table_energy = TABLE_3_3[(s.source, s.target)][0]
            figures.update({f"{k}_rtf": s.real_time_factor, f"{k}_sim_s": s.planned_duration,
                            f"{k}_executed_s": s.executed_duration,
                            f"{k}_contacts_reached_s": -1.0 if s.measured_duration is None else s.measured_duration,
                            f"{k}_reached": float(s.reached), f"{k}_peak_torque_ratio": peak[1],
                            f"{k}_rms_torque_ratio": rms[1], f"{k}_work_J": s.mechanical_energy,
                            f"{k}_work_vs_table_3_3": s.mechanical_energy / table_energy})
            rows.append([f"{s.source} -> {s.target}", f"{s.table_3_3_time:.2f}", s.planned_duration,
                         "-" if s.measured_duration is None else round(s.measured_duration, 2), s.wall_time,
                         s.real_time_factor, "yes" if s.ok else "NO", f"{peak[1]:.2f} ({peak[0]})",
                         f"{rms[1]:.2f} ({rms[0]})", f"{s.mechanical_energy:.0f} / {table_energy:.0f}"])
        run_s = simulate_steps("ubot6", [lib.scoot(distance)], settle=0.0)
        bar.update()
        s = run_s.steps[0]
        xy = []
        for k in (0, run_s.robot_state.shape[1] - 1):
            ctx = plant.CreateDefaultContext()
            plant.SetPositionsAndVelocities(ctx, model.instance, run_s.robot_state[:, k])
            xy.append(plant.EvalBodyPoseInWorld(ctx, model.base).translation()[:2])
        drift = math.degrees(_heading(plant, model, run_s.robot_state[:, -1])
                             - _heading(plant, model, run_s.robot_state[:, 0]))
        figures.update({"scoot_rtf": s.real_time_factor, "scoot_sim_s": s.planned_duration,
                        "scoot_distance_m": float(np.linalg.norm(xy[1] - xy[0])), "scoot_heading_drift_deg": drift})
        rows.append([f"scoot {distance:.1f} m at {EXPERIMENT_SCOOT_SPEED} m/s", "-", s.planned_duration, "-", s.wall_time,
                     s.real_time_factor, "yes" if s.ok else "NO", f"{s.worst_joint('peak')[1]:.2f}",
                     f"{s.worst_joint('rms')[1]:.2f}", f"{s.mechanical_energy:.0f} / -"])
        base = simulate_scenario("ubot6", "prone", 5.0)["rtf"]
        bar.update()
    sim = sum(s.executed_duration for s in chain.steps)
    wall = sum(s.wall_time for s in chain.steps)
    figures.update({"chain_rtf": sim / wall, "baseline_prone_rtf": base, "chain_vs_baseline": sim / wall / base})
    if not 2 <= args.perturbed <= 50:
        raise ValueError(f"--perturbed = {args.perturbed} must be in 2..50")
    rng = np.random.default_rng(args.seed)
    measured: dict = {}
    failed, timed_out = 0, 0
    starts = _PerturbedStarts(rng)
    with tqdm(total=args.perturbed * len(CHAIN), desc="perturbed starts", unit="run", leave=False) as bar:
        for _ in range(args.perturbed):
            for a, b in CHAIN:  # each edge from its own perturbed source posture
                st = simulate_steps("ubot6", [lib.plan(a, b)], initial_state=starts(a)).steps[0]
                failed += not st.ok
                timed_out += st.ok and st.timeouts > 0
                # a run that reached its target only after a phase timed out is the timer's length: left out
                measured.setdefault((a, b), []).append(st.executed_duration if st.ok and not st.timeouts else math.nan)
                bar.update()
    errs, stds = [], []
    for (a, b), v in measured.items():
        k = _key(a, b)
        ok = np.array([d for d in v if math.isfinite(d)])  # the runs that reached their target
        mean, std = (float(np.mean(ok)), float(np.std(ok, ddof=1))) if len(ok) >= 2 else (-1.0, -1.0)
        figures[f"{k}_executed_mean_s"], figures[f"{k}_executed_std_s"] = mean, std
        t33 = TABLE_3_3[(a, b)][2]
        if mean > 0:
            errs.append(abs(mean - t33) / t33)
            stds.append(std)
        rows.append([f"{a} -> {b}, {args.perturbed} perturbed starts", f"{t33:.2f}", f"{mean:.2f} +- {std:.2f}",
                     "-", "-", "-", "-", "", "", ""])
    figures["transition_duration_rel_error_max"] = float(max(errs)) if errs else -1.0
    figures["transition_duration_std_min_s"] = float(min(stds)) if stds else -1.0
    figures["perturbed_runs"] = float(args.perturbed)
    figures["perturbed_failures"] = float(failed)
    figures["perturbed_timeouts"] = float(timed_out)
    figures["perturbed_lift_max_m"] = float(max(starts.lifts))
    rows.append(["all six transitions", "-", sim, "-", wall, sim / wall, "yes" if chain.ok else "NO", "", "", ""])
    notes = [f"baseline (bare plant prone, joints held): real-time factor {base:.2f}; "
             f"the transition chain runs at {sim / wall / base:.2f} of it",
             f"scoot heading drift {drift:.3f} deg over {figures['scoot_distance_m']:.2f} m"]
    notes.append("work: positive mechanical work of the actuators; Table 3.3 lists the electrical energy "
                 "drawn, which adds motor and drive losses")
    notes.append(f"measured durations (references at a fifth of Table 3.2's joint speeds, slowed by the "
                 f"supervisor's governor when the robot lags; a step ends when its last phase has converged): "
                 f"at most {100 * figures['transition_duration_rel_error_max']:.0f}% from Table 3.3, smallest "
                 f"spread {figures['transition_duration_std_min_s']:.3f} s over {args.perturbed} perturbed starts "
                 f"of each edge ({failed} failed, {timed_out} ended a phase on a timeout: both left out; starts lifted out of the floor by up to {100 * max(starts.lifts):.1f} cm). Table 3.3 is the comparison only: the thesis's controllers "
                 "moved each edge at its own pace, ours move every edge at one speed limit")
    return BenchResult(["transition", "Table 3.3 [s]", "planned [s]", "contacts reached [s]", "wall [s]",
                        "real-time factor",
                        "reached", "peak torque / cont.", "RMS torque / cont.", "work / Table 3.3 [J]"],
                       rows, figures, notes)
