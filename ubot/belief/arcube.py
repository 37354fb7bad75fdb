"""The ARcube domain (Sec. 5.1-5.2): cubes with one ARtag per face.

Cube frame faces ``+x, -x, +y, -y, +z, -z`` (indices 0-5), one distinct tag on each;
tags are features with positions only.  The robot views a cube square-on (top and
front face: a two-tag aspect) or diagonally, turned 45 degrees (top, front and right:
a three-tag aspect).  An aspect node is ``(R, view)``: the cube's orientation ``R``
relative to the robot (one of the 24 proper rotations; it maps cube-frame vectors to
the view frame: ``+x`` front, towards the robot; ``+y`` the robot's right; ``+z`` up) and
``view`` in {square, diagonal}: 48 nodes, 20 aspects (12 two-tag, each on 2 nodes; 8
three-tag, each on 3 nodes).  The diagonal node ``(R, diagonal)`` is what the robot sees
after orbiting +45 degrees from ``(R, square)``; its "front" and "right" faces are R's.

Actions (this project's hand-built model, the issue's numbers):

* ``ORBIT+{45k}``, k = 1..7: relative yaw changes by 45 k degrees; outcome k + d for
  d = -3..4 with probability 0.6 (d = 0), 0.15 (d = +-1), 0.02 otherwise.  Cost 20 + 10 k s.
* Manual actions are parameterised by face (Sec. 5.2.1: the robot repositions "in front of the
  face" first): ``SKILL`` acts on the front face, ``SKILL+90`` / ``+180`` / ``+270`` on the face an
  ``ORBIT+90`` / ``+180`` / ``+270`` would bring in front, the orbit there deterministic and timed as
  the ORBIT the robot drives the shorter way round (from a square node 270 as 90; from a diagonal
  one -45 + 90 as ORBIT+45, -45 + 270 as ORBIT+135): 7 ORBITs + 3 x 4 manual actions = 19.  From a diagonal node the
  robot first repositions in front of its front face (a deterministic -45 degree orbit), then acts:
* ``FLIP`` (45 s): about the robot's left-right axis, front face to the top; quarter
  turns 1/0/2/3 with 0.7/0.1/0.1/0.1.  ``LIFT`` (45 s): quarter turns 0/1/3/2 with
  0.85/0.05/0.05/0.05.  Eccentric cubes: outcomes leaving the mass face at the bottom
  x 8, on top x 0.2, renormalised.
* ``PUSH`` (30 s) on the front face: straight (no visual change) / pivot +45 / pivot -45
  with 0.8/0.1/0.1; mass at the right face 0.1/0.1/0.8, at the left face 0.1/0.8/0.1: the cube
  turns toward its heavy side (the push line passes the light side of the centre of mass, so
  the light side runs ahead).  The thesis names no direction (Sec. 5.2.1: "pivot approximately
  45 deg"); until session 19 this row had it the other way, and every side-insert pivot measured
  in the contact simulation went this way (6 of 6: two learning trials, four Table 5.2 pushes).

The number of visually distinct cubes from n tags is C(n, 6) * 5 * 3! (30 for 6 tags);
each may have eccentric twins with the mass at one face, visually identical.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .atg import Feature, add_aspect_node, add_outcome, make_atg
from .compiled import BlockClass, CompiledModel

__all__ = ["FACE_NORMALS", "VIEW_POSITIONS", "ROTATIONS", "ACTIONS", "ARCube", "n_visually_distinct",
           "canonical_labeling", "distinct_labelings", "arcube_blocks", "arcube_atg", "compile_arcube_set",
           "make_model_set", "named_model_set", "NAMED_SETS", "node_name", "node_from_name", "EDGE_LENGTH", "N_NODES",
           "action_parameters", "aspect_features", "aspect_key", "TAG_SIGMA", "view_rotation", "node_of_view",
           "outcome_distribution", "MANUAL_OUTCOMES", "MASS_POSITIONS", "mass_position", "manual_outcome_nodes",
           "hand_built_manual_row", "FACE_TURNS", "MANUAL_SKILLS", "split_action", "face_node", "reposition_orbit",
           "reposition_deg"]

EDGE_LENGTH = 0.2  # m
TAG_SIGMA = 0.005  # m, tag position standard deviation in the aspect geometry
N_NODES = 48
FACE_NORMALS = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]])
#: view-frame directions of the named positions (front is towards the robot)
VIEW_POSITIONS = {"front": (1, 0, 0), "back": (-1, 0, 0), "right": (0, 1, 0), "left": (0, -1, 0),
                  "top": (0, 0, 1), "bottom": (0, 0, -1)}
POSITION_NAMES = tuple(VIEW_POSITIONS)
#: a manual action's face parameter (Sec. 5.2.1, "in front of the face"): ``PUSH+90`` acts on the face an
#: ``ORBIT+90`` would bring in front, ``PUSH`` (``+0``) on the face in front now
FACE_TURNS = (0, 90, 180, 270)
MANUAL_SKILLS = ("PUSH", "FLIP", "LIFT")
ACTIONS = [f"ORBIT+{45 * k}" for k in range(1, 8)] + [m if d == 0 else f"{m}+{d}" for m in MANUAL_SKILLS
                                                       for d in FACE_TURNS]
ORBIT_D = {d: (0.6 if d == 0 else 0.15 if abs(d) == 1 else 0.02) for d in range(-3, 5)}
FLIP_Q = {1: 0.7, 0: 0.1, 2: 0.1, 3: 0.1}
LIFT_Q = {0: 0.85, 1: 0.05, 3: 0.05, 2: 0.05}
ECCENTRIC_BOTTOM, ECCENTRIC_TOP = 8.0, 0.2
COSTS = {**{f"ORBIT+{45 * k}": 20.0 + 10.0 * k for k in range(1, 8)}, "PUSH": 30.0, "FLIP": 45.0, "LIFT": 45.0}


def split_action(action: str) -> tuple[str, int]:
    """``"FLIP+90"`` -> ``("FLIP", 90)``, ``"FLIP"`` -> ``("FLIP", 0)``: a manual action's skill and face
    turn (:data:`FACE_TURNS`); an ORBIT's is its angle."""
    skill, _, turn = action.partition("+")
    if not turn:
        return skill, 0
    if not turn.isdigit():
        raise KeyError(f"unknown ARcube action {action!r}: the part after '+' must be degrees")
    return skill, int(turn)


