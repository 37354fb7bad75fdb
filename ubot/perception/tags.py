"""AprilTag images and the textured ARcube mesh (Sec. 5.1, Fig. 5.1).

Each face of an ARcube carries one tag of the ``tag36h11`` family, centred, with a white
quiet zone around its black border (a detector needs the contrast).  The cube's visual is
an OBJ + MTL + PNG triple generated into a cache folder (``$UBOT_CACHE`` or
``~/.cache/ubot``), one per face labelling, so the rendered cube *is* that model.

Tag images come from OpenCV's ArUco module (``cv2.aruco.DICT_APRILTAG_36h11``,
``generateImageMarker``): the same dictionary the detector decodes.
"""

from __future__ import annotations

import hashlib
import os
from functools import lru_cache
from pathlib import Path

import cv2
import numpy as np

from ..belief.arcube import EDGE_LENGTH, FACE_NORMALS
from ..fileio import atomic_write_bytes, atomic_write_text

__all__ = ["TAG_FAMILY", "TAG_FRACTION", "N_TAGS", "tag_dictionary", "tag_image", "face_image",
           "cube_texture", "cube_mesh", "cache_dir", "face_tangents", "validate_labeling"]

#: the family of Sec. 5.1's ARtags here: AprilTag 36h11 (587 ids)
TAG_FAMILY = cv2.aruco.DICT_APRILTAG_36h11
#: tag side (black border included) as a fraction of the cube's edge; the rest is white
TAG_FRACTION = 0.7
FACE_PIXELS = 320  # texture pixels per face side
N_TAGS = 587


@lru_cache(maxsize=1)
def tag_dictionary():
    return cv2.aruco.getPredefinedDictionary(TAG_FAMILY)


def validate_labeling(labeling) -> tuple[int, ...]:
    """A face labelling: six distinct tag ids of the family, faces ``+x, -x, +y, -y, +z, -z``."""
    try:
        lab = tuple(int(t) for t in labeling)
    except (TypeError, ValueError):
        raise ValueError(f"ARcube labelling {labeling!r}: six integer tag ids expected") from None
    if len(lab) != 6:
        raise ValueError(f"ARcube labelling {lab}: six tag ids expected (one per face), got {len(lab)}")
    if any(not float(t).is_integer() for t in labeling) or any(isinstance(t, bool) for t in labeling):
        raise ValueError(f"ARcube labelling {tuple(labeling)}: tag ids must be integers")
    repeated = sorted({t for t in lab if lab.count(t) > 1})
    if repeated:
        raise ValueError(f"ARcube labelling {lab}: tag id(s) {repeated} repeated; each face needs its own tag")
    bad = [t for t in lab if not 0 <= t < N_TAGS]
    if bad:
        raise ValueError(f"ARcube labelling {lab}: tag id(s) {bad} outside tag36h11's 0..{N_TAGS - 1}")
    return lab


def tag_image(tag_id: int, side_pixels: int) -> np.ndarray:
    """The tag's black-bordered 8 x 8 cell image (uint8, 0 black / 255 white)."""
    return cv2.aruco.generateImageMarker(tag_dictionary(), int(tag_id), int(side_pixels), borderBits=1)


