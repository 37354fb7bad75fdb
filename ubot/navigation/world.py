"""Posture-annotated worlds (Sec. 6.1-6.2.2).

A world is one occupancy grid of 4 cm cells; each cell holds the free height above the
floor (``clearance``, metres: 0 for a wall, ``inf`` for open space) and whether the
ground is flat.  A cell affords

* ``balancing`` if the ground is flat and nothing is below the robot's height
  (``clearance >= 0.90`` m: uBot-6 is 0.88 m tall, Table 3.1),
* ``prone`` (low prone-scooting) if ``clearance >= 0.50`` m,

and from that every posture gets an obstacle map dilated by its footprint so that the
robot can be treated as a point (Sec. 6.2.2).  Upright the footprint is a disc of 0.45 m (the
robot turns in place): in the balancing posture every collision geometry of uBot-6 lies
within 0.38 m of the axle's midpoint (the forearms, 50 degrees off the heading), plus
0.07 m for tracking and dead-reckoning error when a plan is driven
(:mod:`ubot.diagrams.mobility`: 0.03-0.06 m cross-track, 0.07 m odometry drift over S1).
It was 0.35 m, an estimate, and the executed plans touched walls with it.

Prone the footprint is *oriented*, as in SBPL's and Nav2 Smac's lattice planners, whose
footprint polygons are checked on (x, y, theta): measured on the plant the same way (every
collision geometry's extent about the axle's midpoint, robot frame), the 4-point elbow stance
reaches 1.14 m ahead (1.16 m at H = 0.26 m), prone 1.19 m, the hand stance 0.84 m, all from
0.12 m behind and within 0.39 m to either side (:data:`PRONE_FOOTPRINT`, a stepped outline);
the Jacobian steering swings the arms into a turn, the inner hand to 0.58 m from the axle's
line on the lattice's 1.72 m arcs (:data:`STEERED_FOOTPRINT`).  Each is grown by
:data:`PRONE_MARGIN` = 0.07 m and turned to each of the lattice's 36 headings, and every
obstacle map is dilated by it (:meth:`World.oriented_obstacles`, :meth:`World.steered_obstacles`;
an FFT correlation per heading, about 0.5 s for the S1-S3 maps): a prone state is checked in the
map of its heading, a prone arc's swept cells in the steered maps.  A postural transition needs
the balancing disc, the prone map of its heading and the transitions' own envelope
(:data:`TRANSITION_FOOTPRINT`: the base rolls 0.9 m back going down and forward getting up,
measured in the contact simulation) free (:meth:`World.transition_obstacles`).  The former
prone footprint, a 0.55 m disc, did not cover the hands, and S3's executed plan put them in
the rubble.  :meth:`World.obstacles` ("prone") is the relaxation: the cells blocked at every
heading, which the 2-D heuristic searches (a lower bound, :mod:`.heuristic`).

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
from scipy.signal import fftconvolve

from .lattice import N_HEADINGS

__all__ = ["PostureSpec", "POSTURE_SPECS", "World", "WorldFileError", "save_world", "load_world", "disc",
           "PRONE_FOOTPRINT", "STEERED_FOOTPRINT", "PRONE_MARGIN", "TRANSITION_FOOTPRINT", "footprint_kernel",
           "LAYERS"]


@dataclass(frozen=True)
class PostureSpec:
    name: str
    min_clearance: float  # [m]
    needs_flat: bool
    footprint_radius: float  # [m] the disc (balancing); prone uses the oriented PRONE_FOOTPRINT, not this


POSTURE_SPECS = {
    "balancing": PostureSpec("balancing", 0.90, True, 0.45),
    "prone": PostureSpec("prone", 0.50, False, 0.55),
}
POSTURES = ("balancing", "prone")
#: the lattice's occupancy layers (:meth:`World.lattice_occupancy`)
LAYERS = ("balancing", "prone", "prone left arc", "prone right arc")

#: The prone footprint [m], robot frame about the axle's midpoint (x along the heading):
#: slabs (x0, x1, half-width) whose union covers every collision geometry of uBot-6 in the
#: four_point_elbow stance (H = 0.26 and 0.30 m), in prone and in four_point_hand, unsteered,
#: rounded outward to 1 cm (re-measured by ``tests/test_navigation.py``): the hands reach
#: 1.19 m ahead (prone; 1.16 m in the elbow stance at H = 0.26 m, 1.14 m at 0.30 m).
PRONE_FOOTPRINT = ((-0.12, 0.15, 0.18), (0.15, 0.30, 0.14), (0.30, 0.45, 0.27), (0.45, 0.75, 0.31),
                   (0.75, 1.10, 0.37), (1.10, 1.20, 0.39))
#: The footprint of a prone *left* arc [m]: slabs (x0, x1, y_min, y_max), the union of
#: :data:`PRONE_FOOTPRINT` and the elbow stance (H = 0.30 m) steered by the Jacobian steering for
#: the lattice's prone arcs (R = 1.72 m, phi = 16 degrees): the arms swing into the turn, the left
#: hand to 0.58 m left of the axle.  A right arc's is its mirror image.
STEERED_FOOTPRINT = ((-0.12, 0.15, -0.18, 0.18), (0.15, 0.30, -0.14, 0.14), (0.30, 0.45, -0.27, 0.27),
                     (0.45, 0.65, -0.31, 0.37), (0.65, 0.75, -0.31, 0.46), (0.75, 0.95, -0.37, 0.53),
                     (0.95, 1.10, -0.37, 0.58), (1.10, 1.20, -0.39, 0.39))
#: [m] tracking margin around the prone footprint (as the balancing disc's 0.07 m)
PRONE_MARGIN = 0.07
#: The transitions' footprint [m] about the transition cell (the balancing robot's axle), robot
#: frame: ((x0, x1, half-width),).  Measured in the contact simulation: Table 3.3's transitions
#: down (balancing -> four_point_hand -> prone -> four_point_elbow) roll the base 0.90 m back while
#: the hands stay put, the ones up roll it 0.89 m forward to where it went down; over both, every
#: collision geometry stayed within x -1.02..+0.56 m of the axle's start (down) or end (up), |y|
#: <= 0.39 m, rounded outward to 1 cm.  (The prone state on that cell is checked with the scooting
#: footprint as well, whose hands reach further: 1.19 m.)
TRANSITION_FOOTPRINT = ((-1.03, 0.57, 0.39),)


class WorldFileError(ValueError):
    """A world file is malformed; the message names the file and what is wrong."""


def disc(radius_cells: float) -> np.ndarray:
    r = int(math.ceil(radius_cells))
    y, x = np.mgrid[-r:r + 1, -r:r + 1]
    return x * x + y * y <= radius_cells * radius_cells


def footprint_kernel(heading: float, resolution: float, slabs=None, margin: float | None = None) -> np.ndarray:
    """(2r + 1, 2r + 1) bool, row = dy + r, column = dx + r: the cell offsets from the robot's
    cell whose centres lie within ``margin`` of the footprint ``slabs`` turned to ``heading``
    [rad]; by default
    :data:`PRONE_FOOTPRINT` and :data:`PRONE_MARGIN`.  A slab is (x0, x1, half-width) or
    (x0, x1, y_min, y_max), robot frame."""
    slabs = PRONE_FOOTPRINT if slabs is None else slabs
    slabs = [(sl[0], sl[1], -sl[2], sl[2]) if len(sl) == 3 else tuple(sl) for sl in slabs]
    margin = PRONE_MARGIN if margin is None else margin
    reach = max(math.hypot(max(abs(x0), abs(x1)), max(abs(y0), abs(y1))) for x0, x1, y0, y1 in slabs) + margin
    r = int(math.ceil(reach / resolution))
    dy, dx = np.mgrid[-r:r + 1, -r:r + 1] * resolution
    u = dx * math.cos(heading) + dy * math.sin(heading)  # robot frame
    v = -dx * math.sin(heading) + dy * math.cos(heading)
    out = np.zeros(dx.shape, dtype=bool)
    for x0, x1, y0, y1 in slabs:
        du = np.maximum(np.maximum(x0 - u, u - x1), 0.0)
        dv = np.maximum(np.maximum(y0 - v, v - y1), 0.0)
        out |= du * du + dv * dv <= margin * margin + 1e-12
    return out


def _grow(blocked: np.ndarray, kernel: np.ndarray) -> np.ndarray:
    """Cells p with ``blocked[p + f]`` for some offset f of ``kernel`` (a correlation, by FFT)."""
    if not blocked.any():
        return np.zeros(blocked.shape, dtype=bool)
    return fftconvolve(blocked.astype(float), kernel[::-1, ::-1].astype(float), mode="same") > 0.5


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
        if not (math.isfinite(self.resolution) and self.resolution > 0):
            raise ValueError(f"world '{self.name}': resolution {self.resolution} must be finite and > 0")
        if len(self.origin) != 2 or not all(math.isfinite(v) for v in self.origin):
            raise ValueError(f"world '{self.name}': origin {self.origin} must be two finite numbers")
        if self.clearance.size == 0:
            raise ValueError(f"world '{self.name}': the grid is empty")

    @property
    def shape(self) -> tuple[int, int]:
        return self.clearance.shape

    def affords(self, posture: str) -> np.ndarray:
        spec = POSTURE_SPECS[posture]
        ok = self.clearance >= spec.min_clearance
        return ok & self.flat if spec.needs_flat else ok

    def obstacles(self, posture: str) -> np.ndarray:
        """The posture's obstacle map, dilated by its footprint (the robot is a point).
        Balancing: the disc.  Prone: the cells blocked at *every* heading (a cell free here may
        be free only at some headings: the 2-D relaxation of :meth:`oriented_obstacles`)."""
        if posture not in self._maps:
            if posture == "prone":
                self._maps[posture] = self.oriented_obstacles("prone").all(axis=0)
                return self._maps[posture]
            spec = POSTURE_SPECS[posture]
            blocked = ~self.affords(posture)
            grown = binary_dilation(blocked, structure=disc(spec.footprint_radius / self.resolution))
            grown[0, :] = grown[-1, :] = grown[:, 0] = grown[:, -1] = True  # the map's edge is a wall
            self._maps[posture] = grown
        return self._maps[posture]

    def _oriented(self, key: str, blocked: np.ndarray, slabs=None) -> np.ndarray:
        if key not in self._maps:
            layers = np.empty((N_HEADINGS,) + self.shape, dtype=bool)
            for h in range(N_HEADINGS):
                layers[h] = _grow(blocked, footprint_kernel(2 * math.pi * h / N_HEADINGS, self.resolution,
                                                            slabs=slabs))
            layers[:, 0, :] = layers[:, -1, :] = layers[:, :, 0] = layers[:, :, -1] = True  # the map's edge
            self._maps[key] = layers
        return self._maps[key]

    def oriented_obstacles(self, posture: str) -> np.ndarray:
        """(36, ny, nx) bool: the posture's obstacle map per lattice heading h (the robot at
        heading 2 pi h / 36).  Prone: dilated by :data:`PRONE_FOOTPRINT` turned to h plus
        :data:`PRONE_MARGIN`; balancing: the disc map at every heading."""
        if posture == "balancing":
            return np.broadcast_to(self.obstacles("balancing"), (N_HEADINGS,) + self.shape)
        return self._oriented("prone@h", ~self.affords("prone"))

    def steered_obstacles(self, side: int) -> np.ndarray:
        """(36, ny, nx) bool: the prone map per heading for an arc to the left (``side`` = 1,
        :data:`STEERED_FOOTPRINT`) or to the right (-1, its mirror image)."""
        slabs = STEERED_FOOTPRINT if side > 0 else tuple((x0, x1, -y1, -y0) for x0, x1, y0, y1 in STEERED_FOOTPRINT)
        return self._oriented(f"prone_arc{side:+d}@h", ~self.affords("prone"), slabs)

    def transition_obstacles(self) -> np.ndarray:
        """(36, ny, nx) bool: where a postural transition (either way) at heading h does not fit:
        the balancing map, the prone map of heading h, or :data:`TRANSITION_FOOTPRINT` (plus
        :data:`PRONE_MARGIN`) turned to h meets what blocks prone."""
        if "transition@h" not in self._maps:
            swept = self._oriented("transition_prone@h", ~self.affords("prone"), TRANSITION_FOOTPRINT)
            self._maps["transition@h"] = swept | self.oriented_obstacles("prone") | self.obstacles("balancing")[None]
        return self._maps["transition@h"]

    def lattice_occupancy(self) -> tuple[np.ndarray, np.ndarray]:
        """What the lattice searches index: ``occ`` (4, 36, ny, nx) uint8 [layer, heading, y, x],
        the layers :data:`LAYERS` (a primitive's swept cells are checked in its layer,
        :func:`~ubot.navigation.packed.primitive_layers`; layers 0 and 1 are also the postures'
        maps for their states), and ``tocc`` (36, ny, nx) uint8 [heading, y, x], 1 where blocked."""
        if "lattice" not in self._maps:
            occ = np.stack([np.ascontiguousarray(self.oriented_obstacles("balancing")),
                            self.oriented_obstacles("prone"), self.steered_obstacles(1),
                            self.steered_obstacles(-1)]).astype(np.uint8)
            self._maps["lattice"] = (occ, self.transition_obstacles().astype(np.uint8))
        return self._maps["lattice"]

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


#: Largest image a world file may have (cells), checked before the pixels are read.
MAX_CELLS = 50_000_000


def _read_pgm(path: Path, where: str) -> np.ndarray:
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise WorldFileError(f"{where}: field 'image': cannot read {path} ({exc.strerror or exc})") from None
    parts, pos = [], 0
    while len(parts) < 4:
        while pos < len(data) and data[pos:pos + 1].isspace():
            pos += 1
        if data[pos:pos + 1] == b"#":
            nl = data.find(b"\n", pos)
            if nl < 0:
                raise WorldFileError(f"{path}: truncated PGM header (a comment runs to the end of the file)")
            pos = nl + 1
            continue
        end = pos
        while end < len(data) and not data[end:end + 1].isspace():
            end += 1
        if end == pos:
            raise WorldFileError(f"{path}: truncated PGM header (found {len(parts)} of 4 fields)")
        parts.append(data[pos:end].decode("ascii", "replace"))
        pos = end
    if parts[0] != "P5":
        raise WorldFileError(f"{path}: not a binary PGM (magic {parts[0]!r}, expected 'P5')")
    names = ("width", "height", "maxval")
    for name, text in zip(names, parts[1:]):
        if not text.isdigit() or not text.isascii() or len(text) > 9:
            raise WorldFileError(f"{path}: PGM header field '{name}' = {text!r} must be a positive integer")
    nx, ny, maxval = (int(t) for t in parts[1:])
    if nx < 1 or ny < 1:
        raise WorldFileError(f"{path}: PGM header says {nx} x {ny} pixels; a world needs at least 1 x 1")
    if nx * ny > MAX_CELLS:
        raise WorldFileError(f"{path}: PGM header says {nx} x {ny} = {nx * ny:,} pixels; the limit is {MAX_CELLS:,}")
    if maxval != 255:
        raise WorldFileError(f"{path}: PGM maxval {maxval}; only 8-bit (255) images are supported")
    if pos >= len(data) or not data[pos:pos + 1].isspace():
        raise WorldFileError(f"{path}: PGM header must end with one whitespace byte before the pixels")
    pixels = data[pos + 1:]
    if len(pixels) != nx * ny:
        raise WorldFileError(f"{path}: PGM has {len(pixels)} pixel bytes, header says {nx} x {ny} = {nx * ny}")
    return np.flipud(np.frombuffer(pixels, dtype=np.uint8).reshape(ny, nx))


def _real(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def load_world(path: str | os.PathLike) -> World:
    """Read a world from its JSON legend (and the PGM image it names); every error names
    the file and the field."""
    path = Path(path)
    try:
        legend = json.loads(path.read_text())
    except OSError as exc:
        raise WorldFileError(f"{path}: cannot read ({exc.strerror or exc})") from None
    except UnicodeDecodeError as exc:
        raise WorldFileError(f"{path}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    except json.JSONDecodeError as exc:
        raise WorldFileError(f"{path}: not valid JSON ({exc})") from None
    except RecursionError:
        raise WorldFileError(f"{path}: not valid JSON (nested too deeply)") from None
    if not isinstance(legend, dict):
        raise WorldFileError(f"{path}: expected a JSON object, got {type(legend).__name__}")
    for fld in ("image", "resolution", "levels"):
        if fld not in legend:
            raise WorldFileError(f"{path}: missing field '{fld}'")
    res = legend["resolution"]
    if not _real(res) or not res > 0:
        raise WorldFileError(f"{path}: field 'resolution' = {res!r} must be a finite number > 0")
    origin = legend.get("origin", [0.0, 0.0])
    if not (isinstance(origin, list) and len(origin) == 2 and all(_real(v) for v in origin)):
        raise WorldFileError(f"{path}: field 'origin' = {origin!r} must be [x, y], two finite numbers")
    name = legend.get("name", path.stem)
    if not isinstance(name, str):
        raise WorldFileError(f"{path}: field 'name' = {name!r} must be a string")
    image_name = legend["image"]
    if not isinstance(image_name, str) or not image_name:
        raise WorldFileError(f"{path}: field 'image' = {image_name!r} must be a file name")
    levels = legend["levels"]
    if not isinstance(levels, dict):
        raise WorldFileError(f"{path}: field 'levels' must be an object mapping grey values to "
                             f"{{'clearance': ..., 'flat': ...}}, got {type(levels).__name__}")
    parsed = {}
    for key, level in levels.items():
        if not (key.isdigit() and key.isascii() and len(key) <= 3 and int(key) <= 255):
            raise WorldFileError(f"{path}: level key {key!r} is not a grey value 0-255")
        g = int(key)
        if g in parsed:
            raise WorldFileError(f"{path}: level {key}: grey value {g} given twice")
        if not isinstance(level, dict):
            raise WorldFileError(f"{path}: level {key}: must be an object, got {level!r}")
        if "clearance" not in level:
            raise WorldFileError(f"{path}: level {key}: missing field 'clearance'")
        c = level["clearance"]
        if not (c is None or (_real(c) and c >= 0)):
            raise WorldFileError(f"{path}: level {key}: field 'clearance' = {c!r} must be a finite number >= 0 "
                                 "or null (unlimited)")
        f = level.get("flat", True)
        if not isinstance(f, bool):
            raise WorldFileError(f"{path}: level {key}: field 'flat' = {f!r} must be true or false")
        parsed[g] = (math.inf if c is None else float(c), f)
    image = _read_pgm(path.parent / image_name, str(path))
    clearance = np.zeros(image.shape)
    flat = np.ones(image.shape, dtype=bool)
    seen = set(np.unique(image).tolist())
    for g, (c, f) in parsed.items():
        clearance[image == g] = c
        flat[image == g] = f
        seen.discard(g)
    if seen:
        g = min(seen)
        iy, ix = np.argwhere(image == g)[0]
        raise WorldFileError(f"{path}: grey level {g} (first at cell x={ix}, y={iy}) is not in the legend")
    return World(clearance, flat, float(res), (float(origin[0]), float(origin[1])), name)
