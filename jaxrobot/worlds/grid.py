"""Building worlds from grids and floor plans (host-side, numpy): `from_grid`, `from_png`,
`add_objects`, `pad_world`, and the greedy merge of solid cells into maximal rectangles."""
from __future__ import annotations

import os

import numpy as np

from .._geometry import device_array
from .types import DEFAULT_WALL_COLOR, DEFAULT_WALL_HEIGHT, FAR, World


def merge_rectangles(occupancy: np.ndarray, keys: np.ndarray | None = None) -> np.ndarray:
    """Greedy cover of the solid cells by disjoint axis-aligned rectangles of cells.

    Scans cells in row-major order; from each uncovered solid cell grows the run to the right as far
    as it can, then grows that run upward (increasing i) while every cell of the next row matches.
    Cells are merged only when their `keys` agree (e.g. same height and colour).

    occupancy: (H, W) bool. keys: optional (H, W) int64 labels. Returns (K, 4) int64 cell
    rectangles [i0, j0, i1, j1] with exclusive ends; their union is exactly the solid cells.
    """
    occ = np.asarray(occupancy, bool)
    h, w = occ.shape
    key = np.zeros((h, w), np.int64) if keys is None else np.asarray(keys, np.int64)
    free = occ.copy()  # solid cells not yet covered
    rects = []
    for i in range(h):
        row = free[i]
        if not row.any():
            continue
        j = 0
        while j < w:
            if not free[i, j]:
                j += 1
                continue
            k = key[i, j]
            j1 = j + 1
            while j1 < w and free[i, j1] and key[i, j1] == k:
                j1 += 1
            i1 = i + 1
            while i1 < h and free[i1, j:j1].all() and (key[i1, j:j1] == k).all():
                i1 += 1
            free[i:i1, j:j1] = False
            rects.append((i, j, i1, j1))
            j = j1
    return np.asarray(rects, np.int64).reshape(-1, 4)


def _check_finite(name: str, a: np.ndarray) -> None:
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} contains non-finite values")


def _as_color(name: str, c, shape) -> np.ndarray:
    a = np.asarray(c)
    if a.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {a.shape}")
    if a.size and (not np.issubdtype(a.dtype, np.integer) and not np.all(a == np.round(a))):
        raise ValueError(f"{name} must hold integers 0-255")
    if a.size and (a.min() < 0 or a.max() > 255):
        raise ValueError(f"{name} must hold integers 0-255, got range [{a.min()}, {a.max()}]")
    return a.astype(np.uint8)


def _empty_objects(m: int = 0) -> dict:
    return dict(
        obj_xy=np.zeros((m, 2), np.float32), obj_radius=np.zeros((m,), np.float32),
        obj_height=np.zeros((m,), np.float32), obj_base=np.zeros((m,), np.float32),
        obj_color=np.zeros((m, 3), np.uint8), obj_target=np.zeros((m,), bool), obj_valid=np.zeros((m,), bool))


def from_grid(occupancy, resolution: float = 0.05, heights=None, colors=None, max_boxes: int | None = None) -> World:
    """World from an occupancy grid (host function).

    occupancy: (H, W) bool, True = solid. Cell (i, j) is x in [j*res, (j+1)*res], y in [i*res, (i+1)*res]
    metres. resolution: metres per cell (> 0). heights: optional (H, W) block heights in metres
    (default 2.5 m for solid cells). colors: optional (H, W, 3) integer RGB 0-255.
    max_boxes: pad the merged box list to this many (error if more are needed); default = exact count
    (at least 1). The world has no objects; see `add_objects`.
    """
    occ = np.asarray(occupancy)
    if occ.ndim != 2 or occ.shape[0] < 1 or occ.shape[1] < 1:
        raise ValueError(f"occupancy must be a non-empty (H, W) array, got shape {occ.shape}")
    if occ.dtype != bool:
        if not np.all((occ == 0) | (occ == 1)):
            raise ValueError("occupancy must be boolean (or 0/1)")
        occ = occ.astype(bool)
    resolution = float(resolution)
    if not np.isfinite(resolution) or resolution <= 0:
        raise ValueError(f"resolution must be a positive number of metres, got {resolution}")
    h, w = occ.shape
    if heights is None:
        hts = np.where(occ, DEFAULT_WALL_HEIGHT, 0.0).astype(np.float32)
    else:
        hts = np.asarray(heights, np.float32)
        if hts.shape != (h, w):
            raise ValueError(f"heights must have shape {(h, w)}, got {hts.shape}")
        _check_finite("heights", hts)
        if np.any(hts[occ] <= 0):
            raise ValueError("heights must be > 0 for every solid cell")
        hts = np.where(occ, hts, 0.0).astype(np.float32)
    if colors is None:
        cols = np.broadcast_to(np.asarray(DEFAULT_WALL_COLOR, np.uint8), (h, w, 3)).copy()
    else:
        cols = _as_color("colors", colors, (h, w, 3))
    # merge only cells of equal height and colour, so each box has one height and one colour
    keyarr = np.stack([hts.view(np.int32).astype(np.int64), cols[..., 0], cols[..., 1], cols[..., 2]], -1)
    _, keys = np.unique(keyarr.reshape(-1, 4), axis=0, return_inverse=True)
    rects = merge_rectangles(occ, keys.reshape(h, w))
    k = len(rects)
    kmax = max(1, k) if max_boxes is None else int(max_boxes)
    if k > kmax:
        raise ValueError(f"world needs {k} boxes but max_boxes={kmax}")
    boxes = np.full((kmax, 4), FAR, np.float32)
    box_h = np.zeros((kmax,), np.float32)
    box_c = np.zeros((kmax, 3), np.uint8)
    valid = np.zeros((kmax,), bool)
    if k:
        i0, j0, i1, j1 = rects.T
        boxes[:k] = np.stack([j0 * resolution, i0 * resolution, j1 * resolution, i1 * resolution], -1)
        box_h[:k] = hts[i0, j0]
        box_c[:k] = cols[i0, j0]
        valid[:k] = True
    return _to_world(dict(occupancy=occ, heights=hts, colors=cols, boxes=boxes, box_height=box_h,
                          box_color=box_c, box_valid=valid, **_empty_objects()), resolution)