def face_image(tag_id: int, pixels: int = FACE_PIXELS) -> np.ndarray:
    """One face: white, the tag centred at :data:`TAG_FRACTION` of the side, a thin grey rim."""
    cells = 8
    side = int(round(pixels * TAG_FRACTION / cells)) * cells  # whole pixels per cell: crisp edges
    img = np.full((pixels, pixels), 255, np.uint8)
    o = (pixels - side) // 2
    img[o:o + side, o:o + side] = tag_image(tag_id, side)
    rim = max(2, pixels // 80)
    img[:rim, :] = img[-rim:, :] = img[:, :rim] = img[:, -rim:] = 150
    return img


def cube_texture(labeling) -> np.ndarray:
    """RGB atlas, 3 x 2 faces: row 0 holds faces 0-2, row 1 faces 3-5."""
    lab = validate_labeling(labeling)
    p = FACE_PIXELS
    atlas = np.zeros((2 * p, 3 * p), np.uint8)
    for f, tag in enumerate(lab):
        r, c = divmod(f, 3)
        atlas[r * p:(r + 1) * p, c * p:(c + 1) * p] = face_image(tag)
    return np.repeat(atlas[:, :, None], 3, axis=2)


def face_tangents(face: int) -> tuple[np.ndarray, np.ndarray]:
    """(u, v) unit vectors on face ``face`` with ``u x v = n``: the image's x runs along u and
    its rows run along -v, so seen from outside the tag is not mirrored (a mirrored tag
    does not decode)."""
    n = FACE_NORMALS[face].astype(float)
    up = np.array([0.0, 0.0, 1.0]) if abs(n[2]) < 0.5 else np.array([1.0, 0.0, 0.0])
    v = up - n * (up @ n)
    v /= np.linalg.norm(v)
    u = np.cross(v, n)
    return u, v


def cache_dir() -> Path:
    root = os.environ.get("UBOT_CACHE") or os.path.join(os.path.expanduser("~"), ".cache", "ubot")
    return Path(root) / "arcube"


def _obj_text(edge: float, png_name: str, mtl_name: str) -> tuple[str, str]:
    s = edge / 2
    lines = [f"mtllib {mtl_name}", "o arcube"]
    vt, vn, faces = [], [], []
    for f in range(6):
        n = FACE_NORMALS[f].astype(float)
        u, v = face_tangents(f)
        r, c = divmod(f, 3)
        corners = [(-1, -1), (1, -1), (1, 1), (-1, 1)]  # (a, b) along (u, v), counter-clockwise from outside
        for a, b in corners:
            p = s * n + s * a * u + s * b * v
            lines.append(f"v {p[0]:.6f} {p[1]:.6f} {p[2]:.6f}")
            # texture: image x along u, image rows along -v; OBJ's t runs upwards
            tx = (c + (a + 1) / 2) / 3
            ty = 1.0 - (r + (1 - b) / 2) / 2
            vt.append(f"vt {tx:.6f} {ty:.6f}")
        vn.append(f"vn {n[0]:.1f} {n[1]:.1f} {n[2]:.1f}")
        k = 4 * f
        faces.append(f"f {k + 1}/{k + 1}/{f + 1} {k + 2}/{k + 2}/{f + 1} {k + 3}/{k + 3}/{f + 1} {k + 4}/{k + 4}/{f + 1}")
    obj = "\n".join(lines + vt + vn + ["usemtl arcube"] + faces) + "\n"
    mtl = (f"newmtl arcube\nKa 1.0 1.0 1.0\nKd 1.0 1.0 1.0\nKs 0.0 0.0 0.0\nd 1.0\nillum 1\n"
           f"map_Kd {png_name}\n")
    return obj, mtl


def cube_mesh(labeling, edge: float = EDGE_LENGTH) -> Path:
    """Path of the cube's OBJ (with its MTL and PNG beside it), generated once per labelling."""
    lab = validate_labeling(labeling)
    if not (np.isfinite(edge) and 0.01 <= edge <= 2.0):
        raise ValueError(f"ARcube edge = {edge} m: choose a finite edge in [0.01, 2] m")
    key = hashlib.sha1(f"{lab}|{edge:.6f}|{TAG_FRACTION}|{FACE_PIXELS}|v1".encode()).hexdigest()[:12]
    folder = cache_dir() / key
    obj_path = folder / "arcube.obj"
    if obj_path.exists():
        return obj_path
    ok, png = cv2.imencode(".png", cube_texture(lab)[:, :, ::-1])
    if not ok:
        raise RuntimeError("OpenCV could not encode the ARcube texture")
    obj, mtl = _obj_text(edge, "arcube.png", "arcube.mtl")
    atomic_write_bytes(folder / "arcube.png", png.tobytes())
    atomic_write_text(folder / "arcube.mtl", mtl)
    atomic_write_text(obj_path, obj)  # last: its presence means the triple is complete
    return obj_path
