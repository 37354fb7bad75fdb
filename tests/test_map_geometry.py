"""The planner's map as collision geometry (issue 15)."""

import math

import numpy as np

from ubot.diagrams.map_geometry import _rectangles, map_boxes
from ubot.navigation.scenarios import scenario
from ubot.navigation.world import World


def test_rectangles_cover_a_mask_exactly_once():
    mask = np.random.default_rng(3).random((25, 37)) < 0.45
    cover = np.zeros(mask.shape, int)
    for iy0, iy1, ix0, ix1 in _rectangles(mask):
        cover[iy0:iy1 + 1, ix0:ix1 + 1] += 1
    assert (cover == mask).all()


def test_boxes_sit_on_the_map_cells_walls_tall_overhangs_at_their_clearance():
    c = np.full((20, 30), np.inf)
    c[:, :3] = 0.0  # a wall along x = 0 .. 0.08 m
    c[8:12, 10:20] = 0.6  # a table top at 0.6 m
    w = World(c, np.ones(c.shape, bool), 0.04, (0.0, 0.0), "t")
    boxes = map_boxes(w, wall_height=0.5)
    walls = [b for b in boxes if b.name.startswith("wall")]
    tops = [b for b in boxes if b.name.startswith("overhang")]
    assert len(walls) == 1 and len(tops) == 1
    wall, top = walls[0], tops[0]
    assert math.isclose(wall.center[0] + wall.size[0] / 2, 2.5 * 0.04)  # the wall's face at the last wall cell's edge
    assert math.isclose(wall.size[2], 0.5) and math.isclose(wall.center[2], 0.25)
    assert math.isclose(top.center[2] - top.size[2] / 2, 0.6)  # underside at the clearance
    assert math.isclose(top.size[0], 10 * 0.04) and math.isclose(top.size[1], 4 * 0.04)


def test_only_walls_near_open_floor_are_built():
    boxes = map_boxes(scenario("S1"), band=0.2)
    assert 0 < len(boxes) < 400
    w = scenario("S1")
    for b in boxes:  # every box lies within band + its half-size of a free cell
        ix, iy = w.cell(b.center[0], b.center[1])
        r = int(math.ceil((max(b.size[:2]) / 2 + 0.2) / w.resolution)) + 1
        win = w.clearance[max(iy - r, 0):iy + r + 1, max(ix - r, 0):ix + r + 1]
        assert np.isinf(win).any(), b


def test_an_overhang_is_built_whole_and_the_walls_beside_it_too():
    """Fig. 6.1's table: one slab over the room's whole width, the side walls under it built."""
    from ubot.navigation.scenarios import table_world

    w = table_world()
    boxes = map_boxes(w)
    tops = [b for b in boxes if b.name.startswith("overhang")]
    assert len(tops) == 1
    top = tops[0]
    assert math.isclose(top.size[1], 2.56, abs_tol=0.041) and math.isclose(top.size[0], 0.8, abs_tol=0.041)
    walls = [b for b in boxes if b.name.startswith("wall")]
    x = top.center[0]
    beside = [b for b in walls if abs(b.center[0] - x) <= b.size[0] / 2 and b.center[1] > 2.5]
    assert beside, "the wall along the table's far side exists where the table stands"
