"""Is the door open?  One head-camera depth frame against the map (the door domain's
observation, Sec. 6.5, made in physics).

The robot knows where the door is (its map: the leaf's box when shut) and where it
believes its camera is (its dead-reckoned base pose, its IMU pitch and its joint
encoders); it does not know whether the door is shut.  Every ``step``-th pixel's ray,
cast from that belief, that crosses the leaf's face inside the doorway (``margin`` in from
its edges, ``z_range`` in height) would end on the leaf at depth ``t`` (the camera's z) if
the door were shut.  The frame's depth ``d`` there decides:

* on the leaf: ``|d - t| <= tol + 3 sigma_z(t)`` (Nguyen et al.'s axial noise, Sec. 3.1.1);
* beyond it: ``d > t + beyond`` or no return (farther than the sensor's range; a pixel
  too near to have depth counts as neither);

``"closed"`` when at least ``quorum`` of those pixels are on the leaf, ``"open"`` when at
least ``quorum`` see beyond it, otherwise (or with fewer than ``min_pixels`` door pixels:
the door is not in view) ``None``, "no aspect", and the belief takes no observation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .camera import XTION, CameraModel, depth_sigma

__all__ = ["DoorLeaf", "DoorView", "door_pixels", "classify_door"]


@dataclass(frozen=True)
class DoorLeaf:
    """The shut leaf's box in the map [m]: x0 < x1 across the wall, y0 < y1 along it, up to ``height``."""

    x0: float
    x1: float
    y0: float
    y1: float
    height: float

    def __post_init__(self):
        if not (self.x0 < self.x1 and self.y0 < self.y1 and self.height > 0):
            raise ValueError(f"DoorLeaf {self}: need x0 < x1, y0 < y1 and height > 0")


@dataclass(frozen=True)
class DoorView:
    state: str | None  # "open", "closed" or None (not in view / undecided)
    door_pixels: int  # sampled pixels whose believed ray crosses the doorway
    on_leaf: int
    beyond: int


def door_pixels(X_WC, leaf: DoorLeaf, camera: CameraModel = XTION, step: int = 8, margin: float = 0.1,
                z_range: tuple[float, float] = (0.15, None)) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(rows, columns, expected depth t) of the sampled pixels whose ray from the camera pose
    ``X_WC`` (a ``RigidTransform``, Drake's camera frame: z along the optical axis) meets the
    leaf's face towards the camera inside the doorway."""
    R, o = X_WC.rotation().matrix(), X_WC.translation()
    v, u = np.mgrid[0:camera.height:step, 0:camera.width:step]
    rays_C = np.stack([(u - camera.cx) / camera.fx, (v - camera.cy) / camera.fy, np.ones(u.shape)], axis=-1)
    d = rays_C @ R.T  # world directions per unit depth
    face = leaf.x0 if o[0] < leaf.x0 else leaf.x1
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (face - o[0]) / d[..., 0]
    p = o + t[..., None] * d
    top = leaf.height - margin if z_range[1] is None else z_range[1]
    hit = (np.isfinite(t) & (t > 0) & (p[..., 1] > leaf.y0 + margin) & (p[..., 1] < leaf.y1 - margin)
           & (p[..., 2] > z_range[0]) & (p[..., 2] < top))
    return v[hit], u[hit], t[hit]


def classify_door(depth: np.ndarray, X_WC_believed, leaf: DoorLeaf, camera: CameraModel = XTION, step: int = 8,
                  tol: float = 0.15, beyond: float = 0.35, quorum: float = 0.6, min_pixels: int = 30) -> DoorView:
    """The door's state from a depth frame ``depth`` ((H, W) metres; inf or 0: no return) seen
    from the believed camera pose (module docstring)."""
    depth = np.asarray(depth, dtype=float)
    if depth.shape != (camera.height, camera.width):
        raise ValueError(f"classify_door: depth image {depth.shape}, expected ({camera.height}, {camera.width})")
    if not (0 < quorum <= 1 and tol > 0 and beyond > 0 and min_pixels >= 1):
        raise ValueError(f"classify_door: quorum = {quorum} in (0, 1], tol = {tol} > 0, beyond = {beyond} > 0, "
                         f"min_pixels = {min_pixels} >= 1 needed")
    rows, cols, t = door_pixels(X_WC_believed, leaf, camera, step)
    n = len(t)
    if n < min_pixels:
        return DoorView(None, n, 0, 0)
    d = depth[rows, cols]
    far = np.isposinf(d) | (np.isfinite(d) & (d >= camera.far))  # no return: beyond the sensor's range
    valid = np.isfinite(d) & (d > 0)  # 0 (too near) and NaN count as neither
    on_leaf = valid & (np.abs(d - t) <= tol + 3 * depth_sigma(t))
    past = far | (valid & (d > t + beyond))
    k_leaf, k_past = int(on_leaf.sum()), int(past.sum())
    state = "closed" if k_leaf >= quorum * n else "open" if k_past >= quorum * n else None
    return DoorView(state, n, k_leaf, k_past)
