"""A MeshCat recording that shows robots in each named posture (Sec. 3.2, Fig. 3.14)."""

from __future__ import annotations

from dataclasses import dataclass

from pydrake.geometry import Meshcat
from pydrake.math import RigidTransform

from ..plant.measure import floor_clearances, touching
from ..plant.postures import POSTURES, apply_posture, posture
from .station import MakeUbotStation, RobotConfig, StationConfig, UbotStation

__all__ = ["PostureFrame", "record_posture_tour"]


@dataclass(frozen=True)
class PostureFrame:
    time: float
    robot: str
    posture: str
    contacts: frozenset[str]
    expected: frozenset[str]


def record_posture_tour(meshcat: Meshcat, variants=("ubot6", "ubot7"), postures=POSTURES,
                        hold: float = 1.0, spacing: float = 1.2) -> tuple[UbotStation, list[PostureFrame]]:
    """Publish a recording in which every robot takes every posture for ``hold`` seconds.

    Robots stand side by side ``spacing`` metres apart along y.  Returns the station
    and, per frame and robot, the floor contacts measured from the geometry next to
    the contacts the posture expects.
    """
    station = MakeUbotStation(StationConfig(robots=[RobotConfig(v) for v in variants], sensors=False),
                              meshcat=meshcat)
    context = station.diagram.CreateDefaultContext()
    plant_context = station.plant.GetMyMutableContextFromRoot(context)
    vis = station.visualizer
    vis_context = vis.GetMyContextFromRoot(context)
    offsets = {name: RigidTransform([0.0, spacing * (0.5 * (len(variants) - 1) - i), 0.0])
               for i, name in enumerate(station.models)}
    frames: list[PostureFrame] = []
    vis.StartRecording(set_transforms_while_recording=False)
    for k, name in enumerate(postures):
        t = k * hold
        for robot, model in station.models.items():
            p = posture(model, name)
            apply_posture(model, plant_context, p, offsets[robot])
            clearance = floor_clearances(model, station.scene_graph, plant_context)
            # measured relative to the robot's own offset floor (all offsets are in-plane)
            frames.append(PostureFrame(t, robot, name, frozenset(touching(clearance, 1e-3)), p.contacts))
        for dt in (0.0, hold * 0.999):
            context.SetTime(t + dt)
            vis.ForcedPublish(vis_context)
    vis.StopRecording()
    vis.PublishRecording()
    return station, frames
