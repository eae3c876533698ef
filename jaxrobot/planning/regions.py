"""Regions of (x, y, theta) and their navigation graph (RL-IAC, Craye et al. 2016, Sec. III-B/D, IV-B).

A region is a set of robot poses: a *base* (a patch of reachable floor) times an orientation bin.
Bases are either grid cells of `cell_size` metres (`grid_regions`; a cell cut by a wall gives one
base per connected piece of its floor) or named rooms / areas (`room_regions`); orientation bin k covers theta in [-pi + k w, -pi + (k + 1) w), w = 2 pi / n.

Moves (the paper's M = {up, down, left, right, stay}, plus two turns): action slots

    0 stay  - a new random pose in the same region;
    1 up    - the neighbouring base towards +y, same orientation bin;
    2 down  - towards -y;   3 left - towards -x;   4 right - towards +x;
    5 ccw   - same base, orientation bin k + 1 (mod n);   6 cw - bin k - 1 (only when n > 1);
    7 learn - grab a frame here and update the learner (`LEARN`).

Two bases are neighbours when some reachable floor cell of one touches (4-connected) a reachable
floor cell of the other, so walls separate them and doors join them. Each neighbour goes to the
up / down / left / right slot closest to the direction between the two centroids (greedy, best
angular match first; a base with more than four neighbours is an error: use smaller rooms/cells).

Times (seconds): a translation costs |centroid_a - centroid_b| / speed (Euclidean, the paper's
choice) or the wavefront path length between the centroids / speed (`distance="wavefront"`);
stay costs the mean distance between two random poses of the region / speed; a turn costs
(2 pi / n) / turn_speed; learn costs `learn_time` (1 s in the paper).

Reachable floor: the cells whose centre keeps `robot_radius` from every obstacle (`inflate` of
`obstacle_grid`), largest 4-connected component. Floor cells of dropped grid cells and doorway
cells outside every room join the nearest base through the free space (geodesic, breadth-first),
so the graph stays connected. Everything here runs on the host (numpy) once per world; the
result is a `Regions` pytree padded to `max_regions` for use inside `jit` / `vmap`.
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Any
import math

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from .._geometry import world_to_cell, wrap_angle
from ..worlds.generators import Office
from .wavefront import inflate, obstacle_grid, path_length, point_mask, wavefront

__all__ = ["MOVES", "NUM_MOVES", "LEARN", "NUM_ACTIONS", "OFFICE_AREAS", "Regions", "grid_regions",
           "room_regions", "graph_regions", "area_bases", "office_regions", "sample_pose", "region_of"]

MOVES = ("stay", "up", "down", "left", "right", "ccw", "cw")
NUM_MOVES = len(MOVES)
LEARN = NUM_MOVES  # action index of `learn`
NUM_ACTIONS = NUM_MOVES + 1
_DIRS = {1: (0.0, 1.0), 2: (0.0, -1.0), 3: (-1.0, 0.0), 4: (1.0, 0.0)}  # slot -> unit direction (x, y)

# the four areas of the RL-IAC building (Fig. 6) as groups of `Office.REGIONS` rooms
OFFICE_AREAS = {"lab": ("lab",), "office": ("office1", "office2"), "corridor": ("corridor",), "hall": ("hall",)}


@struct.dataclass
class Regions:
    """A navigation graph of R regions (padded to a fixed R; padding has `valid` False).

    centroid (R, 2) metres; theta (R,) bin centre and theta_half (R,) bin half-width, radians;
    base (R,) int32 base id, orient (R,) int32 orientation bin, area (R,) int32 index into
    `area_names` (-1 for padding); nbr (R, NUM_MOVES) int32 region reached by each move slot (-1:
    not available); move_time (R, NUM_MOVES) float32 seconds (0 where unavailable); path_time (R, R)
    float32 fastest travel time in seconds over the graph (inf when unreachable); first_move (R, R)
    int32 move slot of the first hop of that fastest path (0 = stay when the goal is the current
    region); samples (R, P, 2) metres: reachable floor points of each region (poses are drawn from
    them); cell_map (H, W) int32 base id of every floor cell of the world grid (-1: not reachable).
    Static: area_names, learn_time (s), num_regions (real count), num_orientations, cell_res (m).
    """
    if TYPE_CHECKING:  # flax's struct.dataclass adds `replace` at runtime
        def replace(self, **changes: Any) -> Regions: ...

    centroid: jax.Array
    theta: jax.Array
    theta_half: jax.Array
    base: jax.Array
    orient: jax.Array
    area: jax.Array
    nbr: jax.Array
    move_time: jax.Array
    path_time: jax.Array
    first_move: jax.Array
    samples: jax.Array
    valid: jax.Array
    cell_map: jax.Array
    area_names: tuple = struct.field(pytree_node=False, default=())
    learn_time: float = struct.field(pytree_node=False, default=1.0)
    num_regions: int = struct.field(pytree_node=False, default=0)
    num_orientations: int = struct.field(pytree_node=False, default=1)
    cell_res: float = struct.field(pytree_node=False, default=0.05)

    @property
    def max_regions(self) -> int:
        return int(self.valid.shape[-1])

    def action_mask(self) -> jax.Array:
        """(R, NUM_ACTIONS) bool: the moves available in each region, and learn (valid regions)."""
        return jnp.concatenate([self.nbr >= 0, self.valid[:, None]], axis=1)

    def action_time(self) -> jax.Array:
        """(R, NUM_ACTIONS) float32 seconds of every action (learn: `learn_time`)."""
        return jnp.concatenate([self.move_time, jnp.full(self.valid.shape + (1,), self.learn_time, jnp.float32)], 1)

    def next_region(self) -> jax.Array:
        """(R, NUM_ACTIONS) int32 region after each action (learn keeps the region; -1 unavailable)."""
        r = jnp.arange(self.valid.shape[0], dtype=jnp.int32)
        return jnp.concatenate([self.nbr, jnp.where(self.valid, r, -1)[:, None]], axis=1)


# ------------------------------------------------------------------------------------------------
# host helpers

def _reachable(world, robot_radius: float) -> np.ndarray:
    """(H, W) bool: floor cells a robot centre can occupy, largest 4-connected component."""
    import cv2

    free = ~np.asarray(inflate(obstacle_grid(world), world.resolution, robot_radius))
    n, lab = cv2.connectedComponents(free.astype(np.uint8), connectivity=4)
    if n < 2:
        raise ValueError("regions: the world has no floor a robot of this radius can reach")
    big = 1 + int(np.argmax(np.bincount(lab.ravel())[1:]))
    return lab == big


def _propagate(labels: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Labels (>= 0) spread breadth-first through `mask` cells that have none (-1); 4-connected.
    Ties go to the neighbour checked first (left, right, below, above)."""
    lab = labels.copy()
    while True:
        todo = mask & (lab < 0)
        if not todo.any():
            return lab
        new = lab.copy()
        for di, dj in ((0, -1), (0, 1), (-1, 0), (1, 0)):
            src = np.full_like(lab, -1)
            h, w = lab.shape
            si = slice(max(di, 0), h + min(di, 0)), slice(max(dj, 0), w + min(dj, 0))
            di_ = slice(max(-di, 0), h + min(-di, 0)), slice(max(-dj, 0), w + min(-dj, 0))
            src[di_] = lab[si]
            take = todo & (new < 0) & (src >= 0)
            new[take] = src[take]
        if (new == lab).all():  # the rest cannot be reached from any label
            return lab
        lab = new


