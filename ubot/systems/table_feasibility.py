"""Which manual skills a cube's table leaves feasible from the side the robot would act from
(Algorithm 2, lines 21-23: the ABP takes its best action that is feasible).

The ATG's actions know nothing of the table the cube stands on (Sec. 5.2.1); the robot does.  The
skill executive remembers each cube's table (:mod:`ubot.systems.table_reach`) and, before every
decision, rules out the skills that from the side they would act from (per face, ``FLIP+90``:
:meth:`~ubot.systems.skill_executive.SkillExecutive.vetoes`) would take the cube off the table
or run the wheels into it.  Measured in Table 5.2 episodes (session 13, 30 episodes): every one of
the six that ended "cube fell off the table" ended in a FLIP, and in the traced one the first FLIP
left the cube 6.8 cm nearer the robot, its front face 5.7 cm from the table's edge; the second
FLIP's cube lodged half turned on the edge and fell off it.  One more ended with a PUSH whose
table left the arm out of reach, after five PUSHes the table had cut to nothing.

* **PUSH**: the axle may come no nearer the cube's centre along the push than ``x_table`` (the
  wheels' front :data:`~ubot.systems.table_reach.TABLE_MARGIN` off the table,
  :func:`~ubot.systems.table_reach.travel_to_table` from far off).  From its standoff the hand
  pushes ``STANDOFF - x_table - PUSH_GAP`` before the wheels stop (the plan clips the drive
  there); less than :data:`PUSH_MIN` is no push (a cube a PUSH pivoted 45 deg on its table's
  centre, pushed again toward the table's corner: 2.85 cm; session 13's trial 7 pushed 2.6 cm
  five times, then failed out of the arm's reach).
* **LIFT / FLIP**: the wheels must not touch the table at the skill's standoff (``x_touch <=
  STANDOFF``, ``x_table`` without the margin: these skills stand still against the cube; from a
  corner of the table, LIFT's front stands 0.7 cm short of it), and the cube's face toward the
  robot must keep :data:`KEEP` from the table's edge on that side: where the cube is put down,
  plus its drag.  FLIP grips a quarter edge in front of the centre (``s/2``, ``s`` the half edge,
  :func:`~ubot.systems.manipulation.manipulation_plan`) and the turned cube hangs centred under
  the grip, ``s/2`` nearer the robot; a cube still swinging when the settle gives up is put down
  there (:data:`~ubot.systems.manipulation.UNSETTLED_SKIP`).  LIFT grips above the centre.  The
  drags measured in the learned trials (the cube's travel, done trials; session 13): FLIP 1.4-1.9 cm
  uniform, 4.2-6.8 cm top-heavy (the ``s/2`` included); LIFT 2.4 cm uniform, 0.4-5.5 cm top-heavy,
  so :data:`DRAG` is FLIP's 3 cm beyond ``s/2`` and LIFT's largest, rounded up.  Re-learned with
  the windowed payload (session 16): FLIP 1.2-1.8 and 3.5-4.2 cm (one top-heavy cube turned a
  quarter only and moved 20 cm), LIFT 1.4 and 3.5-5.9 cm.

A cube not on its remembered table (carried to a staging slot) has no table to keep to.
"""

from __future__ import annotations

import math

import numpy as np

from .manipulation import PUSH_GAP, STANDOFF
from .table_reach import TABLE_MARGIN, in_table_frame, square_slab, travel_to_table

__all__ = ["infeasible_skills", "room_on_table", "PUSH_MIN", "DRAG", "KEEP"]

PUSH_MIN = 0.03  # m: a push the table cuts shorter than this moves nothing the ATG models
EDGE = 0.2  # m, the ARcube's edge (:class:`~ubot.systems.manipulation.ManipulationRequest`'s)
DRAG = {"FLIP": 0.03, "LIFT": 0.06}  # m kept for the put-down's drag toward the robot
#: m, per skill: the room the cube's near face keeps to its table's edge
KEEP = {"FLIP": EDGE / 4 + DRAG["FLIP"], "LIFT": DRAG["LIFT"]}
_FAR = 3.0  # m: the robot starts a PUSH's table check from beyond any table


def room_on_table(point, direction, table_xy, table_yaw: float, table_size: float) -> float:
    """Distance [m] from ``point`` (x, y) along ``direction`` (x, y) to the edge of the square
    table (centre ``table_xy``, turned by ``table_yaw``, side ``table_size``); 0 off the table."""
    p, u = in_table_frame(point, direction, table_xy, table_yaw)
    lo, hi = square_slab(p, u, table_size / 2)
    return max(0.0, float(hi)) if lo <= 0.0 <= hi else 0.0


def infeasible_skills(cube_xy, to_robot, table_xy, table_yaw: float, table_size: float, front: float,
                      half_width: float, edge: float = EDGE) -> dict[str, str]:
    """``{skill: why}`` for the manual skills the table rules out when the robot acts on the cube
    at ``cube_xy`` from the side ``to_robot`` (a horizontal direction, cube to robot); ``front``,
    ``half_width``: the wheels' leading edge (:func:`~ubot.systems.table_reach.travel_to_table`)."""
    u = np.asarray(to_robot, float)[:2]
    u = u / np.linalg.norm(u)
    cube = np.asarray(cube_xy, float)[:2]
    if np.abs(in_table_frame(cube, u, table_xy, table_yaw)[0]).max() > table_size / 2:
        return {}  # the cube is not on this table

    def nearest(margin: float) -> float:  # the axle's nearest distance to the cube's centre, coming at it,
        # the wheels' front ``margin`` off the table
        t = travel_to_table(cube + _FAR * u, math.atan2(-u[1], -u[0]), table_xy, table_yaw, table_size, front,
                            half_width, margin)
        return _FAR - t if math.isfinite(t) else 0.0

    x_table, x_touch = nearest(TABLE_MARGIN), nearest(0.0)
    out = {}
    push = STANDOFF["PUSH"] - x_table - PUSH_GAP
    if push < PUSH_MIN:
        out["PUSH"] = f"the table leaves the push {100 * push:.1f} cm (< {100 * PUSH_MIN:.0f} cm)"
    near = room_on_table(cube, u, table_xy, table_yaw, table_size) - edge / 2
    for skill, keep in KEEP.items():
        if x_touch > STANDOFF[skill]:
            out[skill] = f"the wheels would meet the table {100 * (x_touch - STANDOFF[skill]):.1f} cm before the standoff"
        elif near < keep:
            out[skill] = f"the near face is {100 * near:.1f} cm from the table's edge (keeps {100 * keep:.1f} cm)"
    return out
