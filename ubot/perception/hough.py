"""Algorithm 1: the aspect-based generalized Hough transform (Sec. 4.2.2, Fig. 4.4-4.5).

Aspect models (:class:`AspectLibrary`) hold, per aspect of the model set, its features'
object-frame means and covariances and so the fully connected graph of inter-feature
distance Gaussians delta_ij = (|m_i - m_j|, sigma) of Fig. 4.5, built from the ATG aspect
geometry of :func:`ubot.belief.arcube.aspect_features`.

For every pair of observed features (Lines 2-3) the observed distance Gaussian
(mu_ij, sigma_ij) (Line 4) is scored against every model aspect holding that pair (Lines 5-7)
by the Gaussian correlation of the two distributions, int N(mu, s^2) N(delta, s_m^2) =
N(mu - delta; 0, s^2 + s_m^2), normalised to 1 at mu = delta (an overlap coefficient such as
Bhattacharyya's would penalise an observation for being more precise than the model); the pair then casts weighted votes for the object frame (Line 8): the origin
lies on a circle about the line through the two features (Fig. 4.4), sampled at
:data:`CIRCLE_SAMPLES` points.  Two priors weight each vote: the two tags must face the
camera (a tag seen edge-on is not detected), and, when the gravity direction is known
(the robot's IMU and kinematics give it), the cube rests on a face (one object axis
vertical).  Votes go into a Cartesian accumulator (voxels of :data:`VOXEL` m, per aspect,
binned with ``numpy.unique``/``bincount``); the best cells are rescored with each pair's best
vote near the cell, normalised by the aspect's pair count and by the share of observed
features the aspect explains, and multiplied by the fit of a rigid transform (Kabsch) of the
model onto the inliers, which separates mirror-image three-tag aspects that the distances
alone cannot.  The peak gives the aspect (the belief's observation z) and the object pose.

Verification: the pose predicts which cube faces face the camera.  A face seen square-ish
(incidence below :data:`VISIBLE_DEG`) whose tag was not detected means occlusion or a miss,
so the view is reported as "no aspect" rather than as the smaller aspect it shows (which the
belief would take for a different aspect node).  Faces between :data:`VISIBLE_DEG` and
:data:`INVISIBLE_DEG` may or may not be seen.  Weak peaks (score below ``min_score``) and
single tags (Sec. 5.2 ignores one-tag aspects) give "no aspect".
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.sparse.csgraph import connected_components

from ..belief.arcube import EDGE_LENGTH, FACE_NORMALS, N_NODES, ARCube, aspect_features, aspect_key
from .features import FeatureError, TagFeature, validate_features

__all__ = ["AspectModel", "AspectLibrary", "AspectDetection", "aspect_hough", "segment_features", "detect_aspects",
           "visible_faces", "VISIBLE_DEG", "INVISIBLE_DEG", "CIRCLE_SAMPLES", "VOXEL"]

CIRCLE_SAMPLES = 180
VOXEL = 0.005  # m
PEAK_RADIUS = 0.015  # m: a pair supports a peak with its best vote within this radius
FIT_SIGMA = 0.01  # m: Kabsch residual scale
GRAVITY_SIGMA_DEG = 10.0
VISIBLE_DEG = 60.0  # a face at less incidence shows its tag
INVISIBLE_DEG = 88.0  # a face at more incidence does not (sub-pixel ArUco found tags at up to ~85 deg)


@dataclass(frozen=True)
class AspectModel:
    key: str
    ids: tuple[int, ...]  # sorted
    means: np.ndarray  # (k, 3) object frame, rows in ``ids`` order
    sigma: float  # isotropic model standard deviation per feature [m]

    @property
    def n_pairs(self) -> int:
        k = len(self.ids)
        return k * (k - 1) // 2


class AspectLibrary:
    """The model aspects of a set of ARcubes, indexed by feature pair."""

    def __init__(self, models: list[AspectModel], edge: float = EDGE_LENGTH):
        if not models:
            raise ValueError("AspectLibrary: no aspect models")
        self.models = list(models)
        self.edge = float(edge)
        self.index = {m.key: i for i, m in enumerate(self.models)}
        self.by_pair: dict[tuple[int, int], list[tuple[int, int, int]]] = {}
        for k, m in enumerate(self.models):
            for a in range(len(m.ids)):
                for b in range(a + 1, len(m.ids)):
                    self.by_pair.setdefault((m.ids[a], m.ids[b]), []).append((k, a, b))

    @classmethod
    def from_cubes(cls, cubes: list[ARCube]) -> "AspectLibrary":
        """One model per aspect key of the cubes' ATGs (aspect nodes sharing a key share a geometry)."""
        cubes = list(cubes)
        if not cubes:
            raise ValueError("AspectLibrary.from_cubes: no cubes")
        seen: dict[str, AspectModel] = {}
        for cube in cubes:
            for n in range(N_NODES):
                key = aspect_key(cube.labeling, n)
                if key in seen:
                    continue
                feats = sorted(aspect_features(cube, n), key=lambda f: int(f.id))
                sigma = float(np.sqrt(feats[0].cov[0][0]))
                seen[key] = AspectModel(key, tuple(int(f.id) for f in feats),
                                        np.array([f.mean for f in feats], float), sigma)
        return cls(list(seen.values()), cubes[0].edge)

    def __len__(self) -> int:
        return len(self.models)


