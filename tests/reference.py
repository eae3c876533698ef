"""Independent exact numpy (float64) references for the lidar and for body overlap checks.

Nothing here uses jaxrobot: every solid cell of the occupancy grid is its own closed axis-aligned
box (no merging), objects are circles, and everything outside the grid rectangle is solid.

Grid convention (the contract): cell (i, j) is the closed square x in [j*res, (j+1)*res],
y in [i*res, (i+1)*res]; row i grows with y.
"""
from __future__ import annotations

import numpy as np


def cell_boxes(occupancy, resolution, heights=None, height=None):
    """(M, 4) float64 [x0, y0, x1, y1] of every solid cell (one box per cell).

    With `height` given, keep only cells whose block (0 .. cell height) spans that height.
    heights: (H, W) block heights; None means every solid cell is 2.5 m tall.
    """
    occ = np.asarray(occupancy, bool)
    keep = occ.copy()
    if height is not None:
        hts = np.where(occ, 2.5, 0.0) if heights is None else np.asarray(heights, np.float64)
        keep &= (height >= 0) & (hts >= height)
    i, j = np.nonzero(keep)
    r = float(resolution)
    return np.stack([j * r, i * r, (j + 1) * r, (i + 1) * r], -1).astype(np.float64).reshape(-1, 4)


def beam_dirs(pose, angles):
    """Unit directions (N, 2) float64 of the beams; the angle is formed as the library's float32 inputs."""
    th = np.float64(np.float32(pose[2])) + np.asarray(np.asarray(angles, np.float32), np.float64)
    return np.stack([np.cos(th), np.sin(th)], -1)


def ray_boxes(o, d, boxes):
    """Slab test of rays from point o (2,) along directions d (N, 2) against closed boxes (M, 4).

    Returns (N,) float64: the smallest t >= 0 at which each ray touches a box (0 if o is inside a
    box, boundary included); inf if none. Zero direction components are handled exactly.
    """
    d = np.asarray(d, np.float64)
    n = d.shape[0]
    boxes = np.asarray(boxes, np.float64).reshape(-1, 4)
    if boxes.shape[0] == 0:
        return np.full((n,), np.inf)
    tnear = np.full((n, boxes.shape[0]), -np.inf)
    tfar = np.full((n, boxes.shape[0]), np.inf)
    for ax, (lo, hi) in enumerate(((boxes[:, 0], boxes[:, 2]), (boxes[:, 1], boxes[:, 3]))):
        da = d[:, ax:ax + 1]  # (N, 1)
        par = da == 0.0
        with np.errstate(divide="ignore", invalid="ignore"):
            t1 = (lo[None] - o[ax]) / da
            t2 = (hi[None] - o[ax]) / da
        tmin = np.where(par, -np.inf, np.minimum(t1, t2))
        tmax = np.where(par, np.inf, np.maximum(t1, t2))
        # a ray parallel to this slab: inside it for all t, or never
        outside = par & ((o[ax] < lo[None]) | (o[ax] > hi[None]))
        tmin = np.where(outside, np.inf, tmin)
        tmax = np.where(outside, -np.inf, tmax)
        tnear = np.maximum(tnear, tmin)
        tfar = np.minimum(tfar, tmax)
    hit = (tnear <= tfar) & (tfar >= 0)
    t = np.where(hit, np.maximum(tnear, 0.0), np.inf)
    return t.min(axis=1)


def ray_circles(o, d, centers, radii):
    """Rays from o (2,) along unit d (N, 2) vs circles: quadratic |o + t d - c|^2 = r^2.

    A circle whose disc strictly contains o does not block (the contract). Returns (N,) t or inf.
    """
    d = np.asarray(d, np.float64)
    n = d.shape[0]
    c = np.asarray(centers, np.float64).reshape(-1, 2)
    r = np.asarray(radii, np.float64).reshape(-1)
    if c.shape[0] == 0:
        return np.full((n,), np.inf)
    oc = o[None, :] - c  # (M, 2)
    b = d @ oc.T  # (N, M): d . (o - c)
    cc = np.sum(oc * oc, -1)[None] - r[None] ** 2  # (1, M): > 0 outside
    disc = b * b - cc
    with np.errstate(invalid="ignore"):
        t = -b - np.sqrt(np.maximum(disc, 0.0))
    hit = (disc >= 0) & (cc >= 0) & (t >= 0)
    return np.where(hit, t, np.inf).min(axis=1)


