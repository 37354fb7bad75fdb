"""Geometric measurements on the model: bounding boxes, floor clearances, lengths.

These compute from the plant's kinematics and the registered geometry (never
from the specification tables), so tests can compare them with Table 3.1.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.geometry import Box, Cylinder, SceneGraph, Sphere

from .build import UbotModel

__all__ = ["GeometryExtent", "geometry_extents", "world_aabb", "floor_clearances", "touching"]


@dataclass(frozen=True)
class GeometryExtent:
    """World-frame axis-aligned bounds of one geometry."""

    name: str
    body: str
    lower: np.ndarray
    upper: np.ndarray


def _half_extents(shape, R: np.ndarray) -> np.ndarray:
    """Exact world AABB half-extents of a centred shape with orientation R."""
    if isinstance(shape, Sphere):
        return np.full(3, shape.radius())
    if isinstance(shape, Box):
        return np.abs(R) @ (0.5 * np.array([shape.width(), shape.depth(), shape.height()]))
    if isinstance(shape, Cylinder):
        axis = R[:, 2]
        return np.abs(axis) * shape.length() / 2 + shape.radius() * np.sqrt(np.clip(1 - axis**2, 0, 1))
    raise TypeError(f"unsupported shape {type(shape).__name__}")


def geometry_extents(model: UbotModel, scene_graph: SceneGraph, plant_context, role: str = "collision"):
    """World AABBs of every ``role`` ("collision" or "visual") geometry of the robot."""
    plant = model.plant
    inspector = scene_graph.model_inspector()
    out = []
    for index in plant.GetBodyIndices(model.instance):
        body = plant.get_body(index)
        ids = (plant.GetCollisionGeometriesForBody(body) if role == "collision"
               else plant.GetVisualGeometriesForBody(body))
        X_WB = plant.EvalBodyPoseInWorld(plant_context, body)
        for gid in ids:
            X_WG = X_WB @ inspector.GetPoseInFrame(gid)
            half = _half_extents(inspector.GetShape(gid), X_WG.rotation().matrix())
            p = X_WG.translation()
            out.append(GeometryExtent(inspector.GetName(gid).split("::")[-1], body.name(), p - half, p + half))
    return out


def world_aabb(model: UbotModel, scene_graph: SceneGraph, plant_context, role: str = "visual"):
    """(lower, upper) corners of the whole robot's world AABB."""
    ext = geometry_extents(model, scene_graph, plant_context, role)
    return (np.min([e.lower for e in ext], axis=0), np.max([e.upper for e in ext], axis=0))


def floor_clearances(model: UbotModel, scene_graph: SceneGraph, plant_context) -> dict[str, float]:
    """Height of the lowest point of each collision geometry above the floor z = 0 [m]."""
    return {e.name: float(e.lower[2]) for e in geometry_extents(model, scene_graph, plant_context)}


def touching(clearances: dict[str, float], tol: float = 0.005) -> set[str]:
    """Names of geometries within ``tol`` of the floor (or below it)."""
    return {name for name, z in clearances.items() if z <= tol}