def _rect_labels(shape, res: float, rects) -> np.ndarray:
    """(H, W) int32: index of the first rect (x0, y0, x1, y1) metres containing each cell centre, -1 if none."""
    h, w = shape
    x = (np.arange(w) + 0.5) * res
    y = (np.arange(h) + 0.5) * res
    out = np.full((h, w), -1, np.int32)
    for k, (x0, y0, x1, y1) in reversed(list(enumerate(rects))):
        m = (y[:, None] >= y0) & (y[:, None] <= y1) & (x[None, :] >= x0) & (x[None, :] <= x1)
        out[m] = k
    return out


def _split_cells(cell: np.ndarray, reach: np.ndarray) -> np.ndarray:
    """Cell ids renumbered so that each id is one 4-connected piece of reachable floor inside its grid
    cell (a wall through a cell splits it in two). Ids of unreachable cells are arbitrary."""
    import cv2

    out = np.zeros_like(cell)
    nxt = 0
    for c in np.unique(cell):
        m = (cell == c) & reach
        if not m.any():
            out[cell == c] = nxt
            nxt += 1
            continue
        n, lab = cv2.connectedComponents(m.astype(np.uint8), connectivity=4)
        out[cell == c] = nxt
        out[m] = nxt + lab[m] - 1
        nxt += n - 1
    return out


