"""Prone-scooting along a planned path (Sec. 3.3.2, Ch. 6): the diagram the executive
drives a curved prone crossing with.

:func:`MakeProneScene` wires uBot-6 in the 4-point elbow stance among the map's boxes:

* the :class:`~ubot.systems.estimation.BalanceEstimator` on the IMU and the wheel
  encoders (its travel and heading are the base's wheel odometry, prone or not);
* a :class:`~ubot.systems.path_follower.PathFollower` (pure pursuit on that odometry, no
  turning in place: a car cannot);
* :class:`~ubot.systems.scooting.ProneSteeringCommand`: its ``[v, omega]`` as the virtual
  wheel's steering angle ``phi_des = atan(L omega / v)``, the radius kept at the driven
  minimum (1.30 m at H = 0.30 m, :mod:`ubot.diagrams.turn_radius`);
* :class:`~ubot.diagrams.scooting.JacobianSteering`: Eq. 3.3 on the shoulder pitch and
  yaw for that angle, the caster trim on the measured arms, the base wheels at their
  no-slip speeds (velocity-controlled);
* a :class:`~ubot.diagrams.postures.ContactMonitor` for touches of the map's boxes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput

from ..navigation.world import World
from ..plant.postures import apply_posture, posture
from ..systems.estimation import BalanceEstimator
from ..systems.path_follower import PathFollower, PursuitParams
from ..systems.scooting import EXPERIMENT_SCOOT_SPEED, ProneSteeringCommand, scoot_geometry
from .map_geometry import map_boxes
from .scooting import JacobianSteering
from .station import MakeUbotStation, RobotConfig, StationConfig

__all__ = ["PRONE_R_MIN", "PRONE_PURSUIT", "ProneScene", "MakeProneScene"]

#: [m] the tightest scooting turn the executive commands: the driven minimum at H = 0.30 m
#: (ubot bench mobility: 1.30 m), below the lattice's prone arcs (1.72 m)
PRONE_R_MIN = 1.30

#: pure pursuit for a car: the experiments' 0.625 m/s (Sec. 3.3.4), a longer look-ahead than
#: balancing, no turning in place, no balancer lag to lead the stop by
PRONE_PURSUIT = PursuitParams(speed=EXPERIMENT_SCOOT_SPEED, lookahead=0.6, turn_in_place=np.pi, stop_lead=0.1,
                              decel=0.5)


@dataclass
class ProneScene:
    diagram: object
    station: object
    follower: PathFollower
    model: object
    state_logger: object
    monitor: object


def MakeProneScene(world: World, start_estimate, path_xy, body_height: float | None = None,
                   params: PursuitParams = PRONE_PURSUIT, r_min: float = PRONE_R_MIN,
                   frame_rate: float = 30.0, meshcat=None) -> ProneScene:
    """The scooting diagram (module docstring), the follower starting from ``start_estimate``
    = (x, y, yaw) along ``path_xy`` ((N, 2) metres)."""
    boxes = map_boxes(world)
    station = MakeUbotStation(StationConfig(robots=[RobotConfig("ubot6", name="ubot", wheel_velocity_gain=2.0)],
                                            obstacles=boxes, obstacles_on_welded_body=True), meshcat)
    sd, plant, model = station.diagram, station.plant, station.models["ubot"]
    stance = posture(model, "four_point_elbow", body_height)
    scratch = plant.CreateDefaultContext()
    apply_posture(model, scratch, stance)
    builder = DiagramBuilder()
    builder.AddNamedSystem("station", sd)
    lay = model.layout
    estimator = builder.AddNamedSystem("estimator", BalanceEstimator(lay.wheel_radius, lay.wheel_track_half))
    for port in ("imu_orientation", "imu_angular_velocity", "wheel_encoders"):
        builder.Connect(sd.GetOutputPort(f"ubot.{port}"), estimator.GetInputPort(port))
    follower = builder.AddNamedSystem("follower", PathFollower(path_xy, start_estimate, params))
    builder.Connect(estimator.GetOutputPort("planar_state"), follower.GetInputPort("planar_state"))
    command = builder.AddNamedSystem("prone_steering", ProneSteeringCommand(scoot_geometry(model, scratch).wheelbase,
                                                                           r_min))
    builder.Connect(follower.GetOutputPort("command"), command.GetInputPort("command"))
    steering = builder.AddNamedSystem("steering", JacobianSteering(model, stance, 0.0, params.speed))
    builder.Connect(command.GetOutputPort("steering_command"), steering.GetInputPort("steering_command"))
    builder.Connect(sd.GetOutputPort("ubot.state"), steering.GetInputPort("state"))
    builder.Connect(steering.GetOutputPort("desired_state"), sd.GetInputPort("ubot.desired_state"))
    from .postures import ContactMonitor

    monitor = builder.AddNamedSystem("contact_monitor", ContactMonitor(
        plant, station.scene_graph, model.instance, {b.name for b in boxes}))
    builder.Connect(sd.GetOutputPort("contact_results"), monitor.GetInputPort("contact_results"))
    state_logger = LogVectorOutput(sd.GetOutputPort("ubot.state"), builder, 1.0 / frame_rate)
    builder.ExportInput(sd.GetInputPort("ubot.actuation"), "actuation")
    diagram = builder.Build()
    diagram.set_name("prone_scene")
    return ProneScene(diagram, station, follower, model, state_logger, monitor)
