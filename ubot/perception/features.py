"""Tag features (Sec. 5.1): AprilTag detections turned into 3-D points.

Detector: OpenCV's ArUco module with the ``tag36h11`` dictionary and sub-pixel corner
refinement (``cv2.aruco.ArucoDetector``; its AprilTag refinement lost tags seen at 50-60 deg
that the sub-pixel one keeps, measured on the perception benchmark's views).  Chosen over ``pupil-apriltags`` because the same
library generates the tag images (:mod:`ubot.perception.tags`), draws the notebook's
overlays and ships wheels for every platform we run on.

A feature is the tag id and the 3-D position of its centre in the camera frame: the centre
pixel (intersection of the diagonals) back-projected at the median depth of the pixels
inside the tag.  Its covariance is diagonal in the camera frame: lateral
(0.5 px * z / f)^2, axial :func:`~ubot.perception.camera.depth_sigma` (z)^2.  The tag's
orientation is discarded, as in the thesis.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from .camera import XTION, CameraModel, depth_sigma
from .tags import tag_dictionary

__all__ = ["TagFeature", "FeatureError", "detect_tags", "validate_features", "detector"]

PIXEL_SIGMA = 0.5  # px, corner-refined centre


class FeatureError(ValueError):
    """A feature list or image that cannot be used; the message names what is wrong."""


@dataclass(frozen=True)
class TagFeature:
    id: int
    position: np.ndarray  # (3,) camera frame [m]
    cov: np.ndarray  # (3, 3)
    pixel: tuple[float, float] = (np.nan, np.nan)
    corners: np.ndarray | None = field(default=None, compare=False, repr=False)  # (4, 2) px


_DETECTOR = None


def detector() -> cv2.aruco.ArucoDetector:
    global _DETECTOR
    if _DETECTOR is None:
        params = cv2.aruco.DetectorParameters()
        params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
        _DETECTOR = cv2.aruco.ArucoDetector(tag_dictionary(), params)
    return _DETECTOR


def _gray(rgb) -> np.ndarray:
    img = np.asarray(rgb)
    if img.size == 0 or img.ndim not in (2, 3) or min(img.shape[:2]) < 8:
        raise FeatureError(f"colour image of shape {img.shape}: an H x W (x 3 or 4) image of at least 8 x 8 is needed")
    if img.ndim == 3:
        if img.shape[2] not in (3, 4):
            raise FeatureError(f"colour image of shape {img.shape}: 3 (RGB) or 4 (RGBA) channels expected")
        img = cv2.cvtColor(np.ascontiguousarray(img[:, :, :3], dtype=np.uint8), cv2.COLOR_RGB2GRAY)
    return np.ascontiguousarray(img, dtype=np.uint8)


def detect_tags(rgb, depth, camera: CameraModel = XTION) -> list[TagFeature]:
    """Detect tags in ``rgb`` and locate them with ``depth`` (H x W metres; inf/0 = no return).

    A tag whose inner pixels have no valid depth is dropped (it cannot be located)."""
    gray = _gray(rgb)
    z_img = np.asarray(depth, dtype=np.float64)
    if z_img.ndim == 3:
        z_img = z_img[:, :, 0]
    if z_img.shape != gray.shape:
        raise FeatureError(f"depth image of shape {z_img.shape} does not match the colour image {gray.shape}")
    corners, ids, _ = detector().detectMarkers(gray)
    if ids is None:
        return []
    out = []
    h, w = gray.shape
    for c, tag in zip(corners, ids.ravel()):
        q = c.reshape(4, 2).astype(np.float64)
        centre = _diagonal_intersection(q)
        inner = centre + 0.6 * (q - centre)  # the inner 60% of the quad: away from the face's edges
        mask = np.zeros((h, w), np.uint8)
        cv2.fillConvexPoly(mask, np.round(inner).astype(np.int32), 1)
        z = z_img[mask.astype(bool)]
        z = z[np.isfinite(z) & (z > 0)]
        if z.size < 3:
            continue
        zc = float(np.median(z))
        x = (centre[0] - camera.cx) * zc / camera.fx
        y = (centre[1] - camera.cy) * zc / camera.fy
        lateral = (PIXEL_SIGMA * zc / camera.fx) ** 2
        cov = np.diag([lateral, lateral, float(depth_sigma(zc)) ** 2])
        out.append(TagFeature(int(tag), np.array([x, y, zc]), cov, (float(centre[0]), float(centre[1])), q))
    return out


def _diagonal_intersection(q: np.ndarray) -> np.ndarray:
    p, r = q[0], q[2] - q[0]
    s, t = q[1], q[3] - q[1]
    denom = r[0] * t[1] - r[1] * t[0]
    if abs(denom) < 1e-9:
        return q.mean(axis=0)
    u = ((s - p)[0] * t[1] - (s - p)[1] * t[0]) / denom
    return p + u * r


def validate_features(features) -> list[TagFeature]:
    """Refuse a feature list that Algorithm 1 cannot use: non-finite positions, a covariance
    that is not 3 x 3 symmetric positive definite, or a tag id twice (one object shows each
    tag once: segment a multi-object view first, :func:`~ubot.perception.hough.segment_features`)."""
    feats = list(features)
    seen: dict[int, int] = {}
    for k, f in enumerate(feats):
        if not isinstance(f, TagFeature):
            raise FeatureError(f"feature {k}: a TagFeature expected, got {type(f).__name__}")
        if isinstance(f.id, bool) or not isinstance(f.id, (int, np.integer)):
            raise FeatureError(f"feature {k}: tag id {f.id!r} is not an integer")
        p = np.asarray(f.position, float)
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise FeatureError(f"feature {k} (tag {f.id}): position {p.tolist()} must be three finite numbers")
        c = np.asarray(f.cov, float)
        if c.shape != (3, 3) or not np.all(np.isfinite(c)) or not np.allclose(c, c.T, atol=1e-12):
            raise FeatureError(f"feature {k} (tag {f.id}): covariance must be a finite symmetric 3 x 3 matrix")
        if np.linalg.eigvalsh(c).min() <= 0:
            raise FeatureError(f"feature {k} (tag {f.id}): covariance is not positive definite")
        if int(f.id) in seen:
            raise FeatureError(f"features {seen[int(f.id)]} and {k} both carry tag id {f.id}: one object shows each "
                               "tag once; segment the view first (segment_features)")
        seen[int(f.id)] = k
    return feats