def ray_grid_exit(o, d, extent):
    """(N,) distance from o to the boundary of the grid rectangle [0, wx] x [0, wy]; 0 if o is outside."""
    wx, wy = extent
    d = np.asarray(d, np.float64)
    if not (0.0 <= o[0] <= wx and 0.0 <= o[1] <= wy):
        return np.zeros((d.shape[0],))
    t = np.full((d.shape[0],), np.inf)
    for ax, w in ((0, wx), (1, wy)):
        da = d[:, ax]
        with np.errstate(divide="ignore", invalid="ignore"):
            tb = np.where(da > 0, (w - o[ax]) / da, np.where(da < 0, -o[ax] / da, np.inf))
        t = np.minimum(t, tb)
    return t


def lidar_ref(occupancy, resolution, pose, angles, max_range, heights=None, objects=None, height=None):
    """Exact reference scan (N,) float64.

    objects: optional dict with xy (K, 2), radius (K,), height (K,), base (K,) (base defaults to 0).
    height: optional query height; keeps blocks (0..cell height) and objects (base..base+height)
    spanning it (the grid's outside is infinitely tall and always blocks).
    """
    occ = np.asarray(occupancy, bool)
    h, w = occ.shape
    res = float(resolution)
    o = np.array([np.float32(pose[0]), np.float32(pose[1])], np.float64)
    d = beam_dirs(pose, angles)
    t = ray_grid_exit(o, d, (w * res, h * res))
    t = np.minimum(t, ray_boxes(o, d, cell_boxes(occ, res, heights, height)))
    if objects is not None and len(objects["radius"]):
        xy = np.asarray(objects["xy"], np.float64).reshape(-1, 2)
        rad = np.asarray(objects["radius"], np.float64)
        keep = np.ones(rad.shape, bool)
        if height is not None:
            base = np.asarray(objects.get("base", np.zeros_like(rad)), np.float64)
            top = base + np.asarray(objects["height"], np.float64)
            keep = (base <= height) & (top >= height)
        t = np.minimum(t, ray_circles(o, d, xy[keep], rad[keep]))
    return np.minimum(t, float(max_range))


def point_in_solid(occupancy, resolution, xy):
    """Whether point(s) xy (..., 2) lie in a closed solid cell or outside the grid."""
    occ = np.asarray(occupancy, bool)
    h, w = occ.shape
    res = float(resolution)
    xy = np.asarray(xy, np.float64)
    x, y = xy[..., 0], xy[..., 1]
    out = (x < 0) | (x > w * res) | (y < 0) | (y > h * res)
    boxes = cell_boxes(occ, res)
    if boxes.shape[0] == 0:
        return out
    inside = ((x[..., None] >= boxes[:, 0]) & (x[..., None] <= boxes[:, 2])
              & (y[..., None] >= boxes[:, 1]) & (y[..., None] <= boxes[:, 3])).any(-1)
    return out | inside


def disc_clearance(occupancy, resolution, xy, objects=None):
    """Distance from the centre xy (2,) to the nearest solid cell (closed box), grid edge or object surface.

    Negative inside an object; 0 inside a solid cell or outside the grid. A disc of radius r at xy
    overlaps nothing exactly when the clearance is >= r.
    """
    occ = np.asarray(occupancy, bool)
    h, w = occ.shape
    res = float(resolution)
    x, y = float(xy[0]), float(xy[1])
    wx, wy = w * res, h * res
    d = max(min(x, wx - x, y, wy - y), 0.0)
    boxes = cell_boxes(occ, res)
    if boxes.shape[0]:
        ex = np.maximum(np.maximum(boxes[:, 0] - x, x - boxes[:, 2]), 0.0)
        ey = np.maximum(np.maximum(boxes[:, 1] - y, y - boxes[:, 3]), 0.0)
        d = min(d, float(np.sqrt(ex * ex + ey * ey).min()))
    if objects is not None and len(objects["radius"]):
        c = np.asarray(objects["xy"], np.float64).reshape(-1, 2)
        r = np.asarray(objects["radius"], np.float64)
        d = min(d, float((np.hypot(c[:, 0] - x, c[:, 1] - y) - r).min()))
    return d


def disc_overlaps(occupancy, resolution, xy, radius, objects=None, tol=1e-5):
    """Whether a disc of `radius` at xy overlaps a solid cell, the grid's outside or an object (by > tol)."""
    return disc_clearance(occupancy, resolution, xy, objects) < radius - tol


# ---------------------------------------------------------------------------------------------
# Random scenes for the tests (numpy only).