@dataclass
class AspectDetection:
    """One object hypothesis found in a view."""

    key: str | None  # the aspect (observation z), None: "no aspect"
    ids: tuple[int, ...]  # the tags it explains
    position: np.ndarray  # object origin in the features' frame
    rotation: np.ndarray  # (3, 3) object frame (the aspect model's) to the features' frame
    score: float
    reason: str = ""
    candidates: list[tuple[str, float]] = field(default_factory=list)  # runner-up aspects and scores

    @property
    def is_aspect(self) -> bool:
        return self.key is not None


def segment_features(features: list[TagFeature], edge: float = EDGE_LENGTH) -> list[list[TagFeature]]:
    """Split a view into object hypotheses (Fig. 5.5): tags closer than 1.15 x the distance of
    two adjacent face centres (edge / sqrt 2) are joined (connected components)."""
    feats = list(features)
    if len(feats) < 2:
        return [feats] if feats else []
    p = np.array([np.asarray(f.position, float) for f in feats])
    if not np.all(np.isfinite(p)):
        bad = int(np.where(~np.all(np.isfinite(p), axis=1))[0][0])
        raise FeatureError(f"feature {bad} (tag {feats[bad].id}): position {p[bad].tolist()} is not finite")
    d = np.linalg.norm(p[:, None] - p[None], axis=2)
    n, labels = connected_components(d < 1.15 * edge / np.sqrt(2), directed=False)
    return [[f for f, lab in zip(feats, labels) if lab == c] for c in range(n)]


def _basis(u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors completing ``u`` (rows: one per pair) to orthonormal bases."""
    helper = np.where(np.abs(u[:, [0]]) < 0.9, np.array([[1.0, 0, 0]]), np.array([[0, 1.0, 0]]))
    e1 = np.cross(u, helper)
    e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
    return e1, np.cross(u, e1)


def _kabsch(model: np.ndarray, scene: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Proper rotation R and translation t minimising |R m + t - s|; and the rms residual."""
    mc, sc = model.mean(axis=0), scene.mean(axis=0)
    H = (model - mc).T @ (scene - sc)
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(Vt.T @ U.T)) or 1.0
    R = Vt.T @ np.diag([1.0, 1.0, d]) @ U.T
    t = sc - R @ mc
    res = scene - (model @ R.T + t)
    return R, t, float(np.sqrt((res**2).sum(axis=1).mean()))