def _check_common(num_orientations, speed, turn_speed, learn_time, distance, num_samples):
    if isinstance(num_orientations, bool) or not isinstance(num_orientations, (int, np.integer)) or num_orientations < 1:
        raise ValueError(f"regions: num_orientations must be an integer >= 1, got {num_orientations!r}")
    for name, v in (("speed", speed), ("turn_speed", turn_speed), ("learn_time", learn_time)):
        if not (isinstance(v, (int, float)) and v > 0 and math.isfinite(v)):
            raise ValueError(f"regions: {name} must be a finite number > 0, got {v!r}")
    if distance not in ("euclidean", "wavefront"):
        raise ValueError(f"regions: distance must be 'euclidean' or 'wavefront', got {distance!r}")
    if int(num_samples) < 1:
        raise ValueError(f"regions: num_samples must be >= 1, got {num_samples}")


def _build(world, base_map: np.ndarray, reach: np.ndarray, *, num_orientations: int, area_map, area_names,
           speed: float, turn_speed: float, learn_time: float, distance: str, num_samples: int,
           max_regions, seed: int) -> Regions:
    """Regions from a (H, W) base-id map (-1 = none) of reachable cells."""
    res = world.resolution
    nb = int(base_map.max()) + 1
    h, w = base_map.shape
    ii, jj = np.nonzero(base_map >= 0)
    ids = base_map[ii, jj]
    xs, ys = (jj + 0.5) * res, (ii + 0.5) * res
    counts = np.bincount(ids, minlength=nb)
    if (counts == 0).any():
        raise ValueError(f"regions: bases {np.flatnonzero(counts == 0).tolist()} have no reachable floor")
    cent = np.stack([np.bincount(ids, xs, nb), np.bincount(ids, ys, nb)], 1) / counts[:, None]
    rng = np.random.default_rng(seed)
    samples = np.zeros((nb, num_samples, 2), np.float64)
    stay = np.zeros(nb)
    for b in range(nb):
        k = np.flatnonzero(ids == b)
        pick = rng.choice(k, num_samples, replace=len(k) < num_samples)
        samples[b] = np.stack([xs[pick], ys[pick]], 1)
        d = np.hypot(samples[b][:, None, 0] - samples[b][None, :, 0], samples[b][:, None, 1] - samples[b][None, :, 1])
        stay[b] = d.sum() / max(num_samples * (num_samples - 1), 1)
    # neighbouring bases: 4-adjacent reachable cells with different base ids
    pairs = set()
    for ba, bb in ((base_map[:, :-1], base_map[:, 1:]), (base_map[:-1, :], base_map[1:, :])):
        m = (ba >= 0) & (bb >= 0) & (ba != bb)
        for p, q in zip(ba[m].tolist(), bb[m].tolist()):
            pairs.add((min(p, q), max(p, q)))
    nbrs: dict[int, list[int]] = {b: [] for b in range(nb)}
    for p, q in sorted(pairs):
        nbrs[p].append(q)
        nbrs[q].append(p)
    slot = np.full((nb, 4), -1, np.int64)  # slots 1..4 -> base
    for b in range(nb):
        if len(nbrs[b]) > 4:
            raise ValueError(f"regions: base {b} at {cent[b].round(2).tolist()} m has {len(nbrs[b])} neighbours "
                             "(at most 4: up/down/left/right); use smaller rooms or another cell size")
        cand = []
        for q in nbrs[b]:
            d = cent[q] - cent[b]
            ang = math.atan2(d[1], d[0])
            for s, (ux, uy) in _DIRS.items():
                dev = abs(wrap_angle(ang - math.atan2(uy, ux)))
                cand.append((dev, s, q))
        used_s, used_q = set(), set()
        for dev, s, q in sorted(cand):
            if s not in used_s and q not in used_q:
                slot[b, s - 1] = q
                used_s.add(s)
                used_q.add(q)
    # translation distances
    if distance == "euclidean":
        def dist(a, b):
            return float(np.hypot(*(cent[a] - cent[b])))
    else:
        # goal: the reachable cell nearest to each centroid
        goal_list = []
        for b in range(nb):
            k = np.flatnonzero(ids == b)
            j = k[np.argmin(np.hypot(xs[k] - cent[b, 0], ys[k] - cent[b, 1]))]
            goal_list.append((xs[j], ys[j]))
        goals = np.asarray(goal_list, np.float32)
        free = jnp.asarray(reach)
        fields = jax.jit(jax.vmap(lambda g: wavefront(free, point_mask((h, w), res, g), res)))(jnp.asarray(goals))
        plen = np.asarray(jax.jit(jax.vmap(lambda f: jax.vmap(lambda g: path_length(f, g, res))(jnp.asarray(goals))))(fields))

        def dist(a, b):
            return float(0.5 * (plen[a, b] + plen[b, a]))
    # regions = bases x orientation bins
    n_o = int(num_orientations)
    nr = nb * n_o
    mr = nr if max_regions is None else int(max_regions)
    if mr < nr:
        raise ValueError(f"regions: {nr} regions ({nb} bases x {n_o} orientations) exceed max_regions={mr}")
    wbin = 2 * math.pi / n_o
    rid = lambda b, o: b * n_o + o  # noqa: E731
    nbr = np.full((mr, NUM_MOVES), -1, np.int64)
    mt = np.zeros((mr, NUM_MOVES), np.float64)
    for b in range(nb):
        for o in range(n_o):
            r = rid(b, o)
            nbr[r, 0], mt[r, 0] = r, stay[b] / speed
            for s in range(4):
                q = slot[b, s]
                if q >= 0:
                    nbr[r, 1 + s], mt[r, 1 + s] = rid(q, o), dist(b, q) / speed
            if n_o > 1:
                nbr[r, 5], mt[r, 5] = rid(b, (o + 1) % n_o), wbin / turn_speed
                nbr[r, 6], mt[r, 6] = rid(b, (o - 1) % n_o), wbin / turn_speed
    for r in range(nr, mr):
        nbr[r, 0] = r  # padding: only "stay", never reached from a real region
    # fastest paths (Floyd-Warshall on the move times, first hop tracked)
    inf = np.inf
    pt = np.full((mr, mr), inf)
    fm = np.zeros((mr, mr), np.int64)
    for r in range(mr):
        for s in range(1, NUM_MOVES):
            q = nbr[r, s]
            if q >= 0 and q != r and mt[r, s] < pt[r, q]:
                pt[r, q], fm[r, q] = mt[r, s], s
        pt[r, r], fm[r, r] = 0.0, 0
    for kk in range(mr):
        via = pt[:, kk:kk + 1] + pt[kk:kk + 1, :]
        better = via < pt - 1e-12
        pt = np.where(better, via, pt)
        fm = np.where(better, fm[:, kk:kk + 1], fm)
    # areas
    area = np.full(mr, -1, np.int64)
    if area_map is not None:
        for b in range(nb):
            a = area_map[base_map == b]
            a = a[a >= 0]
            v = int(np.bincount(a).argmax()) if len(a) else -1
            for o in range(n_o):
                area[rid(b, o)] = v
    base = np.full(mr, -1, np.int64)
    orient = np.zeros(mr, np.int64)
    theta = np.zeros(mr)
    cen = np.zeros((mr, 2))
    smp = np.zeros((mr, num_samples, 2))
    for b in range(nb):
        for o in range(n_o):
            r = rid(b, o)
            base[r], orient[r] = b, o
            theta[r] = -math.pi + (o + 0.5) * wbin
            cen[r], smp[r] = cent[b], samples[b]
    valid = np.arange(mr) < nr
    f32, i32 = jnp.float32, jnp.int32
    return Regions(centroid=jnp.asarray(cen, f32), theta=jnp.asarray(theta, f32),
                   theta_half=jnp.full((mr,), 0.5 * wbin, f32), base=jnp.asarray(base, i32),
                   orient=jnp.asarray(orient, i32), area=jnp.asarray(area, i32), nbr=jnp.asarray(nbr, i32),
                   move_time=jnp.asarray(mt, f32), path_time=jnp.asarray(pt, f32), first_move=jnp.asarray(fm, i32),
                   samples=jnp.asarray(smp, f32), valid=jnp.asarray(valid), cell_map=jnp.asarray(base_map, i32),
                   area_names=tuple(area_names), learn_time=float(learn_time), num_regions=nr,
                   num_orientations=n_o, cell_res=float(res))


