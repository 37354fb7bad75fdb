"""Which tag of a located ARcube is on top and which faces the camera: a structure copy's
task specification from one view (Sec. 5.4.3: "the task specification is only based on
observations from a single vantage point (one aspect)").

An aspect key names its tags but not their places: a square view ``2:a-b`` is either ``a`` on top
and ``b`` in front or the other way round.  The tags' own positions settle it: the top tag's centre
is the highest (half an edge above the side tags' centres, which are at the cube's), and it stands
over the cube's centre, so of the others the front tag is the one displaced furthest towards the
camera from it.  (Algorithm 1's rotation is no help here: with two tags it can put the aspect
model's tags a quarter turn off, measured on a template cube seen from 1.3 m.)
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["observed_faces", "front_direction", "corner_direction"]

#: m: the top tag must stand this much higher than every other tag (a quarter of a 0.2 m edge;
#: the true difference is half an edge)
TOP_MARGIN = 0.05


def observed_faces(obs) -> dict[str, int] | None:
    """``{"front": tag, "top": tag}`` of ``obs`` (an ``ArcubeObservation``), or None if it has no
    aspect, fewer than two located tags, or no tag clearly on top."""
    if obs.key is None or len(obs.tag_positions) < 2:
        return None
    tags = {int(i): np.asarray(p, float) for i, p in obs.tag_positions}
    camera = np.asarray(obs.camera_position, float)
    if not (all(np.all(np.isfinite(p)) for p in tags.values()) and np.all(np.isfinite(camera))):
        return None
    top = max(tags, key=lambda i: tags[i][2])
    rest = [i for i in tags if i != top]
    if max(tags[i][2] for i in rest) > tags[top][2] - TOP_MARGIN:
        return None
    to_camera = camera[:2] - tags[top][:2]
    u = to_camera / np.linalg.norm(to_camera)
    front = max(rest, key=lambda i: float((tags[i][:2] - tags[top][:2]) @ u))
    return {"front": front, "top": top}


def _side_directions(obs) -> tuple[np.ndarray, dict[int, np.ndarray]] | None:
    """(the top tag's horizontal place, {side tag: unit horizontal offset from it}) of ``obs``, or
    None without a clear top tag (:func:`observed_faces`)."""
    faces = observed_faces(obs)
    if faces is None:
        return None
    tags = {int(i): np.asarray(p, float) for i, p in obs.tag_positions}
    top = tags[faces["top"]][:2]
    sides = {}
    for i, p in tags.items():
        h = p[:2] - top
        if i != faces["top"] and np.linalg.norm(h) > 1e-6:
            sides[i] = h / np.linalg.norm(h)
    return top, sides


def front_direction(obs) -> np.ndarray | None:
    """The horizontal direction (world, unit) the ATG's front face looks along, from the seen tags:
    for a square view (two tags) the side tag's offset from the top tag; for a corner view (three)
    the clockwise one, seen from above, of the two side tags, relative to the line of sight (the
    diagonal node's front, Sec. 5.2.2: the view an ORBIT+45 from that front's square view sees).
    None without a clear top tag or without a side tag."""
    seen = _side_directions(obs)
    if seen is None or not seen[1]:
        return None
    top, sides = seen
    if len(sides) == 1:
        return next(iter(sides.values()))
    v = np.asarray(obs.camera_position, float)[:2] - top
    v = v / np.linalg.norm(v)
    # the signed angle from the line of sight, counter-clockwise positive: the clockwise face is the least
    return min(sides.values(), key=lambda h: math.atan2(v[0] * h[1] - v[1] * h[0], float(v @ h)))


def corner_direction(obs) -> np.ndarray | None:
    """The horizontal direction (world, unit) from the cube's centre to the vertical edge between
    the two side faces a corner view (three tags) shows: the bisector of the two side tags'
    offsets from the top tag, i.e. where the ATG's diagonal node is seen from (Sec. 5.2.2).  None
    without a clear top tag or without exactly two side tags."""
    seen = _side_directions(obs)
    if seen is None or len(seen[1]) != 2:
        return None
    c = sum(seen[1].values())
    return c / np.linalg.norm(c) if np.linalg.norm(c) > 1e-6 else None