def boxes_world(boxes, box_height, box_color, occupancy, heights, colors, resolution: float,
                max_boxes: int | None = None) -> World:
    """World whose boxes are the given exact boxes (host function), e.g. a scene's geometry whose faces
    lie off the grid, with the grid arrays describing the same solids cell by cell.

    boxes: (K, 4) [x0, y0, x1, y1] metres (x1 > x0, y1 > y0); box_height: (K,) metres (> 0);
    box_color: (K, 3) integers 0-255. occupancy / heights / colors: (H, W), (H, W), (H, W, 3) as in
    `from_grid` (e.g. every cell a box overlaps). resolution: metres per cell. max_boxes: box slots
    (default K, at least 1; error when K is more). No objects; see `add_objects`."""
    b = np.asarray(boxes, np.float64).reshape(-1, 4)
    k = len(b)
    bh = np.asarray(box_height, np.float64).reshape(-1)
    if bh.shape != (k,):
        raise ValueError(f"box_height must have shape ({k},), got {bh.shape}")
    _check_finite("boxes", b)
    _check_finite("box_height", bh)
    if k and (np.any(b[:, 2] <= b[:, 0]) or np.any(b[:, 3] <= b[:, 1]) or np.any(bh <= 0)):
        raise ValueError("boxes must have x1 > x0, y1 > y0 and height > 0")
    bc = _as_color("box_color", np.asarray(box_color).reshape(-1, 3) if k else np.zeros((0, 3), np.uint8), (k, 3))
    base = from_grid(occupancy, resolution, heights=heights, colors=colors, max_boxes=None)
    kmax = max(1, k) if max_boxes is None else int(max_boxes)
    if k > kmax:
        raise ValueError(f"world needs {k} boxes but max_boxes={kmax}")
    a = _host(base)
    a["boxes"] = np.full((kmax, 4), FAR, np.float32)
    a["box_height"] = np.zeros((kmax,), np.float32)
    a["box_color"] = np.zeros((kmax, 3), np.uint8)
    a["box_valid"] = np.zeros((kmax,), bool)
    a["boxes"][:k], a["box_height"][:k], a["box_color"][:k], a["box_valid"][:k] = b, bh, bc, True
    return _to_world(a, float(resolution))


def _to_world(arrays: dict, resolution: float) -> World:
    return World(**{k: device_array(v) for k, v in arrays.items()}, resolution=resolution)


def _host(world: World) -> dict:
    return {k: np.asarray(getattr(world, k)) for k in World.__dataclass_fields__ if k != "resolution"}