def _area_map(shape, res, reach, areas):
    """(H, W) int32 area index of every reachable cell (rect containment, then geodesic) and the names."""
    if areas is None:
        return None, ()
    names = list(areas)
    rects, owner = [], []
    for k, n in enumerate(names):
        rs = areas[n]
        rs = [rs] if len(rs) == 4 and all(isinstance(v, (int, float)) for v in rs) else list(rs)
        for r in rs:
            rects.append(tuple(float(v) for v in r))
            owner.append(k)
    lab = _rect_labels(shape, res, rects)
    lab = np.where(lab >= 0, np.asarray(owner)[np.maximum(lab, 0)], -1)
    lab = np.where(reach, lab, -1)
    return _propagate(lab, reach), tuple(names)


def grid_regions(world, cell_size: float = 2.0, num_orientations: int = 4, *, min_free_fraction: float = 0.2,
                 robot_radius: float = 0.15, areas: dict | None = None, speed: float = 0.3,
                 turn_speed: float = 0.5, learn_time: float = 1.0, distance: str = "euclidean",
                 num_samples: int = 64, max_regions: int | None = None, seed: int = 0) -> Regions:
    """Regions from square grid cells of `cell_size` metres x `num_orientations` heading bins (host).

    world: an unbatched `World`. Each 4-connected piece of reachable floor inside a cell (a wall may
    cut a cell) is a candidate base, kept when it covers at least `min_free_fraction` of the cell; floor of dropped cells joins the nearest kept cell (geodesic).
    areas: optional {name: rect or list of rects (x0, y0, x1, y1) metres}; each region gets the area
    covering most of its floor (`Regions.area`, names in `area_names`). speed: m/s; turn_speed: rad/s;
    learn_time: s; distance: "euclidean" (centroid to centroid) or "wavefront" (path length);
    num_samples: reachable points stored per region; max_regions: pad to this many (default: exact).
    Returns a `Regions` (see the module docstring for moves and times).
    """
    _check_common(num_orientations, speed, turn_speed, learn_time, distance, num_samples)
    if not (isinstance(cell_size, (int, float)) and cell_size > 0):
        raise ValueError(f"grid_regions: cell_size must be > 0 metres, got {cell_size!r}")
    if not 0 <= min_free_fraction <= 1:
        raise ValueError(f"grid_regions: min_free_fraction must be in [0, 1], got {min_free_fraction}")
    res = world.resolution
    reach = _reachable(world, robot_radius)
    h, w = reach.shape
    ci = np.floor((np.arange(h) + 0.5) * res / cell_size).astype(np.int64)
    cj = np.floor((np.arange(w) + 0.5) * res / cell_size).astype(np.int64)
    ncj = int(cj.max()) + 1
    cell = ci[:, None] * ncj + cj[None, :]
    cell = _split_cells(cell, reach)
    cnt = np.bincount(cell[reach], minlength=int(cell.max()) + 1)
    keep = cnt * res * res >= min_free_fraction * cell_size * cell_size
    keep &= cnt > 0
    if not keep.any():
        raise ValueError(f"grid_regions: no {cell_size} m cell has {min_free_fraction:.0%} reachable floor")
    new_id = np.cumsum(keep) - 1
    base_map = np.where(reach & keep[cell], new_id[cell], -1)
    base_map = _propagate(base_map, reach)
    amap, names = _area_map((h, w), res, reach, areas)
    return _build(world, base_map, reach, num_orientations=num_orientations, area_map=amap, area_names=names,
                  speed=speed, turn_speed=turn_speed, learn_time=learn_time, distance=distance,
                  num_samples=num_samples, max_regions=max_regions, seed=seed)