def _refine(model_pts: np.ndarray, scene_pts: np.ndarray, centre: np.ndarray, up) -> tuple[np.ndarray, np.ndarray, float]:
    """Least-squares pose of the model on its inliers (the voted centre only picks the branch).

    Wahba's problem (``scipy``'s ``align_vectors``) on the features' offsets from their centroid,
    plus, with gravity known, the model axis that the vote put closest to vertical aligned
    with ``up``; then t = p_mean - R m_mean.  Two features without gravity leave a rotation
    about their axis free: the voted centre is kept as a third point (Kabsch).
    """
    from scipy.spatial.transform import Rotation

    if up is None:
        if len(model_pts) == 2:
            return _kabsch(np.vstack([model_pts, np.zeros(3)]), np.vstack([scene_pts, centre]))
        return _kabsch(model_pts, scene_pts)
    R0, _, _ = _kabsch(np.vstack([model_pts, np.zeros(3)]), np.vstack([scene_pts, centre]))
    k = int(np.argmax(np.abs(R0.T @ up)))
    axis = np.zeros(3)
    axis[k] = np.sign((R0.T @ up)[k])
    mc, sc = model_pts.mean(axis=0), scene_pts.mean(axis=0)
    a = np.vstack([scene_pts - sc, 0.1 * up])
    b = np.vstack([model_pts - mc, 0.1 * axis])
    R = Rotation.align_vectors(a, b)[0].as_matrix()
    tvec = sc - R @ mc
    res = scene_pts - (model_pts @ R.T + tvec)
    return R, tvec, float(np.sqrt((res**2).sum(axis=1).mean()))


def visible_faces(position, rotation, camera=np.zeros(3), edge: float = EDGE_LENGTH) -> np.ndarray:
    """Incidence angle [deg] of each cube face (0-5, cube frame ``rotation``) as seen from ``camera``;
    180 for faces turned away."""
    R = np.asarray(rotation, float)
    centres = np.asarray(position, float) + (edge / 2) * FACE_NORMALS @ R.T
    normals = FACE_NORMALS @ R.T
    view = np.asarray(camera, float) - centres
    cos = np.einsum("ij,ij->i", normals, view) / np.linalg.norm(view, axis=1)
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def aspect_hough(features: list[TagFeature], library: AspectLibrary, up=None, camera=np.zeros(3),
                 min_score: float = 0.3, verify: bool = True) -> list[AspectDetection]:
    """Algorithm 1 on one object hypothesis's features (distinct tag ids).

    Args:
        features: tag features in one frame (e.g. the camera's).
        library: the model aspects.
        up: gravity's "up" in that frame, or None (no resting-on-a-face prior).
        camera: the camera's origin in that frame (for the visibility prior and verification).
        min_score: weaker peaks give "no aspect".
        verify: check the detected tags against the faces the estimated pose shows.
    Returns:
        Detections, strongest first; tags that no aspect explains are left out, and a lone
        tag gives a "no aspect" detection.
    """
    feats = validate_features(features)
    camera = np.asarray(camera, float)
    up = None if up is None else np.asarray(up, float) / np.linalg.norm(up)
    out: list[AspectDetection] = []
    remaining = feats
    while len(remaining) >= 2:
        det = _best_aspect(remaining, library, up, camera, min_score, verify)
        if det is None:
            break
        out.append(det)
        remaining = [f for f in remaining if int(f.id) not in det.ids]
        if not det.ids:
            break
    if len(feats) == 1 or (not out and feats):
        p = np.mean([f.position for f in feats], axis=0)
        out.append(AspectDetection(None, tuple(int(f.id) for f in feats), p, np.eye(3), 0.0,
                                   "a single tag" if len(feats) == 1 else "no aspect explains these tags"))
    return out


