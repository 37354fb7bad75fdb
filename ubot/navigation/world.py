"""Posture-annotated worlds (Sec. 6.1-6.2.2).

A world is one occupancy grid of 4 cm cells; each cell holds the free height above the
floor (``clearance``, metres: 0 for a wall, ``inf`` for open space) and whether the
ground is flat.  A cell affords

* ``balancing`` if the ground is flat and nothing is below the robot's height
  (``clearance >= 0.90`` m: uBot-6 is 0.88 m tall, Table 3.1),
* ``prone`` (low prone-scooting) if ``clearance >= 0.50`` m,

and from that every posture gets an obstacle map dilated by its footprint so that the
robot can be treated as a point (Sec. 6.2.2): a disc of 0.35 m upright (half the body
width plus margin) and of 0.55 m prone (the prone footprint, arms reaching forward, is
longer).

File format (:func:`save_world` / :func:`load_world`): ``NAME.pgm``, a binary 8-bit PGM
image, one pixel per cell (row 0 at the top, i.e. the largest y), and ``NAME.json``::

    {"image": "NAME.pgm", "resolution": 0.04, "origin": [0.0, 0.0],
     "levels": {"0": {"clearance": 0.0}, "128": {"clearance": 0.6},
                "200": {"clearance": null, "flat": false}, "255": {"clearance": null}}}

where ``null`` clearance means unlimited and ``flat`` defaults to true.  Every grey
level in the image must be in the legend.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.ndimage import binary_dilation

__all__ = ["PostureSpec", "POSTURE_SPECS", "World", "WorldFileError", "save_world", "load_world", "disc"]


@dataclass(frozen=True)
class PostureSpec:
    name: str
    min_clearance: float  # [m]
    needs_flat: bool
    footprint_radius: float  # [m]


POSTURE_SPECS = {
    "balancing": PostureSpec("balancing", 0.90, True, 0.35),
    "prone": PostureSpec("prone", 0.50, False, 0.55),
}
POSTURES = ("balancing", "prone")


class WorldFileError(ValueError):
    """A world file is malformed; the message names the file and what is wrong."""


def disc(radius_cells: float) -> np.ndarray:
    r = int(math.ceil(radius_cells))
    y, x = np.mgrid[-r:r + 1, -r:r + 1]
    return x * x + y * y <= radius_cells * radius_cells


@dataclass
class World:
    clearance: np.ndarray  # (ny, nx) metres, row 0 at y = origin_y
    flat: np.ndarray  # (ny, nx) bool
    resolution: float = 0.04
    origin: tuple[float, float] = (0.0, 0.0)
    name: str = "world"
    _maps: dict = field(default_factory=dict, repr=False)

    def __post_init__(self):
        self.clearance = np.asarray(self.clearance, dtype=float)
        self.flat = np.asarray(self.flat, dtype=bool)
        if self.clearance.shape != self.flat.shape or self.clearance.ndim != 2:
            raise ValueError(f"world '{self.name}': clearance {self.clearance.shape} and flat {self.flat.shape} "
                             "must be 2D grids of one shape")
        if np.isnan(self.clearance).any() or (self.clearance < 0).any():
            raise ValueError(f"world '{self.name}': clearance must be >= 0 (inf for open space), no NaN")
        if not self.resolution > 0:
            raise ValueError(f"world '{self.name}': resolution {self.resolution} must be > 0")

    @property
    def shape(self) -> tuple[int, int]:
        return self.clearance.shape

    def affords(self, posture: str) -> np.ndarray:
        spec = POSTURE_SPECS[posture]
        ok = self.clearance >= spec.min_clearance
        return ok & self.flat if spec.needs_flat else ok

    def obstacles(self, posture: str) -> np.ndarray:
        """The posture's obstacle map, dilated by its footprint (the robot is a point)."""
        if posture not in self._maps:
            spec = POSTURE_SPECS[posture]
            blocked = ~self.affords(posture)
            grown = binary_dilation(blocked, structure=disc(spec.footprint_radius / self.resolution))
            grown[0, :] = grown[-1, :] = grown[:, 0] = grown[:, -1] = True  # the map's edge is a wall
            self._maps[posture] = grown
        return self._maps[posture]

    def cell(self, x: float, y: float) -> tuple[int, int]:
        """(ix, iy) of a point in metres."""
        return (int(round((x - self.origin[0]) / self.resolution)), int(round((y - self.origin[1]) / self.resolution)))

    def point(self, ix: int, iy: int) -> tuple[float, float]:
        return (self.origin[0] + ix * self.resolution, self.origin[1] + iy * self.resolution)


