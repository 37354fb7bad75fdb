"""Seeded skill trials: each a pure function of (config, seed) returning a small record, so that
learning runs can be spread over a distributed engine (``ubot sweep transitions``) as easily as
run in a loop (``ubot learn-transitions``).

ORBIT trial: a random cube of the |M| = 30 set, 1.1-1.3 m ahead of a balancing uBot-6, turned so
that the robot starts at a square or a diagonal node (+-12 deg of jitter), floor friction
0.6-1.2; ORBIT+45k is executed in the contact simulation (theta = 45k deg wrapped into
[-180, 180)).  The outcome is the landing bin relative to the commanded one, d in -3..+4 (45 deg
steps; "unmodelled" if the cube's node is not on the orbit's circle of bins, e.g. if it was
knocked over), from the ground-truth poses; the camera's aspects before and after are
recorded beside it.
"""

from __future__ import annotations

import math

import numpy as np

from ..belief.arcube import aspect_key, manual_outcome_nodes, mass_position, named_model_set, outcome_distribution
from ..belief.episode_transitions import label_seen
from .skills import MakeSkillScene, SkillSceneConfig, run_orbit, run_skill

__all__ = ["orbit_trial", "orbit_offset", "orbit_jobs", "orbit_summary", "ORBIT_CONFIGS", "MANUAL_CONFIGS",
           "place_jobs", "place_trial",
           "manual_trial", "manual_jobs", "camera_outcome", "manual_summary", "expected_manual_outcomes", "MASS_CLASSES"]

#: the grid of a learning run: every orbit angle from a square and from a diagonal start
ORBIT_CONFIGS = [{"k": k, "view": v} for k in range(1, 8) for v in ("square", "diagonal")]


def orbit_offset(start: int, end: int, k: int) -> int | None:
    """The bin offset d (-3..+4) with which ORBIT+45k took node ``start`` to ``end``, or None."""
    for d in range(-3, 5):
        table = {m for m, p in outcome_distribution(start, f"ORBIT+{45 * k}", None, {d: 1.0}).items() if p > 0}
        if end in table:
            return d
    return None


def orbit_jobs(trials: int, seed: int) -> list[tuple[dict, int]]:
    """(config, seed) for ``trials`` trials of each of :data:`ORBIT_CONFIGS` under base ``seed``."""
    if trials < 1:
        raise ValueError(f"orbit trials = {trials} must be >= 1")
    return [(c, seed * 100_000 + 1_000 * i + j) for i, c in enumerate(ORBIT_CONFIGS) for j in range(trials)]


def orbit_summary(records: list[dict]) -> tuple[dict, dict, int, int]:
    """(counts[action][outcome label], durations[action] of the successful trials, failed, unmodelled)."""
    from ..belief.learned import orbit_label

    counts, durations, failed, unmodelled = {}, {}, 0, 0
    for r in records:
        a = r["skill"]
        counts.setdefault(a, {})
        durations.setdefault(a, [])
        if not r["ok"]:
            failed += 1
            continue
        durations[a].append(r["duration_s"])
        if r["offset"] is None:
            unmodelled += 1
            continue
        label = orbit_label(r["offset"])
        counts[a][label] = counts[a].get(label, 0) + 1
    return counts, durations, failed, unmodelled


def orbit_trial(config: dict, seed: int) -> dict:
    """``config``: {"k": 1..7, "view": "square" | "diagonal"}; returns the trial's record."""
    k, view = int(config["k"]), str(config["view"])
    if not 1 <= k <= 7 or view not in ("square", "diagonal"):
        raise ValueError(f"orbit_trial: config {config} needs k in 1..7 and view 'square' or 'diagonal'")
    rng = np.random.default_rng(seed)
    cubes = named_model_set(30)
    cube = cubes[int(rng.integers(len(cubes)))]
    yaw = math.radians(90 * int(rng.integers(4)) + (45 if view == "diagonal" else 0) + rng.uniform(-12, 12))
    cfg = SkillSceneConfig(cube, distance=float(rng.uniform(0.9, 1.1)), cube_yaw=yaw,
                           friction=float(rng.uniform(0.6, 1.2)), library_cubes=cubes, perception_period=1.0)
    theta = math.remainder(math.radians(45 * k), 2 * math.pi)
    if theta >= math.pi - 1e-9:
        theta -= 2 * math.pi
    out = run_orbit(MakeSkillScene(cfg), theta)
    d = orbit_offset(out.node_before, out.node_after, k) if out.ok else None
    return {"skill": f"ORBIT+{45 * k}", "k": k, "view": view, "seed": int(seed), "cube": cube.name,
            "status": out.status, "ok": out.ok, "duration_s": round(out.duration, 4), "wall_s": round(out.wall_time, 3),
            "node_before": out.node_before, "node_after": out.node_after, "offset": d,
            "node_error_deg": round(out.node_error_deg, 3), "max_pitch_error_deg": round(out.max_pitch_error_deg, 3),
            "aspect_after_truth": aspect_key(cube.labeling, out.node_after),
            "aspect_before_camera": out.camera_aspect_before, "aspect_after_camera": out.camera_aspect_after,
            "friction": round(cfg.friction, 4), "distance": round(cfg.distance, 4)}