def reposition_deg(turn: int, view: int) -> int:
    """The orbit [deg, in (-180, 180]] a manual action with face turn ``turn`` drives before it acts
    from a square (``view`` 0) or diagonal (1) node: the -45 deg onto the front face plus the turn."""
    d = (-45 * view + turn) % 360
    return d - 360 if d > 180 else d


def reposition_orbit(turn: int, view: int = 0) -> str:
    """The ORBIT whose time a face turn adds to a manual action: the orbit driven
    (:func:`reposition_deg`) the shorter way round (-90 timed as ``ORBIT+90``), ``""`` for none.
    The -45 deg from a diagonal node alone stays uncharged, as without a face turn."""
    if turn % 360 == 0:
        return ""
    return f"ORBIT+{abs(reposition_deg(turn, view))}"


def _rotations() -> list[np.ndarray]:
    out = []
    for perm in itertools.permutations(range(3)):
        for signs in itertools.product((1, -1), repeat=3):
            m = np.zeros((3, 3), dtype=int)
            for i, (j, s) in enumerate(zip(perm, signs)):
                m[i, j] = s
            if round(np.linalg.det(m)) == 1:
                out.append(m)
    return out


ROTATIONS = _rotations()
_ROT_INDEX = {m.tobytes(): i for i, m in enumerate(ROTATIONS)}
_FACE_INDEX = {tuple(n): i for i, n in enumerate(FACE_NORMALS)}
RZ_PLUS = np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1]])  # +90 deg about z
RZ_MINUS = RZ_PLUS.T
FLIP_ROT = np.array([[0, 0, -1], [0, 1, 0], [1, 0, 0]])  # -90 deg about y: front (+x) to top (+z)
assert (FLIP_ROT @ np.array([1, 0, 0]) == np.array([0, 0, 1])).all()


def _rot(m: np.ndarray) -> int:
    return _ROT_INDEX[np.asarray(m, dtype=int).tobytes()]


def node_index(r: int, view: int) -> int:
    return 2 * r + view


def node_name(n: int) -> str:
    return f"R{n // 2:02d}-{'sq' if n % 2 == 0 else 'diag'}"