def room_regions(world, rooms: dict, num_orientations: int = 1, *, robot_radius: float = 0.15,
                 areas: dict | None = None, speed: float = 0.3, turn_speed: float = 0.5, learn_time: float = 1.0,
                 distance: str = "euclidean", num_samples: int = 64, max_regions: int | None = None,
                 seed: int = 0) -> Regions:
    """Regions from named rooms x `num_orientations` heading bins (host).

    rooms: {name: (x0, y0, x1, y1) metres} (e.g. `Office.REGIONS`); base b is the b-th room. Doorway
    floor outside every room joins the nearest room (geodesic). areas, speed, ...: as `grid_regions`
    (areas default to the rooms themselves).
    """
    _check_common(num_orientations, speed, turn_speed, learn_time, distance, num_samples)
    if not rooms:
        raise ValueError("room_regions: need at least one room")
    res = world.resolution
    reach = _reachable(world, robot_radius)
    lab = np.where(reach, _rect_labels(reach.shape, res, list(rooms.values())), -1)
    missing = [n for k, n in enumerate(rooms) if not (lab == k).any()]
    if missing:
        raise ValueError(f"room_regions: rooms {missing} contain no reachable floor")
    base_map = _propagate(lab, reach)
    amap, names = _area_map(reach.shape, res, reach, areas if areas is not None else dict(rooms))
    return _build(world, base_map, reach, num_orientations=num_orientations, area_map=amap, area_names=names,
                  speed=speed, turn_speed=turn_speed, learn_time=learn_time, distance=distance,
                  num_samples=num_samples, max_regions=max_regions, seed=seed)


