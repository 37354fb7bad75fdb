"""Perception: ARcube aspects seen by uBot-6's head camera (Sec. 4.2.2, 5.1-5.2, Algorithm 1).

Random views (seeded) of cubes of the |M| = 30 model set (Sec. 5.4's, the set of Table 5.2)
on the floor, 0.5-1.5 m in front of the head camera (uBot-6 balancing, head tilted down),
random yaw, one of --lights random light directions; rendered by Drake's VTK engine at
640 x 480 with Xtion-like depth noise; tags detected with OpenCV (AprilTag 36h11); aspects
by Algorithm 1.  Ground truth from the cube's pose (faces seen at < 60 deg incidence show
their tag, > 88 deg do not, between either; the strict figure takes the faces below 67.5 deg).
The camera is posed kinematically where the head puts it when tilted 0.86 rad down (the head's
motor could not hold that tilt while balancing; what a view shows depends only on the camera's
position relative to the cube).  Then --occluded-views views per occlusion level
with a box hiding 10%, 30% and 50% of the cube's pixels.  Goals: >= 98% correct at <= 1.2 m
unoccluded; wrong aspects (not "no aspect") <= 1% at every occlusion level; detection + Hough
<= 30 ms median per frame (render time reported apart).  --observation-model FILE writes the
measured confusion P(z | true aspect) that `CompiledModel` loads in place of eps.
"""

from __future__ import annotations

import numpy as np
from tqdm import tqdm

from . import BenchResult

DESCRIPTION = __doc__
LEVELS = (0, 10, 30, 50)
BANDS = ((0.5, 0.8), (0.8, 1.2), (1.2, 1.5))
KEYS = {
    "views": "unoccluded views rendered",
    "occluded_views_per_level": "views per occlusion level (10, 30, 50%)",
    "accuracy_unoccluded_near": "fraction correct, unoccluded, <= 1.2 m (goal >= 0.98)",
    "accuracy_unoccluded_all": "fraction correct, unoccluded, all distances",
    "no_aspect_rate_unoccluded": "fraction 'no aspect' where an aspect was expected, unoccluded",
    "borderline_rate": "fraction of unoccluded views with a face at 60-88 deg (either answer accepted)",
    "accuracy_strict_unoccluded": "fraction reporting exactly the aspect of the faces seen at < 67.5 deg (the "
                                  "confusion matrix's diagonal), unoccluded",
    "position_error_median_mm": "median error of the voted cube centre, unoccluded views with an aspect [mm]",
    "detect_hough_median_ms": "tag detection + Algorithm 1 per 640 x 480 frame, median [ms] (goal <= 30)",
    "detect_hough_p95_ms": "... 95th percentile [ms]",
    "detect_median_ms": "tag detection alone, median [ms]",
    "hough_median_ms": "segmentation + Algorithm 1 alone, median [ms]",
    "render_median_ms": "colour + depth render per frame, median [ms]",
    "render_p95_ms": "... 95th percentile [ms]",
}
for _b in BANDS:
    KEYS[f"accuracy_unoccluded_{int(_b[0] * 100)}_{int(_b[1] * 100)}cm"] = f"fraction correct, unoccluded, {_b[0]}-{_b[1]} m"
for _l in LEVELS:
    KEYS[f"wrong_aspect_rate_occluded_{_l}"] = f"fraction reporting a wrong aspect, {_l}% occluded (goal <= 0.01)"
    KEYS[f"accuracy_occluded_{_l}"] = f"fraction correct, {_l}% occluded"
    KEYS[f"no_aspect_rate_occluded_{_l}"] = f"fraction 'no aspect' where an aspect was expected, {_l}% occluded"
    if _l:
        KEYS[f"occluded_fraction_mean_{_l}"] = f"measured hidden fraction of the cube's pixels, target {_l}%"


def add_arguments(parser) -> None:
    parser.add_argument("--views", type=int, default=1000, help="unoccluded views (default 1000)")
    parser.add_argument("--occluded-views", type=int, default=None,
                        help="views per occlusion level 10/30/50%% (default: views / 4)")
    parser.add_argument("--lights", type=int, default=8, help="random light directions, one renderer each (default 8)")
    parser.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    parser.add_argument("--observation-model", metavar="FILE",
                        help="write the measured confusion matrix P(z | true aspect) as JSON")