def add_objects(world: World, xy, radius, height, color, base=None, is_target=None) -> World:
    """Add K vertical cylinders to a world (host function); they follow the objects already there.

    xy: (K, 2) metres. radius, height: (K,) metres, > 0. color: (K, 3) integers 0-255 (any integer
    dtype). base: optional (K,) bottom height in metres (default 0, i.e. on the floor). is_target:
    optional (K,) bool. Objects may overlap solid cells or lie partly outside the grid. Object k
    (counting every object added so far) gets label 2 + k. Padding slots of the world are reused.
    """
    xy = np.asarray(xy, np.float64)
    if xy.ndim != 2 or xy.shape[1] != 2:
        raise ValueError(f"xy must have shape (K, 2), got {xy.shape}")
    k = xy.shape[0]

    def vec(name, v, default):
        a = np.full((k,), default, np.float64) if v is None else np.asarray(v, np.float64).reshape(-1)
        if a.shape != (k,):
            raise ValueError(f"{name} must have shape ({k},), got {np.shape(v)}")
        _check_finite(name, a)
        return a

    _check_finite("xy", xy)
    r = vec("radius", radius, np.nan)
    hgt = vec("height", height, np.nan)
    b = vec("base", base, 0.0)
    if np.any(r <= 0):
        raise ValueError(f"radius must be > 0, got {r[r <= 0].tolist()}")
    if np.any(hgt <= 0):
        raise ValueError(f"height must be > 0, got {hgt[hgt <= 0].tolist()}")
    col = _as_color("color", color, (k, 3))
    tgt = np.zeros((k,), bool) if is_target is None else np.asarray(is_target, bool).reshape(-1)
    if tgt.shape != (k,):
        raise ValueError(f"is_target must have shape ({k},), got {np.shape(is_target)}")

    a = _host(world)
    n = int(a["obj_valid"].sum())
    if not a["obj_valid"][:n].all():
        raise ValueError("world objects must be packed (valid objects first)")
    m = max(a["obj_valid"].shape[0], n + k)
    out = _empty_objects(m)
    for key in out:
        out[key][:n] = a[key][:n]
    out["obj_xy"][n:n + k] = xy
    out["obj_radius"][n:n + k] = r
    out["obj_height"][n:n + k] = hgt
    out["obj_base"][n:n + k] = b
    out["obj_color"][n:n + k] = col
    out["obj_target"][n:n + k] = tgt
    out["obj_valid"][n:n + k] = True
    a.update(out)
    return _to_world(a, world.resolution)


def pad_world(world: World, max_boxes: int | None = None, max_objects: int | None = None) -> World:
    """Pad the box and object arrays to fixed sizes (so worlds of one generator stack and vmap)."""
    a = _host(world)
    kb, mo = a["boxes"].shape[0], a["obj_xy"].shape[0]
    nb, no = int(a["box_valid"].sum()), int(a["obj_valid"].sum())
    if max_boxes is not None:
        if nb > max_boxes:
            raise ValueError(f"world has {nb} boxes, more than max_boxes={max_boxes}")
        pad = max_boxes - kb
        if pad < 0:
            a["boxes"], a["box_height"], a["box_color"], a["box_valid"] = (
                a["boxes"][:max_boxes], a["box_height"][:max_boxes], a["box_color"][:max_boxes], a["box_valid"][:max_boxes])
        elif pad > 0:
            a["boxes"] = np.concatenate([a["boxes"], np.full((pad, 4), FAR, np.float32)])
            a["box_height"] = np.concatenate([a["box_height"], np.zeros((pad,), np.float32)])
            a["box_color"] = np.concatenate([a["box_color"], np.zeros((pad, 3), np.uint8)])
            a["box_valid"] = np.concatenate([a["box_valid"], np.zeros((pad,), bool)])
    if max_objects is not None:
        if no > max_objects:
            raise ValueError(f"world has {no} objects, more than max_objects={max_objects}")
        e = _empty_objects(max_objects)
        for key in e:
            e[key][:min(mo, max_objects)] = a[key][:max_objects]
        a.update(e)
    return _to_world(a, world.resolution)


def from_png(path: str | os.PathLike, resolution: float = 0.05, threshold: int = 128,
             wall_height: float = DEFAULT_WALL_HEIGHT, max_boxes: int | None = None) -> World:
    """World from a floor-plan image (dark = solid), read with opencv (host function).

    The image's top row is the largest y (north up), so a plan looks in the viewer as in the file.
    path: PNG (or any format opencv reads). resolution: metres per pixel. threshold: grey level
    below which a pixel is solid. Raises FileNotFoundError / ValueError naming the file when it is
    missing, unreadable or empty.
    """
    import cv2

    p = os.fspath(path)
    if not os.path.exists(p):
        raise FileNotFoundError(f"floor plan not found: {p}")
    if os.path.getsize(p) == 0:
        raise ValueError(f"floor plan is an empty file: {p}")
    img = cv2.imread(p, cv2.IMREAD_GRAYSCALE)
    if img is None:
        raise ValueError(f"floor plan could not be read as an image: {p}")
    if img.size == 0:
        raise ValueError(f"floor plan image has no pixels: {p}")
    occ = img[::-1] < threshold
    hts = np.where(occ, wall_height, 0.0)
    return from_grid(occ, resolution=resolution, heights=hts, max_boxes=max_boxes)