MASS_CLASSES = ("uniform", "face", "edge")
#: the eccentric insert each manual skill's trials use (Fig. 5.2), cube-frame faces, cube yawed by
#: 0 or 180 deg so that +z is the top and +-y the sides: LIFT top-heavy (the thesis's example),
#: PUSH side-heavy (pivots), FLIP top-heavy (the mass moves to the base); edge: that face and the
#: front/back one beside it
MANUAL_MASS_FACES = {"LIFT": {"face": (4,), "edge": (4, 0)}, "PUSH": {"face": (2,), "edge": (2, 0)},
                     "FLIP": {"face": (4,), "edge": (4, 0)}}
MANUAL_CONFIGS = [{"skill": a, "mass": m} for a in ("PUSH", "LIFT", "FLIP") for m in MASS_CLASSES]


def expected_manual_outcomes(skill: str, node: int, mass_face: int | None) -> set[int]:
    """The outcomes Sec. 5.2.1 describes as the most likely: the hand-built row's argmax (FLIP,
    LIFT; a side-heavy PUSH: either pivot, the thesis names no direction)."""
    dist = outcome_distribution(node, skill, mass_face)
    if skill == "PUSH" and mass_face is not None and max(dist.values()) >= 0.8 and max(dist, key=dist.get) != node:
        return {m for m in dist if m != node}
    return {max(dist, key=dist.get)}


def camera_outcome(labeling: tuple, node_before: int, skill: str, aspect: str | None) -> str | None:
    """The outcome label of a manual skill whose node has the aspect the camera saw after it
    (:func:`ubot.belief.arcube.aspect_key`), or None if the camera saw no aspect or one that no
    outcome of the row has.  An episode aligns onto the aspect it sees after a manual skill
    (:mod:`ubot.systems.skill_executive`), so this is the transition its observation model meets:
    a 20 deg pivot that the poses round to ``straight`` is ``plus`` / ``minus`` if the camera saw
    the corner."""
    return label_seen(manual_outcome_nodes(node_before, skill), labeling, aspect)


def manual_jobs(trials: int, seed: int) -> list[tuple[dict, int]]:
    if trials < 1:
        raise ValueError(f"manual trials = {trials} must be >= 1")
    return [(c, seed * 100_000 + 1_000 * i + j) for i, c in enumerate(MANUAL_CONFIGS) for j in range(trials)]


