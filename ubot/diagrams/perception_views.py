"""Random views of ARcubes for measuring perception (the perception bench and sweep).

A view: one cube of the set at a random yaw, 0.5-1.5 m from the camera across the floor and
within the horizontal field of view, one of the scene's light directions, and optionally an
occluding box placed between camera and cube so that it hides a target fraction of the
cube's pixels (measured in the label image, bisected on the box's sideways offset).  The
outcome compares what Algorithm 1 reports from the rendered images with the ground truth
of :mod:`ubot.perception.truth`, computed from the pose.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from pydrake.math import RigidTransform, RollPitchYaw

from ..perception.features import detect_tags
from ..perception.hough import AspectLibrary, detect_aspects
from ..perception.hough import INVISIBLE_DEG, VISIBLE_DEG, visible_faces
from ..perception.truth import acceptable_aspects, face_set_key
from .perception_scene import PerceptionScene

__all__ = ["ViewSpec", "ViewOutcome", "sample_view", "run_view", "confusion_counts", "perception_trial",
           "DISTANCE_RANGE"]

DISTANCE_RANGE = (0.5, 1.5)


@dataclass(frozen=True)
class ViewSpec:
    cube: int
    yaw: float
    distance: float
    bearing: float  # rad, left of the camera's heading
    light: int
    occlusion: float = 0.0  # target fraction of the cube's pixels hidden


@dataclass
class ViewOutcome:
    spec: ViewSpec
    reported: str | None  # the aspect key, or None ("no aspect")
    acceptable: set
    none_ok: bool
    outcome: str  # correct / no_aspect / wrong
    occluded_fraction: float
    position_error: float  # m, estimated cube centre vs true (nan without an aspect)
    render_ms: float
    detect_ms: float
    hough_ms: float
    n_tags: int


def sample_view(rng: np.random.Generator, n_cubes: int, n_lights: int, occlusion: float = 0.0) -> ViewSpec:
    cube, yaw, distance = int(rng.integers(n_cubes)), float(rng.uniform(-np.pi, np.pi)), float(rng.uniform(*DISTANCE_RANGE))
    half = np.radians(27.0) - np.arctan(0.16 / distance)  # keep the whole cube inside the 58 deg field of view
    return ViewSpec(cube, yaw, distance, float(rng.uniform(-half, half)), int(rng.integers(n_lights)), float(occlusion))


def _cube_pose(scene: PerceptionScene, spec: ViewSpec) -> RigidTransform:
    X = scene.X_WC
    heading = np.arctan2(X.rotation().matrix()[1, 2], X.rotation().matrix()[0, 2])
    ang = heading + spec.bearing
    base = X.translation()[:2] + spec.distance * np.array([np.cos(ang), np.sin(ang)])
    edge = scene.cubes[spec.cube].cube.edge
    return RigidTransform(RollPitchYaw(0, 0, spec.yaw), [base[0], base[1], edge / 2])


def _place_occluder(scene: PerceptionScene, context, X_WO: RigidTransform, label: int, target: float) -> float:
    """Bisect the occluder's sideways offset until it hides ``target`` of the cube's pixels."""
    pc = scene.plant.GetMyMutableContextFromRoot(context)
    base = (scene.label_image(context) == label).sum()
    if base == 0:
        return 0.0
    cam = scene.X_WC.translation()
    to_cube = X_WO.translation() - cam
    mid = cam + 0.55 * to_cube
    d = to_cube[:2] / np.linalg.norm(to_cube[:2])
    side = np.array([-d[1], d[0], 0.0])
    yaw = np.arctan2(d[1], d[0])

    def hidden(offset: float) -> float:
        p = mid + offset * side
        p[2] = max(0.2, p[2])
        scene.plant.SetFreeBodyPose(pc, scene.occluder, RigidTransform(RollPitchYaw(0, 0, yaw), p))
        return 1.0 - (scene.label_image(context) == label).sum() / base

    lo, hi = 0.0, 0.45  # hidden(lo) large, hidden(hi) ~ 0
    frac = hidden(hi)
    for _ in range(9):
        m = (lo + hi) / 2
        frac = hidden(m)
        if abs(frac - target) < 0.02:
            break
        lo, hi = (m, hi) if frac > target else (lo, m)
    return float(frac)


def run_view(scene: PerceptionScene, library: AspectLibrary, context, spec: ViewSpec) -> ViewOutcome:
    """Pose the scene for ``spec``, render, detect, vote, and judge against the pose."""
    scene.park_all(context)
    pc = scene.plant.GetMyMutableContextFromRoot(context)
    body = scene.cubes[spec.cube]
    X_WO = _cube_pose(scene, spec)
    scene.plant.SetFreeBodyPose(pc, body.body, X_WO)
    frac = 0.0
    if spec.occlusion > 0:
        if scene.occluder is None:
            raise ValueError("run_view: an occluded view needs a scene built with occluder=True")
        frac = _place_occluder(scene, context, X_WO, int(body.label), spec.occlusion)
    context.SetTime(context.get_time() + 1e-3)  # a new frame: fresh depth noise
    t0 = time.perf_counter()
    rgb, depth = scene.images(context, spec.light)
    t1 = time.perf_counter()
    feats = detect_tags(rgb, depth)
    t2 = time.perf_counter()
    R_WC = scene.X_WC.rotation().matrix()
    dets = detect_aspects(feats, library, up=R_WC.T @ np.array([0, 0, 1.0]))
    t3 = time.perf_counter()
    X_CW = scene.X_WC.inverse()
    X_CO = X_CW @ X_WO
    ok, none_ok = acceptable_aspects(body.cube.labeling, X_CO.translation(), X_CO.rotation().matrix(),
                                     edge=body.cube.edge)
    aspects = [d for d in dets if d.is_aspect]
    reported = aspects[0].key if aspects else None
    if reported is None:
        outcome = "correct" if none_ok else "no_aspect"
    else:
        outcome = "correct" if reported in ok else "wrong"
    err = float(np.linalg.norm(aspects[0].position - X_CO.translation())) if aspects else float("nan")
    return ViewOutcome(spec, reported, ok, none_ok, outcome, frac, err, 1e3 * (t1 - t0), 1e3 * (t2 - t1),
                       1e3 * (t3 - t2), len(feats))


def confusion_counts(library: AspectLibrary, scene: PerceptionScene, outcomes: list[ViewOutcome]):
    """(aspect keys, counts[true][reported]; last column "no aspect") over ``outcomes``.  A view's
    true aspect is that of the faces seen at less than the middle of the borderline band
    (67.5 deg); views whose face set has no aspect (one face) are left out."""
    keys = [m.key for m in library.models]
    index = {k: i for i, k in enumerate(keys)}
    counts = np.zeros((len(keys), len(keys) + 1), dtype=int)
    X_CW = scene.X_WC.inverse()
    for o in outcomes:
        body = scene.cubes[o.spec.cube]
        X_CO = X_CW @ _cube_pose(scene, o.spec)
        inc = visible_faces(X_CO.translation(), X_CO.rotation().matrix(), edge=body.cube.edge)
        faces = [f for f in range(6) if inc[f] < (VISIBLE_DEG + INVISIBLE_DEG) / 2]
        true = face_set_key(body.cube.labeling, faces)
        if true is None or true not in index:
            continue
        col = index.get(o.reported, len(keys)) if o.reported is not None else len(keys)
        counts[index[true], col] += 1
    return keys, counts


_SCENES: dict = {}


def perception_trial(config: dict, seed: int) -> dict:
    """One seeded view as a pure function of (config, seed) for sweeps: ``config`` holds
    ``occlusion`` (fraction, default 0) and ``lights`` (light directions drawn from ``light_seed``,
    default 8 from seed 0).  The scene is built once per worker process and reused (building
    it does not depend on the trial)."""
    from ..belief.arcube import named_model_set
    from .perception_scene import MakePerceptionScene, random_light_directions

    occlusion = float(config.get("occlusion", 0.0))
    n_lights, light_seed = int(config.get("lights", 8)), int(config.get("light_seed", 0))
    if not 0.0 <= occlusion < 0.9 or not 1 <= n_lights <= 32:
        raise ValueError(f"perception_trial: config {config}: occlusion in [0, 0.9) and lights in 1..32")
    key = (n_lights, light_seed)
    if key not in _SCENES:
        lights = random_light_directions(np.random.default_rng(light_seed), n_lights)
        cubes = named_model_set(30, seed=0)
        scene = MakePerceptionScene(cubes, lights=lights, occluder=True, seed=light_seed)
        _SCENES[key] = (scene, AspectLibrary.from_cubes(cubes), scene.diagram.CreateDefaultContext())
    scene, library, context = _SCENES[key]
    rng = np.random.default_rng(seed)
    spec = sample_view(rng, len(scene.cubes), n_lights, occlusion)
    context.SetTime(float(seed % 1_000_000) * 1e-3)  # the depth noise of this trial, whatever ran before
    o = run_view(scene, library, context, spec)
    return {"seed": int(seed), "occlusion": occlusion, "cube": scene.cubes[spec.cube].cube.name,
            "distance": round(spec.distance, 4), "yaw": round(spec.yaw, 4), "light": spec.light,
            "reported": o.reported, "acceptable": sorted(o.acceptable), "none_ok": o.none_ok, "outcome": o.outcome,
            "occluded_fraction": round(o.occluded_fraction, 4),
            "position_error_mm": None if not np.isfinite(o.position_error) else round(1e3 * o.position_error, 3),
            "n_tags": o.n_tags, "detect_ms": round(o.detect_ms, 3), "hough_ms": round(o.hough_ms, 3),
            "render_ms": round(o.render_ms, 3)}
