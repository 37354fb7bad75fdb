"""Quasi-static stability of the 3-point stance (Sec. 3.2.3).

"Only movements that do not shift the ZMP out of the support triangle are allowed":
quasi-statically the ZMP is the projection of the centre of mass.  ``support_margin``
measures how far inside the triangle of the three floor contacts it lies;
``check_reach`` refuses, with the margin it would leave, a motion of the free arm whose
final configuration (or any configuration on the way, sampled) leaves less than
``margin``.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import ConvexHull

from .build import UbotModel
from .measure import geometry_extents

__all__ = ["support_margin", "ReachRefused", "check_reach"]


class ReachRefused(ValueError):
    """A free-arm motion would move the ZMP out of the support polygon."""


def support_margin(model: UbotModel, scene_graph, context, contacts) -> float:
    """Signed distance [m] of the COM's floor projection inside the convex hull of the
    named contact geometries' floor points (negative: outside)."""
    feet = [((e.lower + e.upper) / 2)[:2] for e in geometry_extents(model, scene_graph, context) if e.name in contacts]
    if len(feet) < 3:
        raise ValueError(f"a support polygon needs three contacts, got {sorted(contacts)}")
    hull = ConvexHull(np.array(feet))
    com = model.plant.CalcCenterOfMassPositionInWorld(context, [model.instance])[:2]
    return float(-np.max(hull.equations[:, :2] @ com + hull.equations[:, 2]))


def check_reach(model: UbotModel, scene_graph, context, contacts, targets: dict, margin: float = 0.02,
                samples: int = 10) -> float:
    """Raise :class:`ReachRefused` if moving the joints in ``targets`` (linearly from their
    present angles) would bring the ZMP within ``margin`` of the support triangle's edge.
    Returns the smallest margin along the motion.  ``context`` is left unchanged."""
    start = {n: model.joint_output_angle(context, n) for n in targets}
    worst = np.inf
    try:
        for s in np.linspace(0.0, 1.0, samples + 1)[1:]:
            model.set_joint_positions(context, {n: start[n] + s * (targets[n] - start[n]) for n in targets})
            worst = min(worst, support_margin(model, scene_graph, context, contacts))
    finally:
        model.set_joint_positions(context, start)
    if worst < margin:
        raise ReachRefused(f"reach refused: the ZMP would come within {worst * 100:.1f} cm of the support triangle's "
                           f"edge (needs {margin * 100:.1f} cm; Sec. 3.2.3)")
    return float(worst)