def area_bases(reach: np.ndarray, amap: np.ndarray, num_areas: int, per_area: int, res: float,
               iters: int = 25) -> np.ndarray:
    """(H, W) int32 base id of every reachable cell: `per_area` bases in each of `num_areas` areas,
    roughly equally spaced (host, deterministic).

    reach: (H, W) bool reachable floor; amap: (H, W) int32 area of every reachable cell (-1 none);
    res: metres per cell. In each area, Lloyd's k-means (`iters` rounds, farthest-point start from
    the cell nearest the area's mean) on the reachable cells' centres (metres) gives `per_area`
    centres; the seed of a base is the area's reachable cell nearest its centre, and every cell of
    the area joins the seed it reaches first through the area's floor (4-connected breadth-first:
    a geodesic Voronoi partition, so walls split bases). Base ids: area a's bases are
    a * per_area .. (a + 1) * per_area - 1. Floor of no area joins the nearest base (geodesic)."""
    h, w = reach.shape
    out = np.full((h, w), -1, np.int32)
    for a in range(num_areas):
        m = reach & (amap == a)
        ii, jj = np.nonzero(m)
        if len(ii) < per_area:
            raise ValueError(f"area_bases: area {a} has {len(ii)} reachable cells, fewer than {per_area} bases")
        pts = np.stack([(jj + 0.5) * res, (ii + 0.5) * res], 1)
        first = int(np.argmin(((pts - pts.mean(0)) ** 2).sum(1)))
        picked = [pts[first]]
        d = ((pts - picked[0]) ** 2).sum(1)
        for _ in range(per_area - 1):
            k = int(np.argmax(d))
            picked.append(pts[k])
            d = np.minimum(d, ((pts - pts[k]) ** 2).sum(1))
        cen = np.asarray(picked)
        for _ in range(iters):
            lab = np.argmin(((pts[:, None] - cen[None]) ** 2).sum(-1), 1)
            cen = np.asarray([pts[lab == k].mean(0) if (lab == k).any() else cen[k] for k in range(per_area)])
        seeds = np.full((h, w), -1, np.int32)
        for k in range(per_area):
            s = int(np.argmin(((pts - cen[k]) ** 2).sum(1)))
            seeds[ii[s], jj[s]] = a * per_area + k
        grown = _propagate(seeds, m)
        out[m] = grown[m]
    return _propagate(out, reach)