def random_plan(rng, h=40, w=40, n_walls=(2, 5), n_blocks=(2, 7), door=(3, 8)):
    """A random floor plan: one-cell-thick walls (with a door gap) and random rectangular blocks.

    Returns occupancy (H, W) bool, heights (H, W) float32 (walls 2.5 m, blocks 0.3/0.6/1.0 m) and
    colors (H, W, 3) uint8 (walls grey, blocks from a small palette)."""
    occ = np.zeros((h, w), bool)
    hts = np.zeros((h, w), np.float32)
    cols = np.zeros((h, w, 3), np.uint8)
    palette = np.array([[200, 30, 30], [30, 200, 30], [30, 30, 200]], np.uint8)
    for _ in range(rng.integers(*n_walls, endpoint=True)):
        horizontal = rng.random() < 0.5
        n = w if horizontal else h
        m = h if horizontal else w
        k = rng.integers(3, m - 3)
        a = rng.integers(0, n // 2)
        b = rng.integers(a + n // 4, n + 1)
        g = rng.integers(a, max(a + 1, b - door[1]))
        gl = rng.integers(*door)
        line = np.zeros(n, bool)
        line[a:b] = True
        line[g:g + gl] = False
        if horizontal:
            occ[k, line] = True
            hts[k, line] = 2.5
            cols[k, line] = 180
        else:
            occ[line, k] = True
            hts[line, k] = 2.5
            cols[line, k] = 180
    for _ in range(rng.integers(*n_blocks, endpoint=True)):
        bh, bw = rng.integers(1, 5, size=2)
        i, j = rng.integers(0, h - bh + 1), rng.integers(0, w - bw + 1)
        occ[i:i + bh, j:j + bw] = True
        hts[i:i + bh, j:j + bw] = rng.choice([0.3, 0.6, 1.0])
        cols[i:i + bh, j:j + bw] = palette[rng.integers(0, 3)]
    return occ, hts, cols


def random_objects(rng, extent, k, r=(0.05, 0.3)):
    """k random cylinders (dict of numpy arrays) anywhere in (and a little outside) the extent."""
    wx, wy = extent
    return dict(
        xy=np.stack([rng.uniform(-0.1, wx + 0.1, k), rng.uniform(-0.1, wy + 0.1, k)], -1),
        radius=rng.uniform(*r, k), height=rng.uniform(0.1, 1.0, k), base=rng.choice([0.0, 0.4], k),
        color=rng.integers(0, 256, (k, 3)), is_target=rng.random(k) < 0.3)


def random_free_points(rng, occupancy, resolution, n, margin=0.0, objects=None):
    """n points (n, 2) whose disc of radius `margin` is clear of solid cells, the grid edge and objects
    (margin 0: just not inside a solid cell)."""
    occ = np.asarray(occupancy, bool)
    h, w = occ.shape
    out = []
    for _ in range(100000):
        p = np.array([rng.uniform(0, w * resolution), rng.uniform(0, h * resolution)])
        if margin > 0:
            ok = disc_clearance(occ, resolution, p, objects) >= margin
        else:
            ok = not point_in_solid(occ, resolution, p)
        if ok:
            out.append(p)
            if len(out) == n:
                return np.array(out)
    raise RuntimeError("no free points found")


def clear_poses(world, n: int, rng: np.random.Generator, clearance: int, margin: float) -> np.ndarray:
    """n random poses (n, 3) float32 (metres, radians) at least `margin` metres inside the grid with
    no solid cell of `world` within `clearance` cells (rejection sampling on the occupancy grid)."""
    res = world.resolution
    solid = np.asarray(world.occupancy)
    out: list[list[float]] = []
    while len(out) < n:
        x = rng.uniform(margin, world.shape[1] * res - margin)
        y = rng.uniform(margin, world.shape[0] * res - margin)
        i, j = int(y / res), int(x / res)
        if not solid[max(i - clearance, 0):i + clearance + 1, max(j - clearance, 0):j + clearance + 1].any():
            out.append([x, y, rng.uniform(-np.pi, np.pi)])
    return np.asarray(out, np.float32)


def open_room(w=12.0, h=12.0, res=0.1):
    """A walled w x h metre room (walls one cell thick, 0.1 m cells by default), no objects."""
    import jaxrobot as jr

    occ = np.zeros((int(round(h / res)), int(round(w / res))), bool)
    occ[0], occ[-1], occ[:, 0], occ[:, -1] = True, True, True, True
    return jr.worlds.from_grid(occ, resolution=res)


def stacked(world):
    """A World with a leading bank axis of one (what `MjxScene` takes)."""
    import jaxrobot as jr

    return jr.worlds.stack_worlds([world])
