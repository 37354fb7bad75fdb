"""A planner's map as the plant's collision geometry (issue 15: the obstacles the planner
reads exist in the contact simulation).

The map (:class:`ubot.navigation.world.World`) stores per 4 cm cell the free height above
the floor, its *clearance* (Sec. 6.2.1): ``inf`` for open floor, 0 for a wall, a finite
height for something the robot may pass under (a table top, a low-hanging obstacle).
:func:`map_boxes` turns it into welded boxes:

* a wall cell (clearance 0) is a column ``wall_height`` tall;
* an overhang cell (0 < clearance < inf) is a slab ``slab`` thick whose underside is at the
  clearance;
* every overhang cell is built, and the wall cells within ``band`` of a cell the robot
  can be in (open floor or under an overhang: the inside of a thick wall can never be
  touched); cells of one kind and height are merged into rectangles: runs along each
  row, then identical runs of consecutive rows.

The boxes cover exactly the built cells (each cell ``resolution`` wide, centred on
``World.point``); the planner's dilation by the robot's footprint stays in the planner.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.ndimage import binary_dilation

from ..navigation.world import World
from .station import BoxObstacle

__all__ = ["map_boxes", "WALL_COLOR", "SLAB_COLOR"]

WALL_COLOR = (0.62, 0.62, 0.66, 1.0)
SLAB_COLOR = (0.55, 0.35, 0.2, 1.0)


def _rectangles(mask: np.ndarray) -> list[tuple[int, int, int, int]]:
    """Cover ``mask`` exactly with disjoint rectangles (iy0, iy1, ix0, ix1), inclusive:
    row runs merged with the identical runs of the rows below."""
    open_: dict[tuple[int, int], int] = {}  # (ix0, ix1) -> first row
    out = []
    ny = mask.shape[0]
    for iy in range(ny + 1):
        runs = set()
        if iy < ny:
            row = np.concatenate([[False], mask[iy], [False]])
            d = np.flatnonzero(np.diff(row.astype(np.int8)))
            runs = {(int(a), int(b) - 1) for a, b in zip(d[::2], d[1::2])}
        for run in list(open_):
            if run not in runs:
                out.append((open_.pop(run), iy - 1, run[0], run[1]))
        for run in runs:
            open_.setdefault(run, iy)
    return out


def map_boxes(world: World, wall_height: float = 0.5, slab: float = 0.04, band: float = 0.2) -> list[BoxObstacle]:
    """The map's overhangs and the walls near where the robot can be, as
    :class:`BoxObstacle` s (see the module docstring); names ``wall_k`` and ``overhang_k``."""
    if not (wall_height > 0 and slab > 0 and band >= 0):
        raise ValueError(f"wall_height = {wall_height}, slab = {slab} must be > 0 and band = {band} >= 0")
    c = world.clearance
    r = world.resolution
    passable = c > 0
    near = binary_dilation(passable, iterations=max(1, int(math.ceil(band / r))))
    boxes: list[BoxObstacle] = []
    kinds = [("wall", (c == 0) & near, None)]
    for h in np.unique(c[np.isfinite(c) & (c > 0)]):
        kinds.append(("overhang", c == h, float(h)))
    for kind, mask, height in kinds:
        for iy0, iy1, ix0, ix1 in _rectangles(mask):
            x0, y0 = world.point(ix0, iy0)
            x1, y1 = world.point(ix1, iy1)
            sx, sy = (ix1 - ix0 + 1) * r, (iy1 - iy0 + 1) * r
            if kind == "wall":
                z, sz, color = wall_height / 2, wall_height, WALL_COLOR
            else:
                z, sz, color = height + slab / 2, slab, SLAB_COLOR
            boxes.append(BoxObstacle(f"{kind}_{len(boxes)}", (sx, sy, sz), ((x0 + x1) / 2, (y0 + y1) / 2, z),
                                     color=color))
    return boxes