def graph_regions(world, areas: dict, bases_per_area: int = 4, num_orientations: int = 2, *,
                  robot_radius: float = 0.15, speed: float = 0.3, turn_speed: float = 0.5, learn_time: float = 1.0,
                  distance: str = "euclidean", num_samples: int = 64, max_regions: int | None = None,
                  seed: int = 0) -> Regions:
    """Regions of a hand-style navigation graph: `bases_per_area` bases in every area, roughly equally
    spaced within it (`area_bases`), x `num_orientations` heading bins (host).

    areas: {name: rect or list of rects (x0, y0, x1, y1) metres} (every area gets the same number of
    bases, so the share of regions per area is 1 / len(areas)); speed, ...: as `grid_regions`.
    Returns a `Regions` with len(areas) * bases_per_area * num_orientations regions.
    """
    _check_common(num_orientations, speed, turn_speed, learn_time, distance, num_samples)
    if isinstance(bases_per_area, bool) or not isinstance(bases_per_area, (int, np.integer)) or bases_per_area < 1:
        raise ValueError(f"graph_regions: bases_per_area must be an integer >= 1, got {bases_per_area!r}")
    if not areas:
        raise ValueError("graph_regions: need at least one area")
    res = world.resolution
    reach = _reachable(world, robot_radius)
    amap, names = _area_map(reach.shape, res, reach, areas)
    base_map = area_bases(reach, amap, len(names), int(bases_per_area), res)
    return _build(world, base_map, reach, num_orientations=num_orientations, area_map=amap, area_names=names,
                  speed=speed, turn_speed=turn_speed, learn_time=learn_time, distance=distance,
                  num_samples=num_samples, max_regions=max_regions, seed=seed)


def office_regions(world, kind: str = "grid", **kw) -> Regions:
    """Regions of the `Office` world with the paper's four areas (lab, office = office1 + office2,
    corridor, hall). kind "grid": `grid_regions(world, **kw)`; "rooms": `room_regions` over
    `Office.REGIONS` (corridor, lab, office1, office2, hall); "graph": `graph_regions(world, areas,
    **kw)` (a few bases per area, the paper's Fig. 2 style)."""
    areas = {a: [Office.REGIONS[r] for r in rs] for a, rs in OFFICE_AREAS.items()}
    if kind == "grid":
        return grid_regions(world, areas=areas, **kw)
    if kind == "rooms":
        return room_regions(world, dict(Office.REGIONS), areas=areas, **kw)
    if kind == "graph":
        return graph_regions(world, areas, **kw)
    raise ValueError(f"office_regions: kind must be 'grid', 'rooms' or 'graph', got {kind!r}")


# ------------------------------------------------------------------------------------------------
# jittable helpers

def sample_pose(regions: Regions, region, key) -> jax.Array:
    """A random pose (3,) (x, y, theta) metres / radians in `region` (() int, traced ok): a stored
    floor point of the region and a heading uniform in its orientation bin. Jittable, vmappable."""
    k1, k2 = jax.random.split(key)
    p = regions.samples.shape[1]
    i = jax.random.randint(k1, (), 0, p)
    xy = regions.samples[region, i]
    th = regions.theta[region] + jax.random.uniform(k2, (), minval=-1.0, maxval=1.0) * regions.theta_half[region]
    return jnp.concatenate([xy, th[None]])


def region_of(regions: Regions, pose) -> jax.Array:
    """Region index (...) int32 of poses (..., 3): the base of the floor cell under (x, y) and the
    orientation bin of theta; -1 off the reachable floor. Jittable."""
    pose = jnp.asarray(pose, jnp.float32)
    h, w = regions.cell_map.shape
    res = regions.cell_res
    i, j = world_to_cell(pose[..., :2], res)
    inside = (i >= 0) & (i < h) & (j >= 0) & (j < w)
    b = jnp.where(inside, regions.cell_map[jnp.clip(i, 0, h - 1), jnp.clip(j, 0, w - 1)], -1)
    n = regions.num_orientations
    o = jnp.floor((pose[..., 2] + jnp.pi) / (2 * jnp.pi / n)).astype(jnp.int32) % n
    return jnp.where(b >= 0, b * n + o, -1)