def node_from_name(name: str) -> int:
    """The inverse of :func:`node_name`: ``"R21-diag"`` -> 43."""
    r, view = name[1:].split("-")
    if view not in ("sq", "diag") or not r.isdigit() or not 0 <= int(r) < 24:
        raise ValueError(f"aspect node name {name!r}: expected R00-sq .. R23-diag")
    return node_index(int(r), int(view == "diag"))


def face_at(r: int, position: str) -> int:
    """Cube face index that sits at view ``position`` under rotation ``r``."""
    return _FACE_INDEX[tuple(ROTATIONS[r].T @ np.array(VIEW_POSITIONS[position]))]


@lru_cache(maxsize=None)
def _faces_table() -> np.ndarray:
    """(24, 6): cube face at each named position, per rotation."""
    return np.array([[face_at(r, p) for p in POSITION_NAMES] for r in range(24)])


def n_visually_distinct(n_tags: int) -> int:
    """Sec. 5.1: |M| = C(n, 6) * 5 * 3!."""
    return math.comb(n_tags, 6) * 5 * math.factorial(3)


#: _FACE_SOURCE[r][j]: the face whose tag lands on face j when the cube is rotated by R_r
_FACE_SOURCE = tuple(tuple(int(np.argsort([_FACE_INDEX[tuple(R @ n)] for n in FACE_NORMALS])[j]) for j in range(6))
                     for R in ROTATIONS)


def _rotate_labeling(labeling: tuple, r: int) -> tuple:
    """Labeling after rotating the cube by R: the tag on face i moves to face R n_i."""
    return tuple(labeling[i] for i in _FACE_SOURCE[r])


def canonical_labeling(labeling) -> tuple:
    """The lexicographically least rotation of a face labeling: equal for cubes that look alike."""
    labeling = tuple(labeling)
    return min(tuple(labeling[i] for i in src) for src in _FACE_SOURCE)


def distinct_labelings(tags) -> list[tuple]:
    """All visually distinct cubes carrying exactly these six tags (30 of them)."""
    tags = tuple(tags)
    if len(set(tags)) != 6:
        raise ValueError(f"a cube needs six distinct tags, got {tags}")
    return sorted({canonical_labeling(p) for p in itertools.permutations(tags)})


@dataclass(frozen=True)
class ARCube:
    name: str
    labeling: tuple  # tag id on faces +x, -x, +y, -y, +z, -z
    mass_face: int | None = None  # eccentric mass at this face; None: uniform
    edge: float = EDGE_LENGTH


# ------------------------------------------------------------------ transitions
MANUAL_OUTCOMES = {"FLIP": ("q=0", "q=1", "q=2", "q=3"), "LIFT": ("q=0", "q=1", "q=2", "q=3"),
                   "PUSH": ("straight", "plus", "minus")}
#: where an eccentric mass sits in the view of a node (``uniform``: no insert)
MASS_POSITIONS = ("uniform",) + POSITION_NAMES