def save_world(world: World, path: str | os.PathLike, levels: dict | None = None) -> Path:
    """Write ``NAME.pgm`` and ``NAME.json`` (``path`` is the JSON file)."""
    from ..fileio import atomic_write_text

    path = Path(path)
    combos = sorted({(float(c), bool(f)) for c, f in zip(world.clearance.ravel(), world.flat.ravel())})
    if len(combos) > 256:
        raise ValueError(f"world '{world.name}' has {len(combos)} (clearance, flat) kinds; a PGM holds 256")
    grey = {combo: int(round(255 * k / max(1, len(combos) - 1))) for k, combo in enumerate(combos)}
    image = np.zeros(world.shape, dtype=np.uint8)
    for combo, g in grey.items():
        image[(world.clearance == combo[0]) & (world.flat == combo[1])] = g
    legend = {"image": path.with_suffix(".pgm").name, "resolution": world.resolution, "origin": list(world.origin),
              "name": world.name,
              "levels": {str(g): {"clearance": None if math.isinf(c) else c, "flat": f} for (c, f), g in grey.items()}}
    ny, nx = world.shape
    pgm = path.with_suffix(".pgm")
    tmp = pgm.with_name(f".{pgm.name}.tmp")
    tmp.write_bytes(f"P5\n{nx} {ny}\n255\n".encode() + np.flipud(image).tobytes())
    os.replace(tmp, pgm)
    return atomic_write_text(path, json.dumps(legend, indent=1))


def _read_pgm(path: Path) -> np.ndarray:
    data = path.read_bytes()
    parts, pos = [], 0
    while len(parts) < 4:
        while pos < len(data) and data[pos:pos + 1].isspace():
            pos += 1
        if data[pos:pos + 1] == b"#":
            pos = data.index(b"\n", pos) + 1
            continue
        end = pos
        while end < len(data) and not data[end:end + 1].isspace():
            end += 1
        if end == pos:
            raise WorldFileError(f"{path}: truncated PGM header")
        parts.append(data[pos:end].decode("ascii", "replace"))
        pos = end
    if parts[0] != "P5":
        raise WorldFileError(f"{path}: not a binary PGM (magic {parts[0]!r}, expected 'P5')")
    try:
        nx, ny, maxval = int(parts[1]), int(parts[2]), int(parts[3])
    except ValueError:
        raise WorldFileError(f"{path}: PGM header fields must be integers, got {parts[1:]}") from None
    if maxval != 255:
        raise WorldFileError(f"{path}: PGM maxval {maxval}; only 8-bit (255) images are supported")
    pixels = data[pos + 1:]
    if len(pixels) != nx * ny:
        raise WorldFileError(f"{path}: PGM has {len(pixels)} pixel bytes, header says {nx} x {ny} = {nx * ny}")
    return np.flipud(np.frombuffer(pixels, dtype=np.uint8).reshape(ny, nx))


def load_world(path: str | os.PathLike) -> World:
    """Read a world from its JSON legend (and the PGM image it names)."""
    path = Path(path)
    try:
        legend = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise WorldFileError(f"{path}: not valid JSON ({exc})") from None
    for fld in ("image", "resolution", "levels"):
        if fld not in legend:
            raise WorldFileError(f"{path}: missing field '{fld}'")
    res = legend["resolution"]
    if not isinstance(res, (int, float)) or not res > 0:
        raise WorldFileError(f"{path}: field 'resolution' = {res!r} must be a number > 0")
    image = _read_pgm(path.parent / legend["image"])
    clearance = np.zeros(image.shape)
    flat = np.ones(image.shape, dtype=bool)
    seen = set(np.unique(image).tolist())
    for key, level in legend["levels"].items():
        try:
            g = int(key)
        except ValueError:
            raise WorldFileError(f"{path}: level key {key!r} is not a grey value 0-255") from None
        if "clearance" not in level:
            raise WorldFileError(f"{path}: level {key}: missing field 'clearance'")
        c = level["clearance"]
        c = math.inf if c is None else c
        if not isinstance(c, (int, float)) or math.isnan(c) or c < 0:
            raise WorldFileError(f"{path}: level {key}: field 'clearance' = {level['clearance']!r} must be >= 0 or null")
        clearance[image == g] = c
        flat[image == g] = bool(level.get("flat", True))
        seen.discard(g)
    if seen:
        g = min(seen)
        iy, ix = np.argwhere(image == g)[0]
        raise WorldFileError(f"{path}: grey level {g} (first at cell x={ix}, y={iy}) is not in the legend")
    return World(clearance, flat, float(res), tuple(legend.get("origin", (0.0, 0.0))), legend.get("name", path.stem))
