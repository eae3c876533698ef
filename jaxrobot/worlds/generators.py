"""World generators: `t_maze` (SLAYO-RL), `office` (RL-IAC), `apartment` (informed search), `rooms`,
`mjcf` (a MuJoCo scene file, docs/mjcf.md).

Each is a frozen dataclass (its fields are the options) registered by name; see `bank.py` for how a
generator becomes a bank of worlds drawn inside `jit`. Layouts are documented in docs/worlds.md.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from .bank import Generator, free_starts, register_generator
from .grid import add_objects, from_grid
from .mjcf import OTHERS_MODES, from_mjcf
from .types import DEFAULT_WALL_COLOR, DEFAULT_WALL_HEIGHT

TARGET_COLOR = (220, 30, 30)


def _cells(v: float, res: float) -> int:
    return int(round(v / res))


@register_generator
@dataclasses.dataclass(frozen=True)
class TMaze(Generator):
    """The T-shaped world of SLAYO-RL.

    A stem corridor `corridor` metres wide and `stem` metres long running north (+y) from the start,
    opening into a crossbar corridor of the same width whose two arms reach `arm` metres to each side
    of the stem; walls `wall` metres thick. The robot starts at the foot of the stem facing north.
    One red target cylinder stands at one of `len(TARGETS)` candidate places in the arms, all out of
    direct view from the start (the stem's walls hide the arms); world k of a bank uses candidate
    k mod len(TARGETS).
    """

    resolution: float = 0.05
    corridor: float = 1.0
    stem: float = 4.0
    arm: float = 2.5
    wall: float = 0.1
    target_radius: float = 0.12
    target_height: float = 0.5
    max_boxes: int = 8
    max_objects: int = 1
    heading_jitter: float = 0.2
    position_jitter: float = 0.1

    name = "t_maze"
    # candidate target places as (arm side -1/+1, distance from the stem's centre line, metres)
    TARGETS = ((-1, 2.6), (1, 2.6), (-1, 1.7), (1, 1.7))

    def layout(self):
        """(occupancy, stem centre x, crossbar centre y) of the T in cells / metres."""
        r = self.resolution
        wc, c, s, a = _cells(self.wall, r), _cells(self.corridor, r), _cells(self.stem, r), _cells(self.arm, r)
        width = 2 * wc + 2 * a + c
        height = 2 * wc + s + c
        occ = np.ones((height, width), bool)
        x0 = wc + a  # stem's west edge, cells
        occ[wc:wc + s + c, x0:x0 + c] = False  # stem (and the crossing)
        occ[wc + s:wc + s + c, wc:wc + 2 * a + c] = False  # crossbar
        return occ, (x0 + c / 2) * r, (wc + s + c / 2) * r

    def build(self, rng, seed):
        occ, xc, yb = self.layout()
        world = from_grid(occ, self.resolution)
        side, dist = self.TARGETS[seed % len(self.TARGETS)]
        world = add_objects(world, [[xc + side * dist, yb]], [self.target_radius], [self.target_height],
                            [TARGET_COLOR], is_target=[True])
        start = np.array([[xc, _cells(self.wall, self.resolution) * self.resolution + 0.5, np.pi / 2]])
        return world, start


# ----------------------------------------------------------------------------------------------------
# Shared host-side helpers (numpy / opencv) for the generators below.

WALL_HEIGHT = DEFAULT_WALL_HEIGHT  # metres
WALL_COLOR = DEFAULT_WALL_COLOR
REACH = 1.0  # metres: a target is reachable when a start-reachable robot centre lies within this of it
# object colours other than the target red, RGB 0-255
OBJECT_PALETTE = ((30, 110, 230), (40, 170, 60), (240, 200, 30), (240, 130, 20), (150, 60, 190),
                  (20, 190, 200), (245, 245, 245), (35, 35, 35), (230, 90, 170), (120, 80, 40))


class _Plan:
    """Drawing board for a floor plan: occupancy (H, W) bool, heights (H, W) metres, colors (H, W, 3)
    uint8 and a furniture mask (H, W) bool. Rectangles are (x0, y0, x1, y1) metres, snapped to cells."""

    def __init__(self, width: float, height: float, res: float):
        self.res = res
        h, w = _cells(height, res), _cells(width, res)
        self.occ = np.zeros((h, w), bool)
        self.hts = np.zeros((h, w), np.float32)
        self.cols = np.zeros((h, w, 3), np.uint8)
        self.furn = np.zeros((h, w), bool)

    def sl(self, rect):
        """(row slice, column slice) of the cells of a metre rectangle."""
        x0, y0, x1, y1 = rect
        r = self.res
        return slice(_cells(y0, r), _cells(y1, r)), slice(_cells(x0, r), _cells(x1, r))

    def solid(self, rect, height=WALL_HEIGHT, color=WALL_COLOR, furniture=False):
        """Fill a rectangle with a block of `height` metres and RGB `color`."""
        s = self.sl(rect)
        self.occ[s] = True
        self.hts[s] = height
        self.cols[s] = color
        self.furn[s] = furniture

    def clear(self, rect):
        """Make a rectangle free floor (a door)."""
        s = self.sl(rect)
        self.occ[s] = False
        self.hts[s] = 0.0
        self.cols[s] = 0
        self.furn[s] = False

    def border(self, wall: float):
        """Outer walls `wall` metres thick along the four edges of the grid."""
        h, w = self.occ.shape
        width, height = w * self.res, h * self.res
        for rect in ((0, 0, width, wall), (0, height - wall, width, height), (0, 0, wall, height),
                     (width - wall, 0, width, height)):
            self.solid(rect)

    def world(self, max_boxes: int):
        """The World of this plan (no objects yet)."""
        return from_grid(self.occ, self.res, heights=self.hts, colors=self.cols, max_boxes=max_boxes)


def _clear_mask(occ: np.ndarray, res: float, clearance_m: float, obj_xy=(), obj_r=()) -> np.ndarray:
    """(H, W) bool: cell centres where a disc of radius `clearance_m` metres touches no solid cell,
    grid edge or object disc (same criterion as `free_starts`)."""
    import cv2

    h, w = occ.shape
    free = np.pad((~occ).astype(np.uint8), 1)
    dist = cv2.distanceTransform(free, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)[1:-1, 1:-1] * res
    ok = dist - 0.5 * res >= clearance_m + 0.5 * res
    if len(obj_xy):
        jj, ii = np.meshgrid(np.arange(w), np.arange(h))
        x, y = (jj + 0.5) * res, (ii + 0.5) * res
        for (cx, cy), r in zip(obj_xy, obj_r):
            ok &= np.hypot(x - cx, y - cy) >= r + clearance_m
    return ok


def _wall_dist(occ: np.ndarray, res: float) -> np.ndarray:
    """(H, W) metres from each free cell centre to the nearest solid cell edge or grid edge (0 in solids)."""
    import cv2

    free = np.pad((~occ).astype(np.uint8), 1)
    d = cv2.distanceTransform(free, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)[1:-1, 1:-1] * res
    return np.where(occ, 0.0, np.maximum(d - 0.5 * res, 0.0))


def _num_components(mask: np.ndarray) -> int:
    """Number of 4-connected components of a bool mask."""
    import cv2

    n, _ = cv2.connectedComponents(mask.astype(np.uint8), connectivity=4)
    return n - 1


def _reachable_near(occ, res, clearance_m, obj_xy, obj_r, xy, reach=REACH) -> bool:
    """True when the biggest component of the robot's free space (clearance `clearance_m`) has a cell
    centre within `reach` metres of point `xy` (metres)."""
    import cv2

    ok = _clear_mask(occ, res, clearance_m, obj_xy, obj_r)
    n, lab = cv2.connectedComponents(ok.astype(np.uint8), connectivity=4)
    if n < 2:
        return False
    big = 1 + int(np.argmax(np.bincount(lab.ravel())[1:]))
    ii, jj = np.nonzero(lab == big)
    return bool(np.min(np.hypot((jj + 0.5) * res - xy[0], (ii + 0.5) * res - xy[1])) <= reach)


def _sample_in_rect(rng, rect, margin: float):
    """A uniform point (x, y) metres inside rect shrunk by `margin`, or None if it is too small."""
    x0, y0, x1, y1 = rect
    if x1 - x0 <= 2 * margin or y1 - y0 <= 2 * margin:
        return None
    return (float(rng.uniform(x0 + margin, x1 - margin)), float(rng.uniform(y0 + margin, y1 - margin)))


class _Objects:
    """Objects being placed: lists of xy (metres), radius, height, base (metres), colour, target flag."""

    def __init__(self):
        self.xy, self.r, self.h, self.base, self.color, self.target = [], [], [], [], [], []

    def __len__(self):
        return len(self.xy)

    def far_from_others(self, xy, r, gap=0.05) -> bool:
        """True when a disc (xy, r) keeps `gap` metres from every object already placed."""
        return all(np.hypot(xy[0] - q[0], xy[1] - q[1]) >= r + rq + gap for q, rq in zip(self.xy, self.r))

    def add(self, xy, r, h, base, color, target=False):
        """Append one object: xy (2,) metres, radius / height / base metres, RGB colour, target flag."""
        self.xy.append(tuple(xy))
        self.r.append(r)
        self.h.append(h)
        self.base.append(base)
        self.color.append(tuple(color))
        self.target.append(bool(target))

    def floor_xy_r(self):
        """Centres and radii of the objects standing on the floor (those that can block the robot)."""
        pick = [k for k in range(len(self)) if self.base[k] == 0.0]
        return [self.xy[k] for k in pick], [self.r[k] for k in pick]

    def apply(self, world):
        """The world with these objects added (in order)."""
        if not len(self):
            return world
        return add_objects(world, self.xy, self.r, self.h, self.color, base=self.base, is_target=self.target)


def _try_surface(rng, objs: _Objects, rect, r: float, tries: int = 20):
    """A point on top of furniture `rect` (metres) where a disc of radius r fits whole and keeps clear
    of the other objects; None if none was found."""
    for _ in range(tries):
        p = _sample_in_rect(rng, rect, r + 0.02)
        if p is None:
            return None
        if objs.far_from_others(p, r):
            return p
    return None


def _try_floor(rng, plan: _Plan, objs: _Objects, rect, r: float, clearance_m: float, keepout=None,
               tries: int = 30):
    """A floor point in `rect` (metres) for a disc of radius r that touches no solid cell, keeps clear of
    the other objects and does not split the robot's free space (clearance `clearance_m`); or None."""
    dwall = _wall_dist(plan.occ, plan.res)
    fxy, fr = objs.floor_xy_r()
    base_n = _num_components(_clear_mask(plan.occ, plan.res, clearance_m, fxy, fr))
    for _ in range(tries):
        p = _sample_in_rect(rng, rect, r + 0.05)
        if p is None:
            return None
        i, j = int(p[1] / plan.res), int(p[0] / plan.res)
        if plan.occ[i, j] or dwall[i, j] < r + 0.05 or not objs.far_from_others(p, r, 0.1):
            continue
        if keepout is not None and keepout[i, j]:
            continue
        n = _num_components(_clear_mask(plan.occ, plan.res, clearance_m, fxy + [p], fr + [r]))
        if n <= base_n:
            return p
    return None


def _other_colors(rng, k: int):
    """k colours drawn from OBJECT_PALETTE (without repetition while possible)."""
    idx = rng.permutation(len(OBJECT_PALETTE))
    return [OBJECT_PALETTE[idx[n % len(idx)]] for n in range(k)]


# ----------------------------------------------------------------------------------------------------


def _finish(objs, plan, num_candidates, num_targets, max_boxes, clearance_m, rng):
    """Mark `num_targets` of the first `num_candidates` objects as red targets, colour the rest with
    other colours, build the world and draw its start poses."""
    tgt = set(rng.choice(num_candidates, num_targets, replace=False).tolist()) if num_targets else set()
    cols = iter(_other_colors(rng, len(objs)))
    for k in range(len(objs)):
        objs.color[k] = TARGET_COLOR if k in tgt else next(cols)
        objs.target[k] = k in tgt
    world = objs.apply(plan.world(max_boxes))
    return world, free_starts(world, clearance_m, 32, rng)


@register_generator
@dataclasses.dataclass(frozen=True)
class Office(Generator):
    """An office floor after the RL-IAC robot dataset (a lab building): 16 m x 10 m, resolution 0.05 m.

    A 1.6 m wide corridor runs east-west across the building (y in [4.2, 5.8]). South of it, through
    0.9-1.0 m doors: the lab (6.9 m x 4.0 m, two doors), office1 (4.3 m x 4.0 m) and office2
    (4.4 m x 4.0 m). North of it, through two 2 m openings: the hall (11.8 m x 4.0 m, two pillars);
    the north-west 4 m x 4 m block is a solid service core (stairs/lifts). Walls are 0.1 m thick and
    2.5 m tall. The layout and the furniture are fixed (`FURNITURE`: desks, tables, benches, counters
    0.72-1.2 m; shelves and lockers 1.6-1.8 m; each a coloured solid block). The seed places
    `num_objects` (inclusive range) small cylinders of various colours: about half on desk / table
    tops (base = the block's height), the rest on the floor where they block no passage. The first
    `num_targets` of them (random ones) are red and marked `is_target`. Region rectangles: `REGIONS`
    / `regions()`.

    With `bare_corridor` (default) the corridor holds no salient element, as the corridor of the
    RL-IAC building ("the corridor does not contain any salient element", Sec. IV-B): no furniture
    (the `corridor` entries of `FURNITURE` are left out) and no object on its floor. With
    `bare_corridor=False` the corridor has lockers, a printer and objects like every other region.
    """

    resolution: float = 0.05
    num_objects: tuple[int, int] = (6, 12)
    num_targets: int = 0
    on_furniture: float = 0.5  # probability that an object stands on a desk / table top
    bare_corridor: bool = True  # no furniture and no objects in the corridor
    max_boxes: int = 48
    max_objects: int = 12

    name = "office"
    SIZE = (16.0, 10.0)  # metres (x, y)
    WALL = 0.1
    # name -> (x0, y0, x1, y1) metres: the free floor of each region (doorways belong to none)
    REGIONS = {
        "corridor": (0.1, 4.2, 15.9, 5.8),
        "lab": (0.1, 0.1, 7.0, 4.1),
        "office1": (7.1, 0.1, 11.4, 4.1),
        "office2": (11.5, 0.1, 15.9, 4.1),
        "hall": (4.1, 5.9, 15.9, 9.9),
    }
    # interior walls (x0, y0, x1, y1) metres, 2.5 m tall
    WALLS = (
        (0.1, 4.1, 15.9, 4.2),  # corridor's south wall
        (0.1, 5.8, 15.9, 5.9),  # corridor's north wall
        (7.0, 0.1, 7.1, 4.1),  # lab | office1
        (11.4, 0.1, 11.5, 4.1),  # office1 | office2
        (0.1, 5.9, 4.1, 9.9),  # service core
        (7.45, 7.75, 7.75, 8.05), (11.45, 7.75, 11.75, 8.05),  # pillars in the hall
    )
    # doorways carved out of the walls (x0, y0, x1, y1) metres
    DOORS = (
        (2.0, 4.1, 3.0, 4.2), (5.6, 4.1, 6.5, 4.2),  # lab
        (8.4, 4.1, 9.3, 4.2),  # office1
        (12.6, 4.1, 13.5, 4.2),  # office2
        (5.6, 5.8, 7.6, 5.9), (12.0, 5.8, 14.0, 5.9),  # hall
    )
    # (name, region, (x0, y0, x1, y1) metres, height metres, RGB colour, objects may stand on top)
    FURNITURE = (
        ("lab_bench_w", "lab", (0.9, 1.4, 3.1, 2.2), 0.9, (180, 180, 170), True),
        ("lab_bench_e", "lab", (4.0, 1.4, 6.2, 2.2), 0.9, (180, 180, 170), True),
        ("lab_shelf", "lab", (0.1, 0.1, 4.0, 0.5), 1.8, (70, 80, 120), False),
        ("lab_cabinet", "lab", (6.4, 0.1, 7.0, 0.9), 1.2, (120, 120, 130), True),
        ("lab_desk", "lab", (0.1, 3.4, 1.5, 4.1), 0.75, (150, 100, 60), True),
        ("office1_desk_w", "office1", (7.1, 0.1, 8.7, 0.8), 0.75, (150, 100, 60), True),
        ("office1_desk_e", "office1", (9.8, 0.1, 11.4, 0.8), 0.75, (150, 100, 60), True),
        ("office1_shelf", "office1", (10.95, 1.6, 11.4, 3.4), 1.8, (70, 80, 120), False),
        ("office1_table", "office1", (8.3, 1.9, 9.7, 2.7), 0.72, (190, 150, 100), True),
        ("office1_cabinet", "office1", (7.1, 3.3, 7.6, 4.1), 1.1, (120, 120, 130), True),
        ("office2_desk_e", "office2", (15.2, 0.6, 15.9, 2.2), 0.75, (150, 100, 60), True),
        ("office2_desk_s", "office2", (11.5, 0.1, 13.1, 0.8), 0.75, (150, 100, 60), True),
        ("office2_shelf", "office2", (11.5, 2.0, 11.95, 3.6), 1.8, (70, 80, 120), False),
        ("office2_table", "office2", (13.4, 1.7, 14.2, 2.5), 0.72, (190, 150, 100), True),
        ("office2_cabinet", "office2", (14.7, 3.55, 15.9, 4.1), 1.1, (120, 120, 130), True),
        ("hall_table_w", "hall", (5.4, 8.3, 6.4, 9.2), 0.72, (190, 150, 100), True),
        ("hall_table_c", "hall", (9.0, 6.6, 10.0, 7.3), 0.72, (190, 150, 100), True),
        ("hall_table_e", "hall", (13.6, 7.0, 14.6, 7.9), 0.72, (190, 150, 100), True),
        ("hall_counter", "hall", (9.0, 9.3, 10.8, 9.9), 1.1, (40, 130, 130), True),
        ("hall_display", "hall", (15.45, 6.6, 15.9, 8.6), 1.6, (70, 80, 120), False),
        ("corridor_lockers", "corridor", (0.1, 4.6, 0.5, 5.4), 1.8, (100, 130, 110), False),
        ("corridor_printer", "corridor", (15.3, 4.2, 15.9, 4.8), 1.0, (90, 90, 90), True),
    )

    def regions(self) -> dict[str, tuple[float, float, float, float]]:
        """Region name -> (x0, y0, x1, y1) metres of its free floor: corridor, lab, office1, office2, hall."""
        return dict(self.REGIONS)

    def furniture(self) -> tuple:
        """The `FURNITURE` entries of this layout (without the corridor's when `bare_corridor`)."""
        return tuple(f for f in self.FURNITURE if not (self.bare_corridor and f[1] == "corridor"))

    def plan(self) -> _Plan:
        """The fixed floor plan (walls, doors, furniture) without objects."""
        p = _Plan(*self.SIZE, self.resolution)
        p.border(self.WALL)
        for rect in self.WALLS:
            p.solid(rect)
        for rect in self.DOORS:
            p.clear(rect)
        for _, _, rect, h, c, _ in self.furniture():
            p.solid(rect, h, c, furniture=True)
        return p

    def build(self, rng, seed):
        """World (fixed layout, seed-dependent objects) and start poses (S, 3) (x, y, theta) anywhere."""
        lo, hi = self.num_objects
        if not 0 <= self.num_targets <= lo:
            raise ValueError(f"office: num_targets must be in [0, {lo}], got {self.num_targets}")
        p = self.plan()
        n = int(rng.integers(lo, hi + 1))
        objs = _Objects()
        cr = self.robot_radius + 0.05
        surfaces = [f for f in self.furniture() if f[5]]
        names = [r for r in self.REGIONS if not (self.bare_corridor and r == "corridor")]
        while len(objs) < n:
            r = float(rng.uniform(0.04, 0.1))
            h = float(rng.uniform(0.08, 0.35))
            if rng.random() < self.on_furniture:
                f = surfaces[int(rng.integers(len(surfaces)))]
                xy, base = _try_surface(rng, objs, f[2], r), f[3]
            else:
                reg = self.REGIONS[names[int(rng.integers(len(names)))]]
                xy, base = _try_floor(rng, p, objs, reg, r, cr), 0.0
            if xy is not None:
                objs.add(xy, r, h, base, (0, 0, 0))
        return _finish(objs, p, n, self.num_targets, self.max_boxes, cr, rng)


@register_generator
@dataclasses.dataclass(frozen=True)
class Apartment(Generator):
    """A living room (`room` metres, default 6 m x 5 m) and, with `kitchen`, a kitchen area
    `kitchen_width` metres wide east of it behind a partition with a 1.2 m opening; walls 0.1 m thick,
    2.5 m tall, resolution 0.05 m (kitchen on: 8.8 m x 5.2 m grid; off: 6.2 m x 5.2 m).

    The seed places the furniture (`LIVING`; each a solid block of its own height and colour, turned
    0 / 90 deg): couch (0.45 m), bookshelf (1.8 m) and sideboard (0.8 m) against random walls; one or
    two tables (`num_tables`: coffee table 0.4 m, dining table 0.75 m) and an armchair (0.5 m) free
    standing, keeping `gap` metres from walls and other furniture. Pieces never overlap, never cover
    the kitchen opening, and every placement keeps the free floor and the robot's free space
    connected. The kitchen has a 0.9 m counter and a 1.8 m fridge along its east wall and, with some
    seeds, a 0.75 m table. Objects: `num_candidates` target-candidate cylinders (r 0.06 m, h 0.2 m) of
    which `num_targets` are red and marked `is_target`, plus `num_distractors` (inclusive range)
    smaller cylinders; each stands on a furniture top (base = its height) or on the floor between
    the furniture, where it blocks no passage. A candidate is always within `REACH` metres of floor
    the robot can reach.
    """

    resolution: float = 0.05
    room: tuple[float, float] = (6.0, 5.0)
    kitchen: bool = True
    kitchen_width: float = 2.5
    num_tables: tuple[int, int] = (1, 2)
    num_candidates: int = 3
    num_targets: int = 1
    num_distractors: tuple[int, int] = (2, 4)
    on_furniture: float = 0.65  # probability that an object stands on a furniture top
    gap: float = 0.5  # metres kept free between free-standing furniture and anything else
    max_boxes: int = 24
    max_objects: int = 8

    name = "apartment"
    WALL = 0.1
    OPENING = 1.2  # metres, kitchen opening
    # (name, (length, depth) metres, height metres, RGB colour, against a wall)
    LIVING = {
        "couch": ((2.0, 0.9), 0.45, (60, 90, 170), True),
        "bookshelf": ((1.2, 0.35), 1.8, (110, 70, 40), True),
        "sideboard": ((1.4, 0.45), 0.8, (225, 215, 190), True),
        "dining_table": ((1.4, 0.9), 0.75, (190, 150, 100), False),
        "armchair": ((0.9, 0.9), 0.5, (60, 150, 80), False),
        "coffee_table": ((1.1, 0.6), 0.4, (140, 60, 110), False),
    }
    KITCHEN = {
        "counter": (0.9, (210, 210, 200)),
        "fridge": (1.8, (235, 240, 245)),
        "kitchen_table": (0.75, (170, 120, 70)),
    }

    def rooms(self) -> dict[str, tuple[float, float, float, float]]:
        """Area name -> (x0, y0, x1, y1) metres of its floor: "living" and, with `kitchen`, "kitchen"."""
        t, (w, h) = self.WALL, self.room
        out = {"living": (t, t, t + w, t + h)}
        if self.kitchen:
            out["kitchen"] = (2 * t + w, t, 2 * t + w + self.kitchen_width, t + h)
        return out

    def _place(self, rng, p: _Plan, keepout, area, size, height, color, wall_side: bool, cr: float, tries=200):
        """Put one furniture piece in `area` (metres) with random orientation and position; returns its
        rect (metres) or None. Wall pieces touch a random wall; others keep `gap` from everything."""
        res = p.res
        g = _cells(self.gap, res)
        ax0, ay0, ax1, ay1 = (_cells(v, res) for v in area)
        L, D = _cells(size[0], res), _cells(size[1], res)
        n_free = _num_components(~p.occ)
        n_c = _num_components(_clear_mask(p.occ, res, cr))
        for _ in range(tries):
            if wall_side:
                side = int(rng.integers(4))
                w_, h_ = (L, D) if side < 2 else (D, L)
                if ax1 - ax0 < w_ or ay1 - ay0 < h_:
                    continue
                if side == 0:  # south wall
                    j0, i0 = int(rng.integers(ax0, ax1 - w_ + 1)), ay0
                elif side == 1:  # north wall
                    j0, i0 = int(rng.integers(ax0, ax1 - w_ + 1)), ay1 - h_
                elif side == 2:  # west wall
                    j0, i0 = ax0, int(rng.integers(ay0, ay1 - h_ + 1))
                else:  # east wall
                    j0, i0 = ax1 - w_, int(rng.integers(ay0, ay1 - h_ + 1))
            else:
                w_, h_ = (L, D) if rng.random() < 0.5 else (D, L)
                if ax1 - ax0 < w_ + 2 * g or ay1 - ay0 < h_ + 2 * g:
                    continue
                j0 = int(rng.integers(ax0 + g, ax1 - g - w_ + 1))
                i0 = int(rng.integers(ay0 + g, ay1 - g - h_ + 1))
            i1, j1 = i0 + h_, j0 + w_
            if p.occ[i0:i1, j0:j1].any() or keepout[i0:i1, j0:j1].any():
                continue
            near = (slice(max(i0 - g, 0), i1 + g), slice(max(j0 - g, 0), j1 + g))
            if (p.furn[near] if wall_side else p.occ[near]).any():
                continue
            rect = (j0 * res, i0 * res, j1 * res, i1 * res)
            saved = (p.occ.copy(), p.hts.copy(), p.cols.copy(), p.furn.copy())
            p.solid(rect, height, color, furniture=True)
            if (_num_components(~p.occ) <= n_free
                    and _num_components(_clear_mask(p.occ, res, cr)) <= n_c):
                return rect
            p.occ, p.hts, p.cols, p.furn = saved
        return None

    def build(self, rng, seed):
        """World (random furniture and objects) and start poses (S, 3) (x, y, theta) anywhere."""
        if not 0 <= self.num_targets <= self.num_candidates:
            raise ValueError(f"apartment: num_targets must be in [0, num_candidates={self.num_candidates}], "
                             f"got {self.num_targets}")
        t, (w, h) = self.WALL, self.room
        res = self.resolution
        width = t + w + (t + self.kitchen_width + t if self.kitchen else t)
        p = _Plan(width, h + 2 * t, res)
        p.border(t)
        keepout = np.zeros_like(p.occ)
        areas = self.rooms()
        if self.kitchen:
            xw = t + w  # partition's west face
            p.solid((xw, t, xw + t, t + h))
            oy = _cells(float(rng.uniform(t + 0.3, t + h - 0.3 - self.OPENING)), res) * res
            p.clear((xw, oy, xw + t, oy + self.OPENING))
            keepout[p.sl((xw - 0.8, oy - 0.1, xw + t + 0.8, oy + self.OPENING + 0.1))] = True
        cr = self.robot_radius + 0.05
        placed = []  # (name, rect, height)
        if self.kitchen:  # counter and fridge along the kitchen's east wall
            kx0, ky0, kx1, ky1 = areas["kitchen"]
            hc, cc = self.KITCHEN["counter"]
            hf, cf = self.KITCHEN["fridge"]
            if rng.random() < 0.5:
                fr, cn = (kx1 - 0.7, ky0, kx1, ky0 + 0.7), (kx1 - 0.6, ky0 + 0.7, kx1, ky1)
            else:
                fr, cn = (kx1 - 0.7, ky1 - 0.7, kx1, ky1), (kx1 - 0.6, ky0, kx1, ky1 - 0.7)
            p.solid(fr, hf, cf, furniture=True)
            p.solid(cn, hc, cc, furniture=True)
            placed += [("fridge", fr, hf), ("counter", cn, hc)]
        tables = ["coffee_table", "dining_table"]
        n_tab = int(rng.integers(self.num_tables[0], self.num_tables[1] + 1))
        chosen = [tables[k] for k in sorted(rng.choice(2, min(n_tab, 2), replace=False).tolist())]
        names = ["couch", "bookshelf", "sideboard"] + chosen + ["armchair"]
        bare = (p.occ.copy(), p.hts.copy(), p.cols.copy(), p.furn.copy(), list(placed))
        for _ in range(50):  # lay the living room out again until every piece fits
            p.occ, p.hts, p.cols, p.furn = (a.copy() for a in bare[:4])
            placed = list(bare[4])
            for name in names:
                size, ht, col, wall_side = self.LIVING[name]
                rect = self._place(rng, p, keepout, areas["living"], size, ht, col, wall_side, cr)
                if rect is None:
                    break
                placed.append((name, rect, ht))
            else:
                break
        else:
            raise RuntimeError(f"apartment: could not fit the furniture {names} (seed {seed})")
        if self.kitchen and rng.random() < 0.5:  # optional kitchen table (skipped if it does not fit)
            ht, col = self.KITCHEN["kitchen_table"]
            rect = self._place(rng, p, keepout, areas["kitchen"], (0.8, 0.8), ht, col, False, cr)
            if rect is not None:
                placed.append(("kitchen_table", rect, ht))

        objs = _Objects()
        low = [f for f in placed if f[2] <= 1.0]  # tops a target can be seen on
        tops = [f for f in placed if f[0] != "fridge"]
        area_list = list(areas.values())
        nd = int(rng.integers(self.num_distractors[0], self.num_distractors[1] + 1))
        kinds = ["candidate"] * self.num_candidates + ["distractor"] * nd
        for kind in kinds:
            for _ in range(50):
                if kind == "candidate":
                    r, hh = 0.06, 0.2
                else:
                    r, hh = float(rng.uniform(0.04, 0.09)), float(rng.uniform(0.08, 0.3))
                pool = low if kind == "candidate" else tops
                if pool and rng.random() < self.on_furniture:
                    _, rect, base = pool[int(rng.integers(len(pool)))]
                    xy = _try_surface(rng, objs, rect, r)
                else:
                    area = area_list[int(rng.integers(len(area_list)))]
                    xy, base = _try_floor(rng, p, objs, area, r, cr, keepout), 0.0
                if xy is None:
                    continue
                if kind == "candidate":
                    fxy, fr = objs.floor_xy_r()
                    if base == 0.0:
                        fxy, fr = fxy + [xy], fr + [r]
                    if not _reachable_near(p.occ, res, cr, fxy, fr, xy):
                        continue
                objs.add(xy, r, hh, base, (0, 0, 0))
                break
            else:
                raise RuntimeError(f"apartment: could not place a {kind} object (seed {seed})")
        return _finish(objs, p, self.num_candidates, self.num_targets, self.max_boxes, cr, rng)


@register_generator
@dataclasses.dataclass(frozen=True)
class Rooms(Generator):
    """Random rooms and doors (for generalisation): an outer rectangle of `size` metres (default
    8 m x 8 m of floor; grid size + 2 walls) split recursively (binary space partition, up to
    `max_depth` levels, always at least once, each further split with probability `split_prob`) by
    straight walls `wall` metres thick and 2.5 m tall across the longer side; no room narrower than
    `min_room` metres. Each splitting wall has one door 0.8-1.0 m wide (`door`), so the rooms form a
    tree and every room is reachable; no later wall ends in a door. One red target cylinder
    (r 0.12 m, h 0.5 m) stands on the floor of a random room, `num_distractors` cylinders of other
    colours in random rooms, none blocking a passage. Resolution 0.05 m.
    """

    resolution: float = 0.05
    size: tuple[float, float] = (8.0, 8.0)
    wall: float = 0.1
    min_room: float = 1.6
    max_depth: int = 3
    split_prob: float = 0.8
    door: tuple[float, float] = (0.8, 1.0)
    num_distractors: int = 2
    target_radius: float = 0.12
    target_height: float = 0.5
    max_boxes: int = 32
    max_objects: int = 8

    name = "rooms"

    def layout(self, rng) -> tuple[_Plan, list[tuple[float, float, float, float]]]:
        """The floor plan and the room rectangles (x0, y0, x1, y1) metres of its free floor."""
        res = self.resolution
        t = _cells(self.wall, res)
        p = _Plan(self.size[0] + 2 * self.wall, self.size[1] + 2 * self.wall, res)
        p.border(self.wall)
        h, w = p.occ.shape
        door_mask = np.zeros((h, w), bool)
        mr = _cells(self.min_room, res)
        dlo, dhi = _cells(self.door[0], res), _cells(self.door[1], res)
        end_m = _cells(0.15, res)  # door keeps this from the wall's ends
        side_m = _cells(0.2, res)  # a new wall keeps this from a door it ends at
        leaves = []

        def split(i0, j0, i1, j1, depth):
            if depth >= self.max_depth or (depth >= 1 and rng.random() >= self.split_prob):
                leaves.append((i0, j0, i1, j1))
                return
            hgt, wid = i1 - i0, j1 - j0
            axes = [0, 1] if wid > hgt or (wid == hgt and rng.random() < 0.5) else [1, 0]
            for ax in axes:  # 0: a wall along y (splits x), 1: a wall along x (splits y)
                lo, hi, span = (j0, j1, hgt) if ax == 0 else (i0, i1, wid)
                dw = int(rng.integers(dlo, dhi + 1))
                if span < dw + 2 * end_m:
                    continue
                ok = []
                for c in range(lo + mr, hi - mr - t + 1):
                    if ax == 0:  # wall cells columns [c, c+t), rows [i0, i1); ends on rows i0-1 / i1
                        near = door_mask[max(i0 - t, 0):i1 + t, max(c - side_m, 0):c + t + side_m]
                    else:
                        near = door_mask[max(c - side_m, 0):c + t + side_m, max(j0 - t, 0):j1 + t]
                    if not near.any():
                        ok.append(c)
                if not ok:
                    continue
                c = ok[int(rng.integers(len(ok)))]
                a0 = int(rng.integers((i0 if ax == 0 else j0) + end_m, (i1 if ax == 0 else j1) - end_m - dw + 1))
                if ax == 0:
                    p.occ[i0:i1, c:c + t] = True
                    p.occ[a0:a0 + dw, c:c + t] = False
                    door_mask[a0:a0 + dw, c:c + t] = True
                    split(i0, j0, i1, c, depth + 1)
                    split(i0, c + t, i1, j1, depth + 1)
                else:
                    p.occ[c:c + t, j0:j1] = True
                    p.occ[c:c + t, a0:a0 + dw] = False
                    door_mask[c:c + t, a0:a0 + dw] = True
                    split(i0, j0, c, j1, depth + 1)
                    split(c + t, j0, i1, j1, depth + 1)
                return
            leaves.append((i0, j0, i1, j1))

        split(t, t, h - t, w - t, 0)
        p.hts[p.occ] = WALL_HEIGHT
        p.cols[p.occ] = WALL_COLOR
        rooms = [(j0 * res, i0 * res, j1 * res, i1 * res) for i0, j0, i1, j1 in leaves]
        return p, rooms

    def build(self, rng, seed):
        """World (random rooms, target, distractors) and start poses (S, 3) (x, y, theta) anywhere."""
        p, rooms = self.layout(rng)
        cr = self.robot_radius + 0.05
        objs = _Objects()
        specs = [("target", self.target_radius, self.target_height)]
        specs += [("distractor", float(rng.uniform(0.06, 0.15)), float(rng.uniform(0.2, 0.8)))
                  for _ in range(self.num_distractors)]
        cols = iter(_other_colors(rng, self.num_distractors))
        for kind, r, hh in specs:
            for _ in range(50):
                room = rooms[int(rng.integers(len(rooms)))]
                x0, y0, x1, y1 = room
                inner = (x0 + 0.2, y0 + 0.2, x1 - 0.2, y1 - 0.2)  # not flush against a wall
                xy = _try_floor(rng, p, objs, inner, r, cr)
                if xy is not None:
                    objs.add(xy, r, hh, 0.0, TARGET_COLOR if kind == "target" else next(cols), kind == "target")
                    break
            else:
                raise RuntimeError(f"rooms: could not place a {kind} object (seed {seed})")
        world = objs.apply(p.world(self.max_boxes))
        return world, free_starts(world, cr, 32, rng)


@register_generator
@dataclasses.dataclass(frozen=True)
class MjcfScene(Generator):
    """A MuJoCo MJCF scene (`path`, an .xml file) as a world, read by `jaxrobot.worlds.mjcf.from_mjcf`.

    Every world of the bank is the same scene; the seed draws its start poses: cell centres of the
    robot's free space with at least `robot_radius + start_margin` metres to every solid cell, the
    grid's edge and every object (`free_starts`), optionally inside `start_region` (x0, y0, x1, y1)
    World metres, with uniform random headings. resolution: metres per cell (0: the scene's metadata,
    else 0.05). others: what to do with the geoms a World cannot express (see `from_mjcf`): "reject"
    (default: an error naming them), "ignore" (dropped) or "return" (left out of the World, which
    keeps the frame they widen, and given by `scene_others()` as `MjcfOthers` for `lidar_mjx` /
    `render_mjx`; start poses keep `robot_radius + start_margin` from their bounding spheres' discs).
    targets: names of cylinder geoms marked `obj_target` (default: those `to_mjcf` recorded, else
    none; tasks that look for a target, such as `TMazeSearch`, need one). max_boxes / max_objects:
    slot counts (0: exactly what the scene needs).
    """

    path: str = ""
    resolution: float = 0.0
    others: str = "reject"
    targets: tuple = ()
    start_margin: float = 0.05
    start_region: tuple = ()
    max_boxes: int = 0
    max_objects: int = 0

    name = "mjcf"

    def _load(self):
        """(World, MjcfOthers or None) of the scene (slots padded to max_boxes / max_objects where > 0)."""
        if not self.path:
            raise ValueError("mjcf: world option `path` (an MJCF .xml file) is required")
        if self.others not in OTHERS_MODES:
            raise ValueError(f"mjcf: others must be one of {OTHERS_MODES}, got {self.others!r}")
        if self.start_region and len(self.start_region) != 4:
            raise ValueError(f"mjcf: start_region must be (x0, y0, x1, y1) metres, got {self.start_region}")
        out = from_mjcf(self.path, resolution=self.resolution or None, others=self.others,
                        max_boxes=self.max_boxes or None, max_objects=self.max_objects or None,
                        targets=tuple(self.targets) or None)
        return out if self.others == "return" else (out, None)

    def scene(self):
        """The scene's World (slots padded to max_boxes / max_objects where > 0)."""
        return self._load()[0]

    def scene_others(self):
        """The scene's geoms that are no part of the World, as `MjcfOthers` (model, posed data, geom
        ids, frame `origin`) for `lidar_mjx` / `render_mjx`; needs `others="return"`."""
        if self.others != "return":
            raise ValueError(f"mjcf: scene_others() needs the world option others='return', got "
                             f"others={self.others!r}")
        return self._load()[1]

    def build(self, rng, seed):
        """The scene's World and start poses (S, 3) (x, y, theta) in its free space (clear of the
        returned others' bounding discs too)."""
        world, oth = self._load()
        cr = self.robot_radius + self.start_margin
        keep = None
        if oth is not None and len(oth):
            g = np.asarray(oth.geom_ids)
            xy = np.asarray(oth.data.geom_xpos, np.float64)[g, :2] - oth.origin
            keep = np.concatenate([xy, np.asarray(oth.model.geom_rbound, np.float64)[g, None]], 1)
        starts = free_starts(world, cr, 32, rng, region=tuple(self.start_region) or None, keepout=keep)
        if len(starts) == 0:
            where = f" inside start_region {tuple(self.start_region)}" if self.start_region else ""
            raise ValueError(f"mjcf: no free start pose with {cr:.3g} m clearance{where} in scene {self.path}")
        return world, starts

    def make(self, seed: int):
        """Host: the World (slots fixed by the scene when max_boxes / max_objects are 0) and start poses."""
        if self.max_boxes and self.max_objects:
            return super().make(seed)
        world = self.scene()
        full = dataclasses.replace(self, max_boxes=self.max_boxes or world.num_boxes,
                                   max_objects=self.max_objects or world.num_objects)
        return Generator.make(full, seed)
