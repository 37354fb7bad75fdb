"""Postural transitions and scooting in the full contact simulation (Sec. 3.2.5, 3.3.2).

``MakePostureDiagram`` wires

    station (plant + sensors, optional box obstacles)
      -> BalanceEstimator -> PostureSupervisor -> wheel torques -> plant actuation
      -> ComCompensator  -^                   -> implicit-PD targets (desired state)
      -> ContactMonitor (contact results at 100 Hz: what touches the floor and the obstacles)

and :func:`simulate_steps` runs a sequence of :class:`~ubot.systems.transitions.Transition` s
from its first source posture, returning per step its planned (scheduled) duration, the
measured time at which the floor contacts became the target's for good, the measured floor
contacts at the end, every robot geometry that touched the floor or an obstacle on the way,
and the wall time.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import QueryObject
from pydrake.multibody.plant import ContactResults
from pydrake.multibody.tree import BodyIndex
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import LogVectorOutput

from ..plant.postures import apply_posture, posture
from ..systems.supervisor import PostureSupervisor
from ..systems.transitions import INTERMITTENT_TORQUE, Transition
from .balancing import AddBalanceSensing, ConnectWheelTorques
from .station import BoxObstacle, MakeUbotStation, RobotConfig, StationConfig

#: [s] how often simulate_steps asks the supervisor whether a step has ended
STEP_POLL = 0.01

__all__ = ["ContactMonitor", "PostureDiagram", "StepResult", "PostureRun", "MakePostureDiagram",
           "simulate_steps", "table_obstacles"]


class _History:
    """An append-only record kept in a context's abstract state.  Immutable as seen from each
    context: it is ``shared[:n]``, and a copy of the context (Drake clones abstract values with
    ``copy.deepcopy``) shares the same storage cheaply; a context that appends after another
    already has (a reset, a copied context run on) takes its own copy first, so histories never mix."""

    def __init__(self, shared=None, n: int = 0):
        self._shared = [] if shared is None else shared
        self._n = n

    def __deepcopy__(self, memo):
        return self

    def appended(self, item) -> "_History":
        if len(self._shared) == self._n:
            self._shared.append(item)
            return _History(self._shared, self._n + 1)
        return _History(self._shared[:self._n] + [item], self._n + 1)

    def items(self) -> list:
        return self._shared[:self._n]


class ContactMonitor(LeafSystem):
    """Samples the plant's contact results at ``rate`` Hz and records, per sample, the
    robot geometries touching the floor and those touching any obstacle, and (with the
    scene graph's ``query_object`` connected) the robot's clearance to the obstacles.  The
    records live in the context (abstract state), so a reset or a second context starts
    with none: read them with :meth:`samples` and :meth:`clearances`."""

    #: clearances beyond this [m] are recorded as this
    CLEARANCE_RANGE = 1.0
    #: clearances are computed only up to this many obstacle geometries (each costs a
    #: distance query per robot geometry at 20 Hz; a map has a hundred boxes)
    CLEARANCE_MAX_OBSTACLES = 8

    def __init__(self, plant, scene_graph, robot_instance, obstacle_names=(), rate: float = 100.0):
        super().__init__()
        inspector = scene_graph.model_inspector()
        self._robot = {}
        mine = set(plant.GetBodyIndices(robot_instance))
        for index in mine:
            for gid in plant.GetCollisionGeometriesForBody(plant.get_body(index)):
                self._robot[gid] = inspector.GetName(gid).split("::")[-1]
        # the obstacles by name, on the world body or on a body welded to it
        # (StationConfig.obstacles_on_welded_body); the world's other geometry is the floor
        self._ground, self._obstacles = set(), set()
        world = plant.world_body().index()
        for i in range(plant.num_bodies()):
            index = plant.get_body(BodyIndex(i)).index()
            if index in mine:
                continue
            for gid in plant.GetCollisionGeometriesForBody(plant.get_body(index)):
                name = inspector.GetName(gid).split("::")[-1]
                if name in obstacle_names:
                    self._obstacles.add(gid)
                elif index == world:
                    self._ground.add(gid)
        self._input = self.DeclareAbstractInputPort("contact_results", AbstractValue.Make(ContactResults()))
        self._query = self.DeclareAbstractInputPort("query_object", AbstractValue.Make(QueryObject()))
        # (time, floor contacts, obstacle contacts) and (time, smallest signed distance [m] to any obstacle)
        self._samples = self.DeclareAbstractState(AbstractValue.Make(_History()))
        self._clearances = self.DeclareAbstractState(AbstractValue.Make(_History()))
        self.DeclarePeriodicUnrestrictedUpdateEvent(1.0 / rate, 0.0, self._sample)

    def contacts(self, results) -> tuple[frozenset, frozenset]:
        """(robot geometries on the floor, robot geometries on obstacles) in ``results``."""
        floor, obstacle = set(), set()
        for i in range(results.num_point_pair_contacts()):
            pair = results.point_pair_contact_info(i).point_pair()
            for a, b in ((pair.id_A, pair.id_B), (pair.id_B, pair.id_A)):
                if a in self._robot:
                    if b in self._ground:
                        floor.add(self._robot[a])
                    elif b in self._obstacles:
                        obstacle.add(self._robot[a])
        return frozenset(floor), frozenset(obstacle)

    def samples(self, context) -> list[tuple[float, frozenset, frozenset]]:
        """The samples so far in ``context`` (the monitor's own or the root diagram's)."""
        return context.get_abstract_state(self._samples).get_value().items()

    def clearances(self, context) -> list[tuple[float, float]]:
        return context.get_abstract_state(self._clearances).get_value().items()

    def _sample(self, context, state) -> None:
        floor, obstacle = self.contacts(self._input.Eval(context))
        t = context.get_time()
        samples = context.get_abstract_state(self._samples).get_value().appended((t, floor, obstacle))
        state.get_mutable_abstract_state(self._samples).set_value(samples)
        if (self._obstacles and len(self._obstacles) <= self.CLEARANCE_MAX_OBSTACLES and self._query.HasValue(context)
                and samples._n % 5 == 1):  # 20 Hz
            query = self._query.Eval(context)
            d = [query.ComputeSignedDistancePairClosestPoints(a, b).distance
                 for a in self._robot for b in self._obstacles]
            gaps = context.get_abstract_state(self._clearances).get_value()
            state.get_mutable_abstract_state(self._clearances).set_value(
                gaps.appended((t, min(min(d), self.CLEARANCE_RANGE))))


@dataclass
class PostureDiagram:
    diagram: object
    station: object
    supervisor: PostureSupervisor
    monitor: ContactMonitor
    loggers: dict
    model: object


def table_obstacles(x_near: float, depth: float = 0.8, width: float = 1.2, height: float = 0.50,
                    top: float = 0.04, leg: float = 0.05) -> list[BoxObstacle]:
    """A table (Fig. 6.1): a top ``height`` m high over [x_near, x_near + depth] x
    [-width/2, width/2] on four legs at its corners."""
    if not (height > top > 0 and depth > 2 * leg and width > 2 * leg):
        raise ValueError(f"table_obstacles: height = {height}, top = {top}, depth = {depth}, "
                         f"width = {width}, leg = {leg} do not make a table")
    xs = (x_near + leg / 2, x_near + depth - leg / 2)
    ys = (-width / 2 + leg / 2, width / 2 - leg / 2)
    out = [BoxObstacle("table_top", (depth, width, top), (x_near + depth / 2, 0.0, height - top / 2))]
    for i, (x, y) in enumerate((x, y) for x in xs for y in ys):
        out.append(BoxObstacle(f"table_leg_{i}", (leg, leg, height - top), (x, y, (height - top) / 2)))
    return out


def MakePostureDiagram(variant: str, steps: list[Transition], obstacles: list[BoxObstacle] | None = None,
                       meshcat=None, log_period: float = 0.01, ground_friction: float = 1.0,
                       obstacles_on_welded_body: bool = False) -> PostureDiagram:
    builder = DiagramBuilder()
    obstacles = list(obstacles or [])
    robot = RobotConfig(variant, name="ubot", intermittent_torque_factor=INTERMITTENT_TORQUE)
    station = MakeUbotStation(StationConfig(robots=[robot], obstacles=obstacles, ground_friction=ground_friction,
                                            obstacles_on_welded_body=obstacles_on_welded_body), meshcat)
    builder.AddNamedSystem("station", station.diagram)
    sd, model, plant = station.diagram, station.models["ubot"], station.plant
    scratch = plant.CreateDefaultContext()
    apply_posture(model, scratch, posture(model, steps[0].source))
    estimator, compensator, _ = AddBalanceSensing(builder, station, "ubot", scratch)
    supervisor = builder.AddNamedSystem("supervisor", PostureSupervisor(model, steps))
    builder.Connect(estimator.GetOutputPort("planar_state"), supervisor.GetInputPort("planar_state"))
    builder.Connect(compensator.GetOutputPort("planar_params"), supervisor.GetInputPort("planar_params"))
    builder.Connect(compensator.GetOutputPort("pitch_setpoint"), supervisor.GetInputPort("pitch_setpoint"))
    builder.Connect(sd.GetOutputPort("ubot.wheel_encoders"), supervisor.GetInputPort("wheel_encoders"))
    builder.Connect(sd.GetOutputPort("ubot.state"), supervisor.GetInputPort("state"))

    ConnectWheelTorques(builder, station, "ubot", supervisor.GetOutputPort("wheel_torque"))
    builder.Connect(supervisor.GetOutputPort("desired_state"), sd.GetInputPort("ubot.desired_state"))

    monitor = builder.AddNamedSystem("contact_monitor", ContactMonitor(
        plant, station.scene_graph, model.instance, {o.name for o in obstacles}))
    builder.Connect(sd.GetOutputPort("contact_results"), monitor.GetInputPort("contact_results"))
    if obstacles:
        builder.Connect(sd.GetOutputPort("query_object"), monitor.GetInputPort("query_object"))
    builder.ExportOutput(supervisor.GetOutputPort("scheduled_posture"), "scheduled_posture")
    builder.ExportOutput(supervisor.GetOutputPort("scheduled_contact_set"), "scheduled_contact_set")
    builder.ExportOutput(supervisor.GetOutputPort("status"), "status")
    loggers = {
        "state": LogVectorOutput(sd.GetOutputPort("ubot.state"), builder, log_period),
        "status": LogVectorOutput(supervisor.GetOutputPort("status"), builder, log_period),
        "wheel_torque": LogVectorOutput(supervisor.GetOutputPort("wheel_torque"), builder, log_period),
        "planar_state": LogVectorOutput(estimator.GetOutputPort("planar_state"), builder, log_period),
        "actuation": LogVectorOutput(sd.GetOutputPort("ubot.net_actuation"), builder, log_period),
    }
    diagram = builder.Build()
    diagram.set_name(f"postures_{variant}")
    return PostureDiagram(diagram, station, supervisor, monitor, loggers, model)


@dataclass
class StepResult:
    source: str
    target: str
    start: float  # [s] simulated: when the step started (the last one ended)
    end: float  # [s] simulated, measured: when its last phase converged (see PostureSupervisor)
    wall_time: float  # [s]
    table_3_3_time: float | None
    final_contacts: frozenset  # measured from the contact results at the end of the step
    expected_contacts: frozenset
    touched_floor: frozenset  # every robot geometry that touched the floor during the step
    touched_obstacles: frozenset
    allowed: frozenset  # contacts permitted on the way (source and target postures)
    #: per actuated joint (wheels excluded): largest |torque| and RMS torque over the step,
    #: each divided by Table 3.2's continuous torque
    min_clearance: float = float("inf")  # [m] closest approach to an obstacle (inf: none)
    #: positive mechanical work of all actuators over the step [J] (Table 3.3 lists the
    #: electrical energy, which adds the motors' and drives' losses)
    mechanical_energy: float = 0.0
    peak_torque_ratio: dict = field(default_factory=dict)
    rms_torque_ratio: dict = field(default_factory=dict)
    #: [s] simulated, measured: the first contact-monitor sample from which on the floor
    #: contacts are the target's until the step's end (None: never, or a drive, whose
    #: contacts do not change)
    contacts_reached_at: float | None = None
    #: [s] the step's reference trajectories end to end at the governor's full rate (the
    #: library's speed-limited design, not Table 3.3's times); not a measurement
    design_duration: float = 0.0
    #: phases of the step that ended on the supervisor's ``max_wait`` instead of converging
    timeouts: int = 0

    @property
    def planned_duration(self) -> float:
        """The step's design duration (its references' length); not a measurement."""
        return self.design_duration

    @property
    def executed_duration(self) -> float:
        """``end - start``, measured: the step ends when the supervisor's last phase of it has
        converged on its target (or waited ``max_wait``), so it changes with the start state."""
        return self.end - self.start

    @property
    def measured_duration(self) -> float | None:
        """Simulated time from the step's start until the target's floor contacts were
        established for good (from the plant's contact results); None if they never were,
        or for a drive."""
        return None if self.contacts_reached_at is None else self.contacts_reached_at - self.start

    @property
    def real_time_factor(self) -> float:
        """Simulated seconds of the step per wall-clock second."""
        return self.executed_duration / self.wall_time

    @property
    def reached(self) -> bool:
        return self.final_contacts == self.expected_contacts

    @property
    def unexpected_contacts(self) -> frozenset:
        return self.touched_floor - self.allowed

    @property
    def ok(self) -> bool:
        return self.reached and not self.unexpected_contacts and not self.touched_obstacles

    def worst_joint(self, which: str = "peak") -> tuple[str, float]:
        d = self.peak_torque_ratio if which == "peak" else self.rms_torque_ratio
        name = max(d, key=d.get)
        return name, d[name]


@dataclass
class PostureRun:
    variant: str
    steps: list[StepResult]
    t: np.ndarray
    robot_state: np.ndarray  # instance [q; v] x T
    status: np.ndarray  # 4 x T
    wheel_torque: np.ndarray
    planar_state: np.ndarray
    actuation: np.ndarray  # actuator-order torques x T
    names: list = field(default_factory=list)
    #: the contact monitor's samples: (t, robot geometries on the floor, on obstacles)
    contact_samples: list = field(default_factory=list)
    final_state: np.ndarray | None = None  # the robot's [q; v] at the end
    end_time: float = 0.0  # [s] simulated

    @property
    def ok(self) -> bool:
        return all(s.ok for s in self.steps)

    def failures(self) -> list[str]:
        out = []
        for k, s in enumerate(self.steps):
            where = f"step {k + 1} ({s.source} -> {s.target}, t = {s.start:.2f}-{s.end:.2f} s)"
            if not s.reached:
                out.append(f"{where}: ended touching {sorted(s.final_contacts)}, expected "
                           f"{sorted(s.expected_contacts)}")
            if s.unexpected_contacts:
                out.append(f"{where}: {sorted(s.unexpected_contacts)} touched the floor")
            if s.touched_obstacles:
                out.append(f"{where}: {sorted(s.touched_obstacles)} touched an obstacle")
        return out


def simulate_steps(variant: str, steps: list[Transition], obstacles: list[BoxObstacle] | None = None,
                   meshcat=None, record: bool = False, settle: float = 0.3, progress=None,
                   stop_on_failure: bool = False, ground_friction: float = 1.0,
                   initial_state: np.ndarray | None = None, obstacles_on_welded_body: bool = False) -> PostureRun:
    """Simulate ``steps`` from the first step's source posture (or from ``initial_state``,
    the robot's ``[q; v]`` as the plant orders them, e.g. where another diagram left it);
    ``settle`` [s] of hold is
    added after the last step before the final contact set is measured.  ``progress(k,
    step_result)`` is called after each step; ``stop_on_failure`` ends the run after the
    first step that fails (the result then has fewer steps than asked for)."""
    pd = MakePostureDiagram(variant, steps, obstacles, meshcat, ground_friction=ground_friction,
                            obstacles_on_welded_body=obstacles_on_welded_body)
    model, plant = pd.model, pd.station.plant
    context = pd.diagram.CreateDefaultContext()
    pc = plant.GetMyMutableContextFromRoot(context)
    apply_posture(model, pc, posture(model, steps[0].source))
    if initial_state is not None:
        plant.SetPositionsAndVelocities(pc, model.instance, np.asarray(initial_state, dtype=float))
    simulator = Simulator(pd.diagram, context)
    vis = pd.station.visualizer
    if record and vis is not None:
        vis.StartRecording(set_transforms_while_recording=False)
    simulator.Initialize()
    results_port = pd.station.diagram.GetOutputPort("contact_results")
    station_context = pd.station.diagram.GetMyContextFromRoot(context)
    sup_context = pd.supervisor.GetMyContextFromRoot(context)
    out = []
    t0 = 0.0
    for k, step in enumerate(steps):
        # the step ends when the supervisor says its last phase has converged (or timed out)
        start = time.perf_counter()
        timeouts_before = pd.supervisor.timeouts(sup_context)
        limit = t0 + pd.supervisor.step_limit(step) + 1.0
        while np.isnan(pd.supervisor.step_ends(sup_context)[k]) and context.get_time() < limit:
            simulator.AdvanceTo(context.get_time() + STEP_POLL)
        t1 = float(pd.supervisor.step_ends(sup_context)[k])
        if np.isnan(t1):  # cannot happen while max_wait bounds every phase; kept as a guard
            raise RuntimeError(f"step {k + 1} ({step.source} -> {step.target}) did not end by t = {limit:.1f} s")
        t_end = t1 + (settle if k == len(steps) - 1 else 0.0)
        if t_end > context.get_time():
            simulator.AdvanceTo(t_end)
        wall = time.perf_counter() - start
        final_floor, _ = pd.monitor.contacts(results_port.Eval(station_context))
        monitor_context = pd.monitor.GetMyContextFromRoot(context)
        samples = [s for s in pd.monitor.samples(monitor_context) if t0 <= s[0] <= t_end]
        touched = frozenset().union(*[s[1] for s in samples]) if samples else frozenset()
        hit = frozenset().union(*[s[2] for s in samples]) if samples else frozenset()
        src, tgt = posture(model, step.source).contacts, posture(model, step.target).contacts
        gaps = [d for tt, d in pd.monitor.clearances(monitor_context) if t0 <= tt <= t_end]
        reached_at = None
        if step.source != step.target:  # the trailing run of samples already on the target's contacts
            for tt, floor, _ in reversed(samples):
                if floor != tgt:
                    break
                reached_at = tt
        out.append(StepResult(step.source, step.target, t0, t1, wall, step.table_3_3_time, final_floor,
                              frozenset(tgt), touched, hit, frozenset(src | tgt),
                              min(gaps) if gaps else float("inf"), contacts_reached_at=reached_at,
                              design_duration=step.duration,
                              timeouts=pd.supervisor.timeouts(sup_context) - timeouts_before))
        t0 = t1
        if progress is not None:
            progress(k, out[-1])
        if stop_on_failure and not out[-1].ok:
            break
    if record and vis is not None:
        vis.StopRecording()
        vis.PublishRecording()
    logs = {k: lg.FindLog(context) for k, lg in pd.loggers.items()}
    n = min(lg.data().shape[1] for lg in logs.values())
    t = logs["state"].sample_times()[:n]
    tau = logs["actuation"].data()[:, :n]
    names = pd.supervisor.names
    nq = plant.num_positions(model.instance)
    v = logs["state"].data()[nq:, :n]
    power = np.zeros(n)
    for i, name in enumerate(names):
        power += np.maximum(tau[i] * v[model.velocity_index(name)], 0.0)
    dt = np.diff(t, prepend=t[0])
    for step in out:
        m = (t >= step.start) & (t <= step.end)
        step.mechanical_energy = float(np.sum(power[m] * dt[m]))
        for i, name in enumerate(names):
            if name.endswith("_wheel") or not m.any():
                continue
            cont = model.spec.joint(name).continuous_torque
            step.peak_torque_ratio[name] = float(np.max(np.abs(tau[i, m])) / cont)
            step.rms_torque_ratio[name] = float(np.sqrt(np.mean(tau[i, m] ** 2)) / cont)
    return PostureRun(variant, out, t, logs["state"].data()[:, :n], logs["status"].data()[:, :n],
                      logs["wheel_torque"].data()[:, :n], logs["planar_state"].data()[:, :n], tau, names,
                      pd.monitor.samples(pd.monitor.GetMyContextFromRoot(context)),
                      plant.GetPositionsAndVelocities(pc, model.instance).copy(), float(context.get_time()))