def manual_trial(config: dict, seed: int) -> dict:
    """``config``: {"skill": PUSH | LIFT | FLIP, "mass": uniform | face | edge}: one seeded execution
    (a random cube of the |M| = 30 set, 0.95-1.05 m ahead, yaw 0 or 180 deg +-5 deg, floor friction
    0.6-1.2).  ``outcome`` is counted by the camera (:func:`camera_outcome`: the aspect the first
    frame after the skill shows, which the episode's align follows), by the poses' nearest node
    where the camera saw no aspect of the row; ``outcome_from`` says which, and both are kept."""
    from ..perception.arcube_body import CubeMass

    skill, mass = str(config["skill"]), str(config["mass"])
    if skill not in MANUAL_MASS_FACES or mass not in MASS_CLASSES:
        raise ValueError(f"manual_trial: config {config} needs skill in {tuple(MANUAL_MASS_FACES)} and mass in "
                         f"{MASS_CLASSES}")
    rng = np.random.default_rng(seed)
    cubes = named_model_set(30)
    cube = cubes[int(rng.integers(len(cubes)))]
    faces = () if mass == "uniform" else MANUAL_MASS_FACES[skill][mass]
    cube_mass = CubeMass(mass, faces)
    yaw = math.radians(180 * int(rng.integers(2)) + rng.uniform(-5, 5))
    cfg = SkillSceneConfig(cube, distance=float(rng.uniform(0.95, 1.05)), cube_yaw=yaw,
                           friction=float(rng.uniform(0.6, 1.2)), library_cubes=cubes, perception_period=1.0,
                           mass=cube_mass)
    out = run_skill(MakeSkillScene(cfg), skill)
    mass_face = faces[0] if mass == "face" else None  # the ATG models a face insert only (Sec. 5.2.2)
    expected = expected_manual_outcomes(skill, out.node_before, faces[0] if faces else None)
    by_poses = next((label for label, m in manual_outcome_nodes(out.node_before, skill).items()
                     if m == out.node_after), None) if out.ok else None
    by_camera = camera_outcome(cube.labeling, out.node_before, skill, out.camera_aspect_after) if out.ok else None
    return {"skill": skill, "mass": mass, "seed": int(seed), "cube": cube.name, "status": out.status, "ok": out.ok,
            "row": None if mass == "edge" else f"{skill}|{mass_position(out.node_before, mass_face)}",
            "outcome": by_camera if by_camera is not None else by_poses,
            "outcome_from": None if not out.ok else "camera" if by_camera is not None else "poses",
            "outcome_poses": by_poses, "outcome_camera": by_camera,
            "duration_s": round(out.duration, 4), "wall_s": round(out.wall_time, 3),
            "node_before": out.node_before, "node_after": out.node_after,
            "expected": bool(out.ok and out.node_after in expected), "node_error_deg": round(out.node_error_deg, 3),
            "max_pitch_error_deg": round(out.max_pitch_error_deg, 3), "load_n": round(out.load, 3),
            "aspect_after_truth": aspect_key(cube.labeling, out.node_after),
            "aspect_after_camera": out.camera_aspect_after, "cube_moved_m": round(float(
                np.linalg.norm(out.cube_xy - [cfg.distance, 0.0])), 4)}


def manual_summary(records: list[dict]) -> tuple[dict, dict, int, int]:
    """(counts[row][outcome label], durations[row] of the successful trials, failed, unmodelled) over
    the learnable records (uniform and face inserts; ``row`` is ``SKILL|mass position``)."""
    counts, durations, failed, unmodelled = {}, {}, 0, 0
    for r in records:
        if r["row"] is None:
            continue
        counts.setdefault(r["row"], {})
        durations.setdefault(r["row"], [])
        if not r["ok"]:
            failed += 1
            continue
        durations[r["row"]].append(r["duration_s"])
        if r["outcome"] is None:
            unmodelled += 1
            continue
        counts[r["row"]][r["outcome"]] = counts[r["row"]].get(r["outcome"], 0) + 1
    return counts, durations, failed, unmodelled


def place_jobs(trials: int, seed: int) -> list[tuple[dict, int]]:
    """``trials`` seeded PICK-AND-PLACE trials (seeds apart from the other skills')."""
    if trials < 0:
        raise ValueError(f"pick-and-place trials = {trials} must be >= 0")
    return [({"skill": "PICK-AND-PLACE"}, seed * 100_000 + 90_000 + j) for j in range(trials)]


def place_trial(config: dict, seed: int) -> dict:
    """One seeded PICK-AND-PLACE (Sec. 5.4.3): a uniform cube of the |M| = 30 set 0.95-1.05 m ahead,
    yaw +-5 deg, carried to a second table 0.6-0.7 m to the left or right (floor friction 0.6-1.2);
    the placement error and tilt from the poses."""
    if config.get("skill") != "PICK-AND-PLACE":
        raise ValueError(f"place_trial: config {config} needs skill PICK-AND-PLACE")
    rng = np.random.default_rng(seed)
    cubes = [c for c in named_model_set(30) if c.mass_face is None]
    cube = cubes[int(rng.integers(len(cubes)))]
    distance = float(rng.uniform(0.95, 1.05))
    side = 1.0 if rng.integers(2) else -1.0
    target = (distance, side * float(rng.uniform(0.6, 0.7)))
    cfg = SkillSceneConfig(cube, distance=distance, cube_yaw=math.radians(rng.uniform(-5, 5)),
                           friction=float(rng.uniform(0.6, 1.2)), camera=False, place_table=target)
    out = run_skill(MakeSkillScene(cfg), "PICK-AND-PLACE", timeout=150.0)
    return {"skill": "PICK-AND-PLACE", "seed": int(seed), "cube": cube.name, "status": out.status, "ok": out.ok,
            "target": [round(v, 4) for v in target], "placed": [round(float(v), 4) for v in out.cube_xy],
            "place_error_m": round(out.place_error, 4), "tilt_deg": round(out.place_tilt_deg, 2),
            "duration_s": round(out.duration, 4), "wall_s": round(out.wall_time, 3),
            "max_pitch_error_deg": round(out.max_pitch_error_deg, 3)}