def _best_aspect(feats, library, up, camera, min_score, verify) -> AspectDetection | None:
    ids = np.array([int(f.id) for f in feats])
    P = np.array([np.asarray(f.position, float) for f in feats])
    C = np.array([np.asarray(f.cov, float) for f in feats])
    # ---- Lines 2-7: pairs, observed distance Gaussians, scores against model aspects
    rows = []  # (pair index, i, j, aspect k, model a, model b, score)
    pairs = []
    for i in range(len(feats)):
        for j in range(i + 1, len(feats)):
            a_id, b_id = sorted((ids[i], ids[j]))
            ii, jj = (i, j) if ids[i] == a_id else (j, i)
            matches = library.by_pair.get((int(a_id), int(b_id)))
            if not matches:
                continue
            d = P[jj] - P[ii]
            mu = float(np.linalg.norm(d))
            u = d / mu
            s2 = float(u @ (C[ii] + C[jj]) @ u)
            pairs.append((ii, jj))
            for k, a, b in matches:
                m = library.models[k]
                delta = float(np.linalg.norm(m.means[b] - m.means[a]))
                sm2 = 2 * m.sigma**2
                bc = np.exp(-0.5 * (mu - delta) ** 2 / (s2 + sm2))
                if bc > 1e-3:
                    rows.append((len(pairs) - 1, ii, jj, k, a, b, bc))
    if not rows:
        return None
    R_ = np.array(rows, dtype=object)
    pair_of = R_[:, 0].astype(int)
    I, J, K, A, B = (R_[:, c].astype(int) for c in range(1, 6))
    score = R_[:, 6].astype(float)
    means = [library.models[k].means for k in K]
    ma = np.array([m[a] for m, a in zip(means, A)])
    mb = np.array([m[b] for m, b in zip(means, B)])
    # ---- Line 8: votes on the circle of Fig. 4.4 (origin O = 0 of the model frame)
    um = (mb - ma) / np.linalg.norm(mb - ma, axis=1, keepdims=True)
    t = np.einsum("ij,ij->i", -ma, um)
    rm = -ma - t[:, None] * um
    r = np.linalg.norm(rm, axis=1)
    rm_hat = rm / np.maximum(r, 1e-12)[:, None]
    ps, qs = P[I], P[J]
    dist = np.linalg.norm(qs - ps, axis=1)
    us = (qs - ps) / dist[:, None]
    centre = ps + (t * dist / np.linalg.norm(mb - ma, axis=1))[:, None] * us
    e1, e2 = _basis(us)
    phi = np.linspace(0, 2 * np.pi, CIRCLE_SAMPLES, endpoint=False)
    radial = np.cos(phi)[None, :, None] * e1[:, None] + np.sin(phi)[None, :, None] * e2[:, None]  # (n, S, 3)
    votes = centre[:, None] + r[:, None, None] * radial
    # rotation model -> scene per vote: [us, radial, us x radial] [um, rm_hat, um x rm_hat]^T
    Ms = np.stack([np.broadcast_to(us[:, None], radial.shape), radial, np.cross(us[:, None], radial)], axis=-1)
    Mm = np.stack([um, rm_hat, np.cross(um, rm_hat)], axis=-1)  # (n, 3, 3)
    Rot = Ms @ np.transpose(Mm, (0, 2, 1))[:, None]  # (n, S, 3, 3)
    # visibility prior: both tags' outward normals (away from the origin) face the camera
    w = np.repeat(score[:, None], CIRCLE_SAMPLES, axis=1)
    for pts, mod in ((ps, ma), (qs, mb)):
        n_scene = np.einsum("nsij,nj->nsi", Rot, mod / np.linalg.norm(mod, axis=1, keepdims=True))
        view = camera - pts
        cos = np.einsum("nsi,ni->ns", n_scene, view / np.linalg.norm(view, axis=1, keepdims=True))
        w *= 1.0 / (1.0 + np.exp(-(cos - 0.1) / 0.03))
    if up is not None:  # resting on a face: some object axis is vertical
        g = np.abs(np.einsum("nsij,i->nsj", Rot, up)).max(axis=2)
        ang = np.degrees(np.arccos(np.clip(g, -1.0, 1.0)))
        w *= np.exp(-0.5 * (ang / GRAVITY_SIGMA_DEG) ** 2)
    # ---- the accumulator: voxels per aspect
    flat_votes = votes.reshape(-1, 3)
    flat_w = w.ravel()
    flat_k = np.repeat(K, CIRCLE_SAMPLES)
    flat_pair = np.repeat(pair_of, CIRCLE_SAMPLES)
    keep = flat_w > 1e-4
    if not keep.any():
        return None
    cells = np.floor(flat_votes[keep] / VOXEL).astype(np.int64)
    keys = np.column_stack([flat_k[keep], cells])
    uniq, inv = np.unique(keys, axis=0, return_inverse=True)
    tally = np.bincount(inv.ravel(), weights=flat_w[keep])
    best_cells = np.argsort(tally)[::-1][:24]
    hyps, pre = [], []
    kv, wv, pv, xv = flat_k[keep], flat_w[keep], flat_pair[keep], flat_votes[keep]
    for c in best_cells:
        k = int(uniq[c, 0])
        in_cell = (inv.ravel() == c)
        x0 = (xv[in_cell] * wv[in_cell, None]).sum(axis=0) / wv[in_cell].sum()
        near = (kv == k) & (np.linalg.norm(xv - x0, axis=1) < PEAK_RADIUS)
        support, inlier_pairs, pts = 0.0, [], []
        for pi in np.unique(pv[near]):
            sel = near & (pv == pi)
            best = int(np.argmax(np.where(sel, wv, -1.0)))
            support += wv[best]
            if wv[best] > 0.2:
                inlier_pairs.append(int(pi))
                # sub-sample peak: the pair's votes near the peak, weighted
                pts.append(((xv[sel] * wv[sel, None]).sum(axis=0) / wv[sel].sum(), wv[best]))
        if not inlier_pairs:
            continue
        x = sum(p * wt for p, wt in pts) / sum(wt for _, wt in pts)
        explained = sorted({int(ids[i]) for pi in inlier_pairs for i in pairs[pi]})
        model = library.models[k]
        pre.append(((support / model.n_pairs) * (len(explained) / len(feats)), k, tuple(explained), x))
    if not pre:
        return None
    # branch and bound: the fit factor is <= 1, so a candidate whose score before the fit does not
    # beat the best fitted score cannot win; the winner is the one refining them all would give
    pre.sort(key=lambda h: -h[0])
    for s0, k, explained, x in pre:
        if hyps and s0 <= hyps[0][0]:
            hyps.append((s0, k, explained, x, None))  # an upper bound, for the runner-up list
            continue
        model = library.models[k]
        idx = [model.ids.index(t) for t in explained]
        Rk, tk, rms = _refine(model.means[idx], P[[list(ids).index(t) for t in explained]], x, up)
        hyps.append((s0 * np.exp(-0.5 * (rms / FIT_SIGMA) ** 2), k, explained, tk, Rk))
        hyps.sort(key=lambda h: -h[0])
    s, k, explained, pos, rot = hyps[0]
    cands = []
    for h in hyps[1:]:
        name = library.models[h[1]].key
        if name != library.models[k].key and name not in [c[0] for c in cands]:
            cands.append((name, float(h[0])))
    key = library.models[k].key
    if s < min_score:
        return AspectDetection(None, explained, pos, rot, float(s), f"weak peak ({key}: {s:.2f} < {min_score})", cands[:3])
    if verify:
        inc = visible_faces(pos, rot, camera, library.edge)
        model = library.models[k]
        # the model's faces: which cube faces hold the explained tags (outward normal of each feature)
        held = {int(np.argmax(FACE_NORMALS @ (model.means[model.ids.index(t)]))) for t in explained}
        shown = {f for f in range(6) if inc[f] < VISIBLE_DEG}
        if not shown <= held:
            missing = sorted(shown - held)
            return AspectDetection(None, explained, pos, rot, float(s),
                                   f"occluded or missed: the pose shows {len(shown)} faces square-on but only "
                                   f"{len(explained)} tags were found (faces {missing} at "
                                   f"{', '.join(f'{inc[f]:.0f}' for f in missing)} deg)", cands[:3])
    return AspectDetection(key, explained, pos, rot, float(s), "", cands[:3])


def detect_aspects(features: list[TagFeature], library: AspectLibrary, up=None, camera=np.zeros(3),
                   min_score: float = 0.3) -> list[AspectDetection]:
    """A whole view: segment into object hypotheses, then Algorithm 1 on each."""
    out = []
    for segment in segment_features(features, library.edge):
        out.extend(aspect_hough(segment, library, up, camera, min_score))
    return out
