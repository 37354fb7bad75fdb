"""Ground truth of a view from the cube's pose (Sec. 5.2): which aspects a correct detector
may report.

A face whose normal is within :data:`~ubot.perception.hough.VISIBLE_DEG` of the line of
sight shows its tag; one beyond :data:`~ubot.perception.hough.INVISIBLE_DEG` does not; in
between it may or may not (a tag seen that obliquely is at the detector's limit).  The
acceptable answers are the aspects of every face set between "the definite faces" and
"the definite and the borderline faces" that has two or three tags; "no aspect" is
acceptable when such a set has fewer than two.  Three-tag keys follow
:func:`ubot.belief.arcube.aspect_key`: the tags in the cyclic order of a right-handed
(top, front, right) corner.
"""

from __future__ import annotations

import itertools

import numpy as np

from ..belief.arcube import FACE_NORMALS
from .hough import INVISIBLE_DEG, VISIBLE_DEG, visible_faces

__all__ = ["face_set_key", "acceptable_aspects", "visible_tag_ids"]


def face_set_key(labeling, faces) -> str | None:
    """Aspect key of the tags on ``faces`` (2 or 3 mutually adjacent faces); None otherwise."""
    faces = list(faces)
    if len(faces) == 2:
        if FACE_NORMALS[faces[0]] @ FACE_NORMALS[faces[1]] != 0:
            return None
        a, b = sorted(int(labeling[f]) for f in faces)
        return f"2:{a}-{b}"
    if len(faces) == 3:
        n = FACE_NORMALS[faces]
        if np.any(n @ n.T - np.eye(3)):
            return None
        order = faces if np.linalg.det(n.T) > 0 else [faces[0], faces[2], faces[1]]
        tags = [int(labeling[f]) for f in order]
        i = tags.index(min(tags))
        t = tags[i:] + tags[:i]
        return f"3:{t[0]}-{t[1]}-{t[2]}"
    return None


def acceptable_aspects(labeling, position, rotation, camera=np.zeros(3), edge: float = 0.2) -> tuple[set, bool]:
    """(aspect keys a correct detector may report, whether "no aspect" is acceptable)."""
    inc = visible_faces(position, rotation, camera, edge)
    definite = [f for f in range(6) if inc[f] < VISIBLE_DEG]
    maybe = [f for f in range(6) if VISIBLE_DEG <= inc[f] < INVISIBLE_DEG]
    keys, none_ok = set(), False
    for r in range(len(maybe) + 1):
        for extra in itertools.combinations(maybe, r):
            faces = definite + list(extra)
            if len(faces) < 2:
                none_ok = True
                continue
            key = face_set_key(labeling, faces)
            if key is not None:
                keys.add(key)
    return keys, none_ok


def visible_tag_ids(labeling, position, rotation, camera=np.zeros(3), edge: float = 0.2,
                    max_incidence_deg: float = VISIBLE_DEG) -> set[int]:
    """Tags on the faces seen at less than ``max_incidence_deg``."""
    inc = visible_faces(position, rotation, camera, edge)
    return {int(labeling[f]) for f in range(6) if inc[f] < max_incidence_deg}
