"""Pictures of what the camera saw: detections and voted object frames over the image."""

from __future__ import annotations

import numpy as np

from .camera import XTION, CameraModel

__all__ = ["draw_detections"]


def _project(p_C: np.ndarray, camera: CameraModel) -> np.ndarray:
    return np.array([camera.fx * p_C[0] / p_C[2] + camera.cx, camera.fy * p_C[1] / p_C[2] + camera.cy])


def draw_detections(ax, rgb, features, detections, camera: CameraModel = XTION, axis_length: float = 0.08):
    """Draw ``rgb``, each tag's outline and id, and each detection's object frame (x red, y
    green, z blue) and aspect, on the matplotlib axes ``ax`` (detections in the camera frame:
    :class:`~ubot.perception.hough.AspectDetection`)."""
    ax.imshow(rgb)
    for f in features:
        if f.corners is not None:
            q = np.vstack([f.corners, f.corners[:1]])
            ax.plot(q[:, 0], q[:, 1], "-", color="yellow", lw=1.2)
        ax.text(f.pixel[0], f.pixel[1], str(f.id), color="yellow", fontsize=9, ha="center", va="center",
                bbox=dict(facecolor="black", alpha=0.5, pad=1, lw=0))
    for d in detections:
        if d.position[2] <= 0:
            continue
        o = _project(d.position, camera)
        for k, colour in enumerate(("red", "green", "blue")):
            tip = _project(d.position + axis_length * d.rotation[:, k], camera)
            ax.plot([o[0], tip[0]], [o[1], tip[1]], "-", color=colour, lw=2)
        ax.plot(*o, "o", color="white", ms=4)
        label = d.key if d.key is not None else f"no aspect ({d.reason})"
        ax.text(o[0], o[1] - 30, label, color="white", fontsize=9, ha="center",
                bbox=dict(facecolor="tab:blue" if d.key else "tab:red", alpha=0.7, pad=2, lw=0))
    ax.set_axis_off()
    return ax