def mass_position(n: int, mass_face: int | None) -> str:
    """``uniform`` or the view position (front, back, right, left, top, bottom) of the mass face at node ``n``."""
    if mass_face is None:
        return "uniform"
    v = ROTATIONS[n // 2] @ FACE_NORMALS[mass_face]
    return next(name for name, d in VIEW_POSITIONS.items() if tuple(v) == d)


def face_node(n: int, turn: int) -> int:
    """The node a manual action with face turn ``turn`` acts from: node ``n`` with the face an
    ``ORBIT+{turn}`` brings in front there (the cube turned by -turn about the vertical)."""
    r, view = divmod(n, 2)
    return node_index(_rot(np.linalg.matrix_power(RZ_MINUS, (turn // 90) % 4) @ ROTATIONS[r]), view)


def manual_outcome_nodes(n: int, action: str) -> dict[str, int]:
    """Node of each relative outcome of a manual action from node ``n`` (after the reposition to the
    square view): FLIP / LIFT ``q=k``, k quarter turns about the robot's left-right axis (front to
    top); PUSH ``straight``, ``plus`` (pivot +45 deg), ``minus`` (pivot -45 deg)."""
    r = n // 2
    R = ROTATIONS[r]
    if action in ("FLIP", "LIFT"):
        return {f"q={q}": node_index(_rot(np.linalg.matrix_power(FLIP_ROT, q) @ R), 0) for q in range(4)}
    if action == "PUSH":
        return {"straight": node_index(r, 0), "plus": node_index(_rot(RZ_PLUS @ R), 1), "minus": node_index(r, 1)}
    raise KeyError(f"{action!r} is not a manual ARcube action ({sorted(MANUAL_OUTCOMES)})")


def hand_built_manual_row(n: int, action: str, mass_face: int | None) -> dict[str, float]:
    """This project's hand-built row (module docstring): FLIP 1/0/2/3 quarter turns 0.7/0.1/0.1/0.1,
    LIFT 0/1/3/2 0.85/0.05/0.05/0.05, outcomes leaving an eccentric mass at the bottom x 8, on top
    x 0.2; PUSH straight/plus/minus 0.8/0.1/0.1, the pivot toward a side mass 0.8."""
    R = ROTATIONS[n // 2]
    if action in ("FLIP", "LIFT"):
        row = {}
        for q, p in (FLIP_Q if action == "FLIP" else LIFT_Q).items():
            if mass_face is not None:
                down = (np.linalg.matrix_power(FLIP_ROT, q) @ R @ FACE_NORMALS[mass_face])[2]
                p *= ECCENTRIC_BOTTOM if down == -1 else ECCENTRIC_TOP if down == 1 else 1.0
            row[f"q={q}"] = p
        total = sum(row.values())
        return {k: p / total for k, p in row.items()}
    if action == "PUSH":
        probs = (0.8, 0.1, 0.1)
        if mass_face is not None:
            side = (R @ FACE_NORMALS[mass_face])[1]
            probs = (0.1, 0.1, 0.8) if side == 1 else (0.1, 0.8, 0.1) if side == -1 else probs
        return dict(zip(MANUAL_OUTCOMES["PUSH"], probs))
    raise KeyError(f"{action!r} is not a manual ARcube action ({sorted(MANUAL_OUTCOMES)})")


def outcome_distribution(n: int, action: str, mass_face: int | None, orbit_d: dict[int, float] | None = None,
                         manual_rows: dict | None = None) -> dict[int, float]:
    """Outcome distribution of ``action`` at node ``n``; ``orbit_d`` replaces :data:`ORBIT_D` (a learned row),
    ``manual_rows["ACTION|position"]`` a manual action's row for a mass at that view position
    (:func:`mass_position`; learned rows, :mod:`ubot.belief.learned`)."""
    r, view = divmod(n, 2)
    R = ROTATIONS[r]
    if action.startswith("ORBIT"):
        k = int(action.split("+")[1]) // 45
        out: dict[int, float] = {}
        for d, p in (ORBIT_D if orbit_d is None else orbit_d).items():
            t = view + k + d
            q, v2 = t // 2, t % 2
            R2 = np.linalg.matrix_power(RZ_MINUS, q % 4) @ R
            m = node_index(_rot(R2), v2)
            out[m] = out.get(m, 0.0) + p
        return out
    # manual: from a diagonal node, reposition (-45 deg) to the square node first; a face turn first
    # brings that face in front (a deterministic orbit, Sec. 5.2.1)
    skill, turn = split_action(action)
    if skill in MANUAL_OUTCOMES and turn in FACE_TURNS:
        n = face_node(n, turn)
        row = (manual_rows or {}).get(f"{skill}|{mass_position(n, mass_face)}")
        if row is None:
            row = hand_built_manual_row(n, skill, mass_face)
        nodes = manual_outcome_nodes(n, skill)
        out = {}
        for label, p in row.items():
            out[nodes[label]] = out.get(nodes[label], 0.0) + p
        return out
    raise KeyError(f"unknown ARcube action {action!r}; actions: {ACTIONS}")


@lru_cache(maxsize=None)
def arcube_blocks(mass_face: int | None, learned: tuple = ()) -> tuple[np.ndarray, np.ndarray]:
    """(T, cost): T[a] the 48 x 48 row-stochastic matrix of action a; cost[a] per node.

    ``learned``: ``LearnedTables.key()`` of :mod:`ubot.belief.learned`, the rows learned from
    the physics in place of the hand-built ones (and their measured mean durations as costs)."""
    rows = {action: (dict(dist), cost) for action, dist, cost in learned}
    manual = {k: row for k, (row, _) in rows.items() if "|" in k}
    T = np.zeros((len(ACTIONS), N_NODES, N_NODES))
    cost = np.zeros((len(ACTIONS), N_NODES))
    def time_of(key: str, hand_built: str) -> float:
        learned_cost = rows[key][1] if key in rows else None
        return COSTS[hand_built] if learned_cost is None else learned_cost

    for a, action in enumerate(ACTIONS):
        orbit_d = rows[action][0] if action in rows and action.startswith("ORBIT") else None
        skill, turn = split_action(action)
        for n in range(N_NODES):
            for m, p in outcome_distribution(n, action, mass_face, orbit_d, manual).items():
                T[a, n, m] += p
            if skill in MANUAL_OUTCOMES:  # the skill where it acts, plus the orbit onto its face
                cost[a, n] = time_of(f"{skill}|{mass_position(face_node(n, turn), mass_face)}", skill)
                orbit = reposition_orbit(turn, n % 2)
                if orbit:
                    cost[a, n] += time_of(orbit, orbit)
            else:
                cost[a, n] = time_of(action, action)
    T.setflags(write=False)
    return T, cost


# ------------------------------------------------------------------ aspects
def aspect_key(labeling: tuple, n: int) -> str:
    r, view = divmod(n, 2)
    top, front, right = (labeling[face_at(r, p)] for p in ("top", "front", "right"))
    if view == 0:
        a, b = sorted((top, front))
        return f"2:{a}-{b}"
    triple = (top, front, right)  # cyclic order fixes the corner's chirality
    i = triple.index(min(triple))
    t = triple[i:] + triple[:i]
    return f"3:{t[0]}-{t[1]}-{t[2]}"


def aspect_features(cube: ARCube, n: int) -> list[Feature]:
    """The aspect geometry of node ``n`` (Fig. 4.5): its tags with cube-frame positions and covariances."""
    r, view = divmod(n, 2)
    positions = ("top", "front") if view == 0 else ("top", "front", "right")
    cov = tuple(tuple(row) for row in (TAG_SIGMA**2 * np.eye(3)).tolist())
    feats = []
    for p in positions:
        f = face_at(r, p)
        feats.append(Feature("artag", int(cube.labeling[f]), tuple((cube.edge / 2 * FACE_NORMALS[f]).tolist()), cov))
    return sorted(feats, key=lambda f: f.id)


def _params(cube: ARCube, n: int, action: str) -> dict:
    """Object-frame action parameters (Sec. 4.2.3.2)."""
    r, view = divmod(n, 2)
    R = ROTATIONS[r]
    s = cube.edge / 2
    if action.startswith("ORBIT"):
        return {"angle_deg": int(action.split("+")[1])}
    action, turn = split_action(action)
    r = face_node(n, turn) // 2
    R = ROTATIONS[r]
    params: dict = {"reposition_deg": reposition_deg(turn, view), "face_turn_deg": turn}
    to_cube = lambda v: (R.T @ np.asarray(v, float)).tolist()  # noqa: E731
    if action == "PUSH":
        params["face"] = face_at(r, "front")
        params["direction"] = to_cube([-1, 0, 0])
    else:  # FLIP grasps near the front, LIFT above the centre, on the left and right faces
        offset = [s / 2, 0, 0] if action == "FLIP" else [0, 0, s / 2]
        params["grasp_left"] = to_cube(np.array([0, -s, 0]) + offset)
        params["grasp_right"] = to_cube(np.array([0, s, 0]) + offset)
    return params


def arcube_atg(cube: ARCube):
    """The cube's full ATG (48 aspect nodes, 19 actions) as a ``networkx.MultiDiGraph``."""
    g = make_atg(cube.name)
    g.graph.update(labeling=list(cube.labeling), mass_face=cube.mass_face, domain="arcube")
    faces = _faces_table()
    for n in range(N_NODES):
        r = n // 2
        add_aspect_node(g, node_name(n), aspect_key(cube.labeling, n), aspect_features(cube, n),
                        faces={p: int(cube.labeling[faces[r, i]]) for i, p in enumerate(POSITION_NAMES)},
                        view="square" if n % 2 == 0 else "diagonal")
    T, cost = arcube_blocks(cube.mass_face)
    for n in range(N_NODES):
        for a, action in enumerate(ACTIONS):
            params = _params(cube, n, action)
            for m in np.nonzero(T[a, n])[0]:
                add_outcome(g, node_name(n), action, action.split("+")[0], params, node_name(int(m)),
                            float(T[a, n, m]), float(cost[a, n]))
    return g


def compile_arcube_set(cubes: list[ARCube], eps: float = 0.01, learned=None) -> CompiledModel:
    """Compile directly (no graphs): one 48 x 48 block per action and mass class.

    ``learned``: a :class:`ubot.belief.learned.LearnedTables` whose rows replace the hand-built ones."""
    learned_key = () if learned is None else learned.key()
    classes_order = sorted({c.mass_face for c in cubes}, key=lambda m: -1 if m is None else m)
    by_class = {m: [c for c in cubes if c.mass_face == m] for m in classes_order}
    ordered = [c for m in classes_order for c in by_class[m]]
    names = [c.name for c in ordered]
    if len(set(names)) != len(names):
        raise ValueError("compile_arcube_set: duplicate cube names")
    labels = np.array([c.labeling for c in ordered], dtype=np.int64)  # (n_obj, 6)
    faces = _faces_table()  # (24, 6)
    # aspect per (object, node) as an integer code, vectorised over objects: a two-tag aspect
    # lo * K + hi, a three-tag one K^2 + (t0 K + t1) K + t2 (rolled so that t0 is least)
    K = int(labels.max()) + 1
    top, front, right = (labels[:, faces[:, POSITION_NAMES.index(p)]] for p in ("top", "front", "right"))  # (n_obj, 24)
    codes = np.empty((len(ordered), 24, 2), dtype=np.int64)  # node 2 r + view
    codes[:, :, 0] = np.minimum(top, front) * K + np.maximum(top, front)
    trip = np.stack([top, front, right], axis=2)
    shift = np.argmin(trip, axis=2)[:, :, None]
    t0, t1, t2 = (np.take_along_axis(trip, (shift + j) % 3, axis=2)[:, :, 0] for j in range(3))
    codes[:, :, 1] = K * K + (t0 * K + t1) * K + t2
    present = np.flatnonzero(np.bincount(codes.ravel(), minlength=K * K * (K + 1)))  # the codes that occur
    lookup = np.zeros(K * K * (K + 1), dtype=np.int64)
    lookup[present] = np.arange(len(present))
    ucodes, inverse = present, lookup[codes.ravel()]
    # aspect indices follow the keys' string order (as they always have: the simulator draws wrong
    # observations by index, so the order is part of every seeded result)
    ukeys = [f"2:{c // K}-{c % K}" if c < K * K else f"3:{(c - K * K) // (K * K)}-{(c - K * K) // K % K}-{c % K}"
             for c in ucodes.tolist()]
    order = sorted(range(len(ukeys)), key=ukeys.__getitem__)
    rank = np.empty(len(order), dtype=np.int64)
    rank[order] = np.arange(len(order))
    uniq, inverse = [ukeys[i] for i in order], rank[inverse]
    classes, start = [], 0
    for m in classes_order:
        T, cost = arcube_blocks(m, learned_key)
        count = len(by_class[m])
        classes.append(BlockClass(start, count, N_NODES, T, np.ones((len(ACTIONS), N_NODES), bool), cost))
        start += count * N_NODES
    node_faces = labels.astype(np.int32)[:, faces[np.arange(N_NODES) // 2]].reshape(-1, 6)  # tag per position
    model = CompiledModel(names, np.arange(len(ordered) + 1) * N_NODES, list(uniq), inverse.astype(np.int64),
                          list(ACTIONS), classes, eps=eps,
                          node_table={"faces": node_faces, "positions": POSITION_NAMES},
                          class_of_object=np.repeat(np.arange(len(classes_order)),
                                                    [len(by_class[m]) for m in classes_order]))
    model.cubes = ordered
    return model


def action_parameters(model: CompiledModel, belief: np.ndarray, action: str) -> dict:
    """Object-frame parameters of ``action`` at the most likely aspect node (Sec. 4.2.3.2)."""
    x = int(np.argmax(belief))
    cube = model.cubes[int(model.object_of_node[x])]
    return {"object": cube.name, "node": node_name(x - int(model.node_offset[model.object_of_node[x]])),
            **_params(cube, x % N_NODES, action)}


# ------------------------------------------------------------------ model sets
#: |M| -> (visually unique cubes, eccentric variants); |M| = 30 with 16 unique is Sec. 5.4's set
NAMED_SETS = {30: (16, 14), 60: (30, 30), 120: (60, 60), 1000: (500, 500), 10000: (5000, 5000),
              100000: (50000, 50000)}


def make_model_set(n_unique: int, n_eccentric: int, seed: int = 0, n_tags: int | None = None) -> list[ARCube]:
    """A reproducible model set: ``n_unique`` visually distinct cubes and ``n_eccentric``
    eccentric twins of them (distinct (cube, mass face) pairs).  Names ``o_0 ... o_{M-1}``."""
    if n_unique < 1 or n_eccentric < 0:
        raise ValueError(f"model set needs n_unique >= 1 and n_eccentric >= 0, got {n_unique}, {n_eccentric}")
    if n_eccentric > 6 * n_unique:
        raise ValueError(f"n_eccentric = {n_eccentric} exceeds six mass faces per unique cube ({6 * n_unique})")
    if n_tags is None:
        n_tags = 6
        while n_visually_distinct(n_tags) < n_unique:
            n_tags += 1
    if n_visually_distinct(n_tags) < n_unique:
        raise ValueError(f"{n_tags} tags give only {n_visually_distinct(n_tags)} distinct cubes < {n_unique}")
    rng = np.random.default_rng(seed)
    chosen: set = set()
    labelings: list[tuple] = []
    combos = list(itertools.combinations(range(n_tags), 6))
    while len(labelings) < n_unique:
        tags = combos[rng.integers(len(combos))]
        lab = canonical_labeling(tuple(rng.permutation(tags).tolist()))
        if lab not in chosen:
            chosen.add(lab)
            labelings.append(lab)
    pairs = [(i, f) for i in range(n_unique) for f in range(6)]
    picks = rng.choice(len(pairs), size=n_eccentric, replace=False) if n_eccentric else []
    specs = [(lab, None) for lab in labelings] + [(labelings[pairs[p][0]], pairs[p][1]) for p in picks]
    order = rng.permutation(len(specs))
    return [ARCube(f"o_{i}", tuple(int(t) for t in specs[j][0]), specs[j][1]) for i, j in enumerate(order)]


def named_model_set(size: int, seed: int = 0) -> list[ARCube]:
    if size not in NAMED_SETS:
        raise ValueError(f"no named model set of size {size}; named sizes: {sorted(NAMED_SETS)}")
    return make_model_set(*NAMED_SETS[size], seed=seed)


# ------------------------------------------------------------------ nodes from poses
_RZ45 = np.array([[np.cos(np.pi / 4), -np.sin(np.pi / 4), 0], [np.sin(np.pi / 4), np.cos(np.pi / 4), 0], [0, 0, 1]])


def view_rotation(R_WO: np.ndarray, p_WO: np.ndarray, p_WR: np.ndarray) -> np.ndarray:
    """R_VO: the cube frame in the view frame of a robot at ``p_WR`` (x from the cube towards the
    robot, horizontal; z up; y = z x x, the robot's right as it faces the cube)."""
    d = np.asarray(p_WR, float)[:2] - np.asarray(p_WO, float)[:2]
    if np.linalg.norm(d) < 1e-9:
        raise ValueError("view_rotation: the robot stands on the cube's centre")
    x = np.array([d[0], d[1], 0.0]) / np.linalg.norm(d)
    z = np.array([0.0, 0.0, 1.0])
    R_WV = np.column_stack([x, np.cross(z, x), z])
    return R_WV.T @ np.asarray(R_WO, float)


def node_of_view(R_VO: np.ndarray) -> tuple[int, float]:
    """The aspect node (Sec. 5.2.2) whose view best matches the cube orientation ``R_VO``, and
    the angle [rad] between them: square nodes (R, sq) expect R_VO = R; diagonal nodes expect
    the view after a +45 deg orbit, R_VO = Rz(-45 deg) R."""
    R_VO = np.asarray(R_VO, float)
    best, err = -1, np.inf
    for r, R in enumerate(ROTATIONS):
        for view, M in ((0, R), (1, _RZ45.T @ R)):
            c = (np.trace(M.T @ R_VO) - 1) / 2
            a = float(np.arccos(np.clip(c, -1.0, 1.0)))
            if a < err:
                best, err = node_index(r, view), a
    return best, err