def run(args) -> BenchResult:
    from ..belief.arcube import named_model_set
    from ..diagrams.perception_scene import MakePerceptionScene, random_light_directions
    from ..diagrams.perception_views import run_view, sample_view
    from ..perception.hough import AspectLibrary
    from ..belief.observation_model import write_observation_model
    from ..diagrams.perception_views import confusion_counts

    occluded = args.views // 4 if args.occluded_views is None else args.occluded_views
    if args.views < 1 or occluded < 0 or not 1 <= args.lights <= 32:
        raise ValueError(f"--views ({args.views}) >= 1, --occluded-views ({occluded}) >= 0 and "
                         f"--lights ({args.lights}) in 1..32 are needed")
    rng = np.random.default_rng(args.seed)
    cubes = named_model_set(30, seed=0)
    library = AspectLibrary.from_cubes(cubes)
    scene = MakePerceptionScene(cubes, lights=random_light_directions(rng, args.lights), occluder=True, seed=args.seed)
    context = scene.diagram.CreateDefaultContext()
    plan = [(0, sample_view(rng, len(cubes), args.lights)) for _ in range(args.views)]
    for level in LEVELS[1:]:
        plan += [(level, sample_view(rng, len(cubes), args.lights, level / 100)) for _ in range(occluded)]
    results = {lvl: [] for lvl in LEVELS}
    for level, spec in tqdm(plan, desc="bench perception: views", unit="view"):
        results[level].append(run_view(scene, library, context, spec))
    clear = results[0]
    figures: dict[str, float] = {"views": float(len(clear)), "occluded_views_per_level": float(occluded)}
    rate = lambda outs, what: float(np.mean([o.outcome == what for o in outs])) if outs else 0.0  # noqa: E731
    near = [o for o in clear if o.spec.distance <= 1.2]
    figures["accuracy_unoccluded_near"] = rate(near, "correct")
    figures["accuracy_unoccluded_all"] = rate(clear, "correct")
    figures["no_aspect_rate_unoccluded"] = rate(clear, "no_aspect")
    figures["borderline_rate"] = float(np.mean([o.none_ok and bool(o.acceptable) or len(o.acceptable) > 1
                                                for o in clear]))
    keys, counts = confusion_counts(library, scene, clear)
    figures["accuracy_strict_unoccluded"] = float(np.trace(counts[:, :-1]) / max(1, counts.sum()))
    errs = [o.position_error for o in clear if np.isfinite(o.position_error)]
    figures["position_error_median_mm"] = 1e3 * float(np.median(errs)) if errs else 0.0
    for lo, hi in BANDS:
        band = [o for o in clear if lo <= o.spec.distance < hi or (hi == 1.5 and o.spec.distance == hi)]
        figures[f"accuracy_unoccluded_{int(lo * 100)}_{int(hi * 100)}cm"] = rate(band, "correct")
    for level in LEVELS:
        outs = results[level]
        figures[f"wrong_aspect_rate_occluded_{level}"] = rate(outs, "wrong")
        figures[f"accuracy_occluded_{level}"] = rate(outs, "correct")
        figures[f"no_aspect_rate_occluded_{level}"] = rate(outs, "no_aspect")
        if level:
            figures[f"occluded_fraction_mean_{level}"] = float(np.mean([o.occluded_fraction for o in outs])) if outs else 0.0
    every = [o for lvl in LEVELS for o in results[lvl]]
    dh = np.array([o.detect_ms + o.hough_ms for o in every])
    figures["detect_hough_median_ms"] = float(np.median(dh))
    figures["detect_hough_p95_ms"] = float(np.percentile(dh, 95))
    figures["detect_median_ms"] = float(np.median([o.detect_ms for o in every]))
    figures["hough_median_ms"] = float(np.median([o.hough_ms for o in every]))
    render = np.array([o.render_ms for o in every])
    figures["render_median_ms"] = float(np.median(render))
    figures["render_p95_ms"] = float(np.percentile(render, 95))
    rows = []
    for level in LEVELS:
        outs = results[level]
        rows.append([f"{level}%", len(outs), rate(outs, "correct"), rate(outs, "no_aspect"), rate(outs, "wrong")])
    notes = ["unoccluded by distance: " + ", ".join(
        f"{lo}-{hi} m {figures[f'accuracy_unoccluded_{int(lo * 100)}_{int(hi * 100)}cm']:.3f}" for lo, hi in BANDS),
        f"<= 1.2 m unoccluded: {figures['accuracy_unoccluded_near']:.3f} correct (goal >= 0.98); "
        f"borderline views {figures['borderline_rate']:.3f}; centre error median {figures['position_error_median_mm']:.1f} mm",
        f"detection + Hough median {figures['detect_hough_median_ms']:.1f} ms, p95 {figures['detect_hough_p95_ms']:.1f} ms "
        f"(goal <= 30 ms median); render median {figures['render_median_ms']:.0f} ms, p95 {figures['render_p95_ms']:.0f} ms",
        "Thesis: no perception figures are given (Sec. 5.2 assumes ARtags are 'easily identified'); the ABP's "
        "hand-set observation noise is eps = 0.01."]
    wrong = [o for lvl in LEVELS for o in results[lvl] if o.outcome == "wrong"]
    for o in wrong[:5]:
        notes.append(f"  wrong: {o.reported} for {sorted(o.acceptable)} at {o.spec.distance:.2f} m, "
                     f"yaw {np.degrees(o.spec.yaw):.0f} deg, {o.spec.occlusion:.0%} occluded")
    if args.observation_model:
        path = write_observation_model(args.observation_model, keys, counts,
                                       provenance={"command": f"ubot bench perception --views {args.views} "
                                                              f"--lights {args.lights} --seed {args.seed}",
                                                   "views": len(clear)})
        notes.append(f"wrote {path}")
    return BenchResult(["occlusion", "views", "correct", "no aspect", "wrong"], rows, figures, notes)
