"""Log-odds occupancy grids updated from lidar scans: a soft (differentiable) and a hard form, each
computed by a dense per-cell formulation or an exact beam traversal (the reference).

Grid convention (the world's): cell (i, j) covers x in [j*res, (j+1)*res], y in [i*res, (i+1)*res]
(metres), row i grows with y. A cell's log-odds is 0 (probability 0.5) until a beam touches it.

Both formulations evaluate the same function on the same (cell, beam) pairs and differ only in how
the pairs are enumerated. Per pair, with [t_in, t_out] the beam line's chord through the cell
(slab test, cell units from the lidar), a beam of range r (r >= max_range: no hit) gives an
occupied weight o and a free strength s, both in [0, 1]:
  hard: o = 1 on the cell holding the point `HIT_OFFSET` (1 mm) past the hit, s = 1 on every cell
        whose segment before the hit is longer than 1e-4 cells (a beam without a hit frees up to
        max_range).
  soft: o = S(q), q the share of the occupied segment [r, r + kappa] past the hit inside the
        chord, kappa = 1 mm + min(softness, res / 2), S(q) = q^2 (3 - 2 q): occupied evidence lies
        on the beam's own line just past the hit, in at most the cells that line crosses within one
        cell of the hit; s = g(pen) S((r - t_in) / softness) S(t_out / softness), pen the line's
        penetration of the cell perpendicular to it over 0.2 softness (it grows at unit rate with
        the line's offset whatever the incidence), g(x) = x (2 - x) on [0, 1]: free evidence fades
        in as the line cuts into the cell and out as the cell's entry nears the hit (or its exit
        the origin). S is flat at 0 and 1, so a hit on a cell boundary (grid-aligned walls) is not a
        kink of o or s.
Per scan and cell, the beams combine smoothly (probabilistic or): W = 1 - prod(1 - o),
S = 1 - prod(1 - s), and the increment is W l_occ + (1 - W) S l_free (hard: a hit cell l_occ, a
crossed cell l_free). Every piece is continuous and piecewise C1 in the pose and every range; cells no
beam line crosses within [0, r + kappa] get exactly 0; as softness -> 0 the soft form tends to the
hard one. Log-odds are clamped to [l_min, l_max] and stored as float32 (default), bfloat16 or int8
fixed point (`init(dtype=)`).

Dense ('dense'): every cell of a window bounded by the scan (a static size from the beam layout and
max_range) finds the K beams that can cross it from its centre's pseudo-angle (no arctan: a per-scan
table maps each of `bearing_bins(layout)` pseudo-angle bins to its first candidate beam), and tests them.
Nested near patches around the robot, where a cell subtends a wider angle, test more beams (the
innermost every beam); `dense_plan` picks them at trace time. Each patch is pasted into the one
outside it by a select (elementwise under vmap); the largest is written over the window at the grid
update (under vmap, a scatter of its cells only).
Exact ('exact'): for each beam, the cell of its origin plus the cell entered at each crossing of a
vertical and of a horizontal grid line (closed form; `1 + ceil(sqrt(2) * reach / res) + 4`
candidates per beam), combined per cell by a sort or by scatters into a temporary buffer.
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Any, cast
import functools
import math

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

HIT_OFFSET = 1e-3  # metres past the hit: the hard form's occupied cell holds this point
LOG_ODDS_DTYPES = ("float32", "bfloat16", "int8")
_TOL = 1e-4  # cells: segments shorter than this count as not crossed (hard form, exploration)
_MIN_SOFT = 1e-6  # metres: softness is floored at this
_PEN = 0.5  # soft free evidence fades in over a line penetration of this many softness units
_KAPPA = 0.85  # soft: the occupied segment past a hit is this many softness units long (at most 0.85 cell)
_GAP = 0.1  # soft: free evidence ends, occupied evidence starts, this many softness units from the hit
_EPS_DIR = 1e-6  # direction components smaller than this are treated as this (finite slab inverses)
_BIG = 1e30  # cells: "never" along a beam
_MARGIN = 2e-4  # radians of slack in the candidate-beam search (float32 rounding)


@struct.dataclass
class OccupancyGrid:
    """A log-odds occupancy grid (H, W) with static resolution, sensor-model constants and storage
    dtype ('float32', 'bfloat16' or 'int8': fixed point of `scale` log-odds per unit)."""
    if TYPE_CHECKING:  # flax's struct.dataclass adds `replace` at runtime
        def replace(self, **changes: Any) -> OccupancyGrid: ...

    log_odds: jax.Array  # (H, W) stored log-odds (see `log_odds_value`), 0 = unknown
    resolution: float = struct.field(pytree_node=False, default=0.05)  # metres per cell
    l_free: float = struct.field(pytree_node=False, default=-0.4)  # log-odds added to a crossed cell
    l_occ: float = struct.field(pytree_node=False, default=0.85)  # log-odds added to a hit cell
    l_min: float = struct.field(pytree_node=False, default=-4.0)
    l_max: float = struct.field(pytree_node=False, default=4.0)
    dtype: str = struct.field(pytree_node=False, default="float32")

    @property
    def shape(self) -> tuple[int, int]:
        return cast(tuple[int, int], self.log_odds.shape[-2:])

    @property
    def scale(self) -> float:
        """Log-odds per stored unit (int8: the clamp range over 127; 1 for float storage)."""
        return max(-self.l_min, self.l_max) / 127.0 if self.dtype == "int8" else 1.0


def init(shape, resolution: float, *, l_free: float = -0.4, l_occ: float = 0.85, l_min: float = -4.0,
         l_max: float = 4.0, dtype: str = "float32") -> OccupancyGrid:
    """An all-unknown (log-odds 0, probability 0.5) grid of `shape` (H, W) cells of `resolution` metres.

    l_free < 0 < l_occ: log-odds increments of a crossed / hit cell; l_min < 0 < l_max: clamp.
    dtype: storage of the log-odds, 'float32' (4 bytes a cell), 'bfloat16' (2) or 'int8' (1: fixed
    point, max(-l_min, l_max) / 127 log-odds per unit, rounded to nearest, saturating at the clamp).
    """
    shape = tuple(int(s) for s in shape)
    if len(shape) != 2 or min(shape) < 1:
        raise ValueError(f"mapping.init: shape must be (H, W) with H, W >= 1, got {shape}")
    if not float(resolution) > 0:
        raise ValueError(f"mapping.init: resolution must be > 0 metres, got {resolution}")
    if not (l_free < 0 < l_occ):
        raise ValueError(f"mapping.init: need l_free < 0 < l_occ, got {l_free}, {l_occ}")
    if not (l_min < 0 < l_max):
        raise ValueError(f"mapping.init: need l_min < 0 < l_max, got {l_min}, {l_max}")
    if dtype not in LOG_ODDS_DTYPES:
        raise ValueError(f"mapping.init: dtype must be one of {LOG_ODDS_DTYPES}, got {dtype!r}")
    return OccupancyGrid(log_odds=jnp.zeros(shape, _storage(dtype)), resolution=float(resolution),
                         l_free=float(l_free), l_occ=float(l_occ), l_min=float(l_min), l_max=float(l_max),
                         dtype=dtype)


def _storage(dtype: str):
    return {"float32": jnp.float32, "bfloat16": jnp.bfloat16, "int8": jnp.int8}[dtype]


def log_odds_value(grid: OccupancyGrid, stored=None) -> jax.Array:
    """(H, W) float32 log-odds of the grid (or of `stored`, an array in the grid's storage dtype)."""
    x = grid.log_odds if stored is None else stored
    if grid.dtype == "int8":
        return x.astype(jnp.float32) * jnp.float32(grid.scale)
    return x.astype(jnp.float32)


def encode_log_odds(grid: OccupancyGrid, value) -> jax.Array:
    """float32 log-odds (already clamped to [l_min, l_max]) in the grid's storage dtype (int8:
    rounded to the nearest unit, saturating at +-127)."""
    if grid.dtype == "int8":
        return jnp.clip(jnp.round(value * jnp.float32(1.0 / grid.scale)), -127, 127).astype(jnp.int8)
    return value.astype(_storage(grid.dtype))


def occupancy_probability(grid: OccupancyGrid) -> jax.Array:
    """(H, W) float32 occupancy probability in [0, 1] (sigmoid of the log-odds); exactly 0.5 unknown."""
    return jax.nn.sigmoid(log_odds_value(grid))


def range_and_bound(max_range, who: str, shape, res: float):
    """(max_range as given (float or traced scalar), static candidate reach in cells). A traced
    max_range works too: the candidate list then spans the grid's diagonal (+2 cells), which covers
    every beam that starts inside the grid."""
    if isinstance(max_range, jax.core.Tracer) or not np.isscalar(max_range) and not np.ndim(max_range) == 0:
        diag = math.hypot(shape[0], shape[1]) + 2.0
        return jnp.asarray(max_range, jnp.float32), diag
    m = float(max_range)
    if not m > 0 or not math.isfinite(m):
        raise ValueError(f"{who}: max_range must be a finite number > 0 metres, got {max_range}")
    return m, m / res


def check_scan(pose, ranges, angles, who: str):
    """(pose (3,), ranges (N,), angles (N,)) as float32 arrays; ValueError naming `who` on a wrong shape."""
    pose = jnp.asarray(pose, jnp.float32)
    ranges = jnp.asarray(ranges, jnp.float32)
    angles = jnp.asarray(angles, jnp.float32)
    if pose.shape != (3,):
        raise ValueError(f"{who}: pose must be (3,) (x, y, theta), got shape {pose.shape} (vmap for batches)")
    if ranges.ndim != 1 or angles.shape != ranges.shape:
        raise ValueError(f"{who}: ranges and angles must both be (N,), got {ranges.shape} and {angles.shape}")
    return pose, ranges, angles


def num_candidates(reach_cells: float) -> int:
    """Static number of traversal candidates per beam for a reach of `reach_cells` cells."""
    return 1 + int(math.ceil(math.sqrt(2.0) * reach_cells)) + 4


def _traverse(u, v, dx, dy, reach, ncand: int, h: int, w: int):
    """Exact grid traversal of beams from (u, v) (cell units, scalars) along unit (dx, dy) (N,) up to
    `reach` (N,) cells. Returns flat index (N, C) int32 (h*w where invalid / outside the grid), entry
    and exit distances t_in, t_out (N, C) in cells (t_out >= t_in), valid (N, C) bool and the cells'
    (row, column) (N, C) float."""
    dx = dx[:, None]
    dy = dy[:, None]
    reach = reach[:, None]
    px = dx >= 0
    py = dy >= 0
    adx = jnp.maximum(jnp.abs(dx), 1e-12)
    ady = jnp.maximum(jnp.abs(dy), 1e-12)
    j0 = jnp.where(px, jnp.floor(u), jnp.ceil(u) - 1.0)  # start cell: holds origin + epsilon * d
    i0 = jnp.where(py, jnp.floor(v), jnp.ceil(v) - 1.0)
    tx0 = jnp.minimum(jnp.where(px, j0 + 1.0 - u, u - j0) / adx, 1e12)  # first vertical line
    ty0 = jnp.minimum(jnp.where(py, i0 + 1.0 - v, v - i0) / ady, 1e12)
    sx = jnp.minimum(1.0 / adx, 1e12)
    sy = jnp.minimum(1.0 / ady, 1e12)
    # crossings strictly before `reach`, +1 slack (extra ones get empty segments)
    nx = jnp.clip(jnp.ceil((reach - tx0) * adx) + 1.0, 0.0, ncand)
    ny = jnp.clip(jnp.ceil((reach - ty0) * ady) + 1.0, 0.0, ncand)

    n = jnp.arange(ncand - 1, dtype=jnp.float32)[None, :]
    isx = n < nx
    k = jnp.where(isx, n, n - nx)
    valid = k < jnp.where(isx, nx, ny)
    k = jnp.where(valid, k, 0.0)
    t_in = jnp.minimum(jnp.where(isx, tx0 + k * sx, ty0 + k * sy), 1e9)
    # the cell just after the crossing: from a point slightly past it (robust at lattice corners)
    tp = t_in + 1e-4
    j = jnp.where(isx, jnp.where(px, j0 + 1.0 + k, j0 - 1.0 - k), jnp.floor(u + tp * dx))
    i = jnp.where(isx, jnp.floor(v + tp * dy), jnp.where(py, i0 + 1.0 + k, i0 - 1.0 - k))
    # a horizontal-line crossing that coincides with a vertical one is the same event: keep one
    xe = u + t_in * dx
    corner = jnp.abs(xe - jnp.round(xe)) < 1e-4 * jnp.maximum(adx, 1e-3)
    valid = valid & (isx | ~corner)
    # start cell first
    nb = dx.shape[0]
    j = jnp.concatenate([jnp.broadcast_to(j0, (nb, 1)), j], 1)
    i = jnp.concatenate([jnp.broadcast_to(i0, (nb, 1)), i], 1)
    t_in = jnp.concatenate([jnp.zeros((nb, 1), t_in.dtype), t_in], 1)
    valid = jnp.concatenate([jnp.ones((nb, 1), bool), valid], 1)
    t_xn = jnp.where(px, j + 1.0 - u, u - j) / adx
    t_yn = jnp.where(py, i + 1.0 - v, v - i) / ady
    t_out = jnp.maximum(jnp.minimum(jnp.minimum(t_xn, t_yn), 1e9), t_in)
    valid = valid & (t_in < reach)
    inside = (i >= 0) & (i < h) & (j >= 0) & (j < w)
    ok = valid & inside
    flat = jnp.where(ok, i.astype(jnp.int32) * w + j.astype(jnp.int32), h * w)
    return flat, t_in, t_out, ok, (i, j)


def _step1(x):
    """C1 step from 0 (x <= 0) to 1 (x >= 1): 3 x^2 - 2 x^3 on [0, 1]."""
    x = jnp.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def _check_options(mode, softness, who):
    if mode not in ("soft", "hard"):
        raise ValueError(f"{who}: mode must be 'soft' or 'hard', got {mode!r}")
    if softness is not None and not float(softness) >= 0:
        raise ValueError(f"{who}: softness must be >= 0 metres, got {softness}")


def _check_pose_value(pose, who):
    """Raise on a concrete non-finite pose (a traced one poisons the map instead, see `update`)."""
    if not isinstance(pose, jax.core.Tracer):
        p = np.asarray(pose)
        if not np.all(np.isfinite(p)):
            raise ValueError(f"{who}: pose must be finite, got {p}")


def soft_constants(resolution: float, softness: float | None = None) -> dict:
    """The soft model's static lengths in cells: softness `sc` (default one cell), the length of the
    occupied segment past a hit `kappa` (min(softness, res / 2)), the fade width `pen` (0.2 sc) and
    the gap `gap` (0.1 min(sc, 1)) by which the free evidence ends before the hit and the
    occupied segment starts after the point 1 mm past it."""
    sc = max(float(resolution if softness is None else softness), _MIN_SOFT) / resolution
    return dict(sc=sc, kappa=_KAPPA * min(sc, 1.0), pen=_PEN * sc, gap=_GAP * min(sc, 1.0))


def _soft_extra(res: float, softness) -> float:
    """Cells past the point 1 mm beyond a hit that soft occupied evidence reaches (< 1)."""
    k = soft_constants(res, softness)
    return k["gap"] + k["kappa"]


def _beam_setup(pose, ranges, angles, rmax, kind: str, softness, res: float):
    """Per-beam constants of one scan in cell units. kind: 'hard', 'soft' or 'observed' (the hard
    form's observed cells). Returns (u, v origin (cells), dx, dy (N,) direction, features: tuple of
    (N,) arrays for `_pair`, extent (N,): how far along the beam evidence can reach (cells),
    constants: dict of static floats)."""
    u = pose[0] / res
    v = pose[1] / res
    a = pose[2] + angles
    dx, dy = jnp.cos(a), jnp.sin(a)
    r = jnp.clip(jnp.where(jnp.isfinite(ranges), ranges, rmax), 0.0, rmax)
    hit = r < rmax
    rc = r / res
    rmc = jnp.asarray(rmax, jnp.float32) / res
    reach = jnp.where(hit, rc, rmc)
    off = HIT_OFFSET / res
    dxs = jnp.where(jnp.abs(dx) < _EPS_DIR, jnp.where(dx < 0, -_EPS_DIR, _EPS_DIR), dx)
    dys = jnp.where(jnp.abs(dy) < _EPS_DIR, jnp.where(dy < 0, -_EPS_DIR, _EPS_DIR), dy)
    ix, iy = 1.0 / dxs, 1.0 / dys
    hx, hy = 0.5 * jnp.abs(ix), 0.5 * jnp.abs(iy)
    consts: dict = {}
    feats: tuple
    if kind == "hard":
        th = jnp.where(hit, rc + off, _BIG)  # the hit cell holds this point
        feats = (ix, iy, hx, hy, hx - _TOL, hy - _TOL, reach - _TOL, th, th - _TOL)
        extent = jnp.where(hit, rc + off, rmc)
    elif kind == "observed":
        ext = jnp.where(hit, rc + off, rmc)
        tol = 0.5 * _TOL
        feats = (ix, iy, hx, hy, hx - tol, hy - tol, ext - tol)
        extent = ext
    else:
        k = soft_constants(res, softness)
        ipen = 1.0 / k["pen"]
        r_occ = jnp.where(hit, rc + off + k["gap"], _BIG)
        feats = (ix, iy, hx, hy, dx * ipen, dy * ipen, 0.5 * (jnp.abs(dx) + jnp.abs(dy)) * ipen,
                 jnp.where(hit, rc - k["gap"], rmc), r_occ)
        extent = jnp.where(hit, rc + off + k["gap"] + k["kappa"], rmc)
        consts = dict(ie=1.0 / k["sc"], ik=1.0 / k["kappa"])
    return u, v, dx, dy, feats, extent, consts


def _pair(kind: str, consts: dict, cx, cy, f, front: bool = False):
    """Evidence of beams on cells: cx, cy the cell centres relative to the beam origin (cells),
    f the beams' features (see `_beam_setup`), all broadcast together. hard: (o, s) bool; soft:
    (o, s) float32 in [0, 1]; observed: (observed,) bool. front: every pair's chord starts after
    the origin (t_in > 0: a cell more than one cell from the origin's, with the beam within 90 deg
    of its bearing), so the clip at t = 0 is skipped."""
    ix, iy, hx, hy = f[0], f[1], f[2], f[3]
    tmx = cx * ix
    tmy = cy * iy
    t_in = jnp.maximum(tmx - hx, tmy - hy)  # slab test: the line's chord through the cell
    if kind in ("hard", "observed"):
        t_in0 = t_in if front else jnp.maximum(t_in, 0.0)
        t_out = jnp.minimum(tmx + f[4], tmy + f[5])  # exit minus the tolerance
        crossed = jnp.minimum(t_out, f[6]) > t_in0
        if kind == "observed":
            return (crossed,)
        return (t_in <= f[7]) & (f[8] < t_out), crossed
    dxp, dyp, hp, reach, r_occ = f[4], f[5], f[6], f[7], f[8]
    ie, ik = consts["ie"], consts["ik"]
    t_out = jnp.minimum(tmx + hx, tmy + hy)
    pen = _step1(hp - jnp.abs(cx * dyp - cy * dxp))  # the line's penetration of the cell
    free = pen * _step1((reach - t_in) * ie)  # fades out as the cell's entry nears the hit
    if not front:
        free = free * _step1(t_out * ie)  # ... and as its exit nears the origin
    # the share of a C1 density on [r, r + kappa] (6 x (1 - x), zero at both ends) inside the chord
    occ = jnp.maximum(_step1((t_out - r_occ) * ik) - _step1((t_in - r_occ) * ik), 0.0)
    return occ * pen, free


def _cell_increment(kind: str, l_free: float, l_occ: float, vals, axis=-1):
    """Per-cell increment (kind 'hard' / 'soft') or observed mask ('observed') from the evidence
    of the candidate beams along `axis` (None: already one value per cell)."""
    if kind == "observed":
        (obs,) = vals
        return obs if axis is None else jnp.any(obs, axis)
    o, s = vals
    if kind == "hard":
        if axis is not None:
            o, s = jnp.any(o, axis), jnp.any(s, axis)
        return jnp.where(o, jnp.float32(l_occ), jnp.where(s, jnp.float32(l_free), jnp.float32(0.0)))
    if axis is not None:
        o = 1.0 - jnp.prod(1.0 - o, axis)
        s = 1.0 - jnp.prod(1.0 - s, axis)
    sf = s * l_free
    return sf + o * (l_occ - sf)


# ------------------------------------------------------------------------------------------------
# Dense per-cell formulation over a window bounded by the scan.

def angle_layout(angles):
    """Static description of a beam layout from concrete angles (N,) radians, or None for traced
    angles: dict(n, order (sorting by angle mod 2 pi), sorted, min_gap (smallest circular gap,
    radians), uniform ((a0, step) when the angles rise by a constant step, else None), key (bytes))."""
    if isinstance(angles, jax.core.Tracer):
        return None
    try:
        a = np.asarray(angles, np.float64).reshape(-1)
    except Exception:  # noqa: BLE001 (any non-concrete value)
        return None
    n = a.size
    wrapped = np.mod(a, 2 * np.pi)
    order = np.argsort(wrapped, kind="stable")
    s = wrapped[order]
    gaps = np.diff(np.concatenate([s, s[:1] + 2 * np.pi])) if n > 1 else np.array([2 * np.pi])
    d = np.diff(a)
    uniform = None
    if n > 1 and d[0] > 0 and np.all(np.abs(d - d[0]) <= 1e-6) and d[0] * n <= 2 * np.pi + 1e-5:
        uniform = (float(a[0]), float(d[0]))
    return dict(n=n, order=order.astype(np.int32), sorted=s.astype(np.float32), min_gap=float(gaps.min()),
                uniform=uniform, key=np.asarray(angles, np.float32).tobytes())


@functools.lru_cache(maxsize=None)
def _bin_edges(q: int):
    """(q + 1,) float64 angles in [0, 2 pi] of the pseudo-angle bin edges (`_bin_index`)."""
    p = 4.0 * np.arange(q + 1) / q
    t = np.where(p <= 2, 1.0 - p, p - 3.0)
    cy = np.where(p <= 2, 1.0 - np.abs(t), -(1.0 - np.abs(t)))
    phi = np.mod(np.arctan2(cy, t), 2 * np.pi)
    phi[-1] = 2 * np.pi
    return phi


def bearing_bins(layout) -> int:
    """Pseudo-angle bins of the dense form's candidate table for a beam layout: a power of two,
    enough that a bin spans at most a quarter of the smallest beam gap (256 ... 4096)."""
    want = 32.0 / max(layout["min_gap"], 1e-9)
    return int(min(4096, max(256, 2 ** math.ceil(math.log2(want)))))


def _bin_index(cx, cy, q: int):
    """Pseudo-angle bin (int32, 0 ... q) of the offsets (cx (1, W), cy (H, 1)): the 'diamond angle'
    p in [0, 4) (monotone in the bearing, one division, no arctan) times q / 4."""
    q4 = 0.25 * q
    t = (cx * q4) / (jnp.abs(cx) + jnp.abs(cy))
    up = cy >= 0
    return (jnp.where(up, q4, 3.0 * q4) + jnp.where(up, -1.0, 1.0) * t).astype(jnp.int32)


def _circular_count(sorted_wrapped: np.ndarray, width: float) -> int:
    """Largest number of the angles (sorted, in [0, 2 pi)) in any closed circular window of `width`."""
    n = sorted_wrapped.size
    if width >= 2 * np.pi:
        return n
    ext = np.concatenate([sorted_wrapped, sorted_wrapped + 2 * np.pi]).astype(np.float64)
    counts = np.searchsorted(ext, ext[:n] + width, side="right") - np.arange(n)
    return int(min(n, counts.max()))


def _half_angle(p: int) -> float:
    """Radians: the largest angle, seen from the beam origin, between a cell's centre and any point
    of the cell, for cells more than p cells (Chebyshev) from the origin's cell (centre at least
    p + 1/2 cells away; pi for p < 1)."""
    if p < 1:
        return math.pi
    return math.asin(min(1.0, (math.sqrt(0.5) + 1e-6) / (p + 0.5)))


def _needed(layout, p: int) -> int:
    """Candidate beams a cell more than p cells from the origin's cell needs (per pseudo-angle bin)."""
    edges = _bin_edges(bearing_bins(layout))
    width = float(np.max(np.diff(edges))) + 2.0 * _half_angle(p) + 2.0 * _MARGIN
    return _circular_count(np.asarray(layout["sorted"], np.float64), width)


_PAIR_COST = {"hard": 16.0, "soft": 45.0, "observed": 12.0}  # flops per (cell, beam), for the plan
_CELL_COST = 12.0  # flops per cell of a level with a candidate table (bin, gather, combine)


@functools.lru_cache(maxsize=256)
def _plan_cached(key: bytes, n: int, lh: int, lw: int, kind: str):
    layout = _LAYOUTS[key]
    cp, cc = _PAIR_COST[kind], _CELL_COST
    pmax = max(lh, lw)
    need = [_needed(layout, p) for p in range(pmax + 1)]

    def cells(p):
        return min(2 * p + 1, lh) * min(2 * p + 1, lw)

    radius: dict[int, int] = {}  # K -> smallest patch radius beyond which K candidates suffice
    for p, k in enumerate(need):
        if k < n and k not in radius:
            radius[k] = p
    ks = sorted(radius)
    best: dict[tuple[int, ...], float] = {(): lh * lw * n * cp}  # chain of K values -> cost
    frontier: list[tuple[tuple[int, ...], float]] = [((k,), lh * lw * (cc + k * cp)) for k in ks]
    for _depth in range(4):
        nxt: list[tuple[tuple[int, ...], float]] = []
        for chain, cost in frontier:
            p_last = radius[chain[-1]]
            best[chain] = cost + cells(p_last) * n * cp
            for k in ks:
                if k > chain[-1] and radius[k] < p_last:
                    nxt.append((chain + (k,), cost + cells(p_last) * (cc + k * cp)))
        frontier = nxt
    chain = min(best, key=lambda c: best[c])
    levels: list[tuple[int | None, int, int | None]] = []
    prev: int | None = None
    for k in chain:
        levels.append((prev, k, radius[k]))
        prev = radius[k]
    levels.append((prev, n, None))
    return tuple(levels), best[chain]


_LAYOUTS: dict = {}


def dense_plan(layout, window_shape, kind: str = "hard"):
    """The dense form's levels for a beam layout and a window of (Lh, Lw) cells: a tuple of
    (patch radius in cells around the origin's cell (None: the whole window), K candidate beams per
    cell (N: every beam), radius beyond which K suffices) from the window inwards, each patch
    overriding the level before it; chosen at trace time to minimise the estimated operations."""
    _LAYOUTS[layout["key"]] = layout
    return _plan_cached(layout["key"], layout["n"], int(window_shape[0]), int(window_shape[1]), kind)[0]


@functools.lru_cache(maxsize=256)
def _extent_cached(key: bytes, reach: float):
    """Static (x, y) extents in cells of the cells a scan of this layout can reach (any heading)."""
    a = np.frombuffer(key, np.float32).astype(np.float64)
    th = np.linspace(0.0, 2 * np.pi, 4096, endpoint=False)[:, None] + a[None, :]
    c, s = np.cos(th), np.sin(th)
    ex = (np.maximum(c.max(1), 0.0) - np.minimum(c.min(1), 0.0)).max() * reach
    ey = (np.maximum(s.max(1), 0.0) - np.minimum(s.min(1), 0.0)).max() * reach
    slack = 2.0 * reach * 2 * np.pi / 4096
    return float(ex + slack), float(ey + slack)


def _scan_window(layout, reach_cells, shape, u, v, dx, dy, extent, pad: int = 1):
    """(static (Lh, Lw), dynamic (i0, j0)): a window holding every cell within `extent` (N,) cells
    along the beams from (u, v): its size the layout's largest extent over all headings for a
    reach of `reach_cells`, placed at the scan's lower corner (whole grid for a traced range)."""
    h, w = shape
    if reach_cells is None:
        return (h, w), (0, 0)
    ex, ey = _extent_cached(layout["key"], float(reach_cells))
    lw = min(w, int(math.ceil(ex)) + 2 + 2 * pad)
    lh = min(h, int(math.ceil(ey)) + 2 + 2 * pad)

    def start(length, dim, c, d):
        if length == dim:
            return 0  # static: no batched index (a vmapped dynamic slice with one becomes a gather / scatter)
        lo = jnp.minimum(c, jnp.min(c + extent * d))
        lo = jnp.floor(jnp.where(jnp.isfinite(lo), lo, 0.0)).astype(jnp.int32) - pad
        return jnp.clip(lo, 0, dim - length)

    return (lh, lw), (start(lh, h, v, dy), start(lw, w, u, dx))


def _front_safe(layout, k: int) -> bool:
    """Whether K candidate beams from the table all lie within 90 deg of a cell's bearing (then a
    cell of a patch level lies ahead of every candidate's origin): the widest circular span from a
    beam to the K-th beam after it is below pi / 2."""
    a = np.asarray(layout["sorted"], np.float64)
    n = a.size
    ext = np.concatenate([a, a + 2 * np.pi])
    return bool(np.max(ext[np.arange(n) + k] - ext[np.arange(n)]) < 0.5 * np.pi)


def _first_candidates(layout, theta, p: int):
    """(bearing_bins(layout),) int32 per-scan table: for each pseudo-angle bin, the position (in the
    circular beam order) of the first beam that can cross a cell of the bin lying more than p
    cells from the origin's cell."""
    n = layout["n"]
    lo = (_bin_edges(bearing_bins(layout))[:-1] - _half_angle(p) - _MARGIN).astype(np.float32)
    x = jnp.asarray(lo) - theta
    if layout["uniform"] is not None:
        a0, step = layout["uniform"]
        k = jnp.ceil(jnp.mod(x - a0, 2 * math.pi) / step).astype(jnp.int32)
    else:
        k = jnp.searchsorted(jnp.asarray(layout["sorted"]), jnp.mod(x, 2 * math.pi)).astype(jnp.int32)
    return jnp.where(k >= n, 0, k)


def _dense_eval(shape, layout, reach_cells, theta, u, v, dx, dy, feats, extent, kind, consts, l_free, l_occ,
                split: bool = False):
    """Per-cell increments (or observed mask) of one scan over its window. Returns ((i0, j0) window
    start, (Lh, Lw) array); split: ((i0, j0), outermost level (Lh, Lw), inner patch or None) with the
    inner patch (its levels pasted together) as ((Ph, Pw) array, offset (pi0, pj0) in the window),
    to be written over the outermost level by the caller."""
    (lh, lw), (i0, j0) = _scan_window(layout, reach_cells, shape, u, v, dx, dy, extent)
    n = layout["n"]
    table = jnp.stack(feats, -1)  # (N, F)
    if layout["uniform"] is None:
        table = table[jnp.asarray(layout["order"])]  # circular order
    vi = jnp.floor(jnp.where(jnp.isfinite(v), v, 0.0)).astype(jnp.int32)
    uj = jnp.floor(jnp.where(jnp.isfinite(u), u, 0.0)).astype(jnp.int32)
    levels = []  # (increments of the level's patch, its offset in the window), outermost first
    pi0: Any
    pj0: Any
    for rad, k, beyond in dense_plan(layout, (lh, lw), kind):
        if rad is None:
            ph, pw, pi0, pj0 = lh, lw, 0, 0
        else:
            ph, pw = min(2 * rad + 1, lh), min(2 * rad + 1, lw)
            pi0 = jnp.clip(vi - rad - i0, 0, lh - ph)
            pj0 = jnp.clip(uj - rad - j0, 0, lw - pw)
        cy = ((i0 + pi0 + jnp.arange(ph, dtype=jnp.int32)).astype(jnp.float32) + 0.5 - v)[:, None]
        cx = ((j0 + pj0 + jnp.arange(pw, dtype=jnp.int32)).astype(jnp.float32) + 0.5 - u)[None, :]
        if k >= n:
            f = [table[None, None, :, c] for c in range(table.shape[1])]
        else:
            first = _first_candidates(layout, theta, beyond)
            win = jnp.asarray((np.arange(n)[:, None] + np.arange(k)[None, :]) % n, jnp.int32)
            cand = jnp.take(first, _bin_index(cx, cy, bearing_bins(layout)), mode="clip")
            # one gather per feature ((N, K) rows of the K beams from each starting position), each
            # fusible into its elementwise consumers (one gather of (N, K, F) rows is materialised)
            f = [jnp.take(table[:, c][win], cand, axis=0, mode="clip") for c in range(table.shape[1])]
        vals = _pair(kind, consts, cx[..., None], cy[..., None], f, front=k < n and _front_safe(layout, k))
        if f[0].shape[-1] == 1:
            inc = _cell_increment(kind, l_free, l_occ, [x[..., 0] for x in vals], axis=None)
        else:
            inc = _cell_increment(kind, l_free, l_occ, vals)
        levels.append((inc, pi0, pj0))
    # each patch lies inside the one before it (both centred on the origin's cell, shifted into the
    # window): paste from the innermost outwards, so only the outermost paste spans the window
    out, oi, oj = levels[-1]
    for inc, pi0, pj0 in reversed(levels[1 if split else 0:-1]):
        out, oi, oj = paste(inc, out, oi - pi0, oj - pj0), pi0, pj0
    if split:
        return (i0, j0), levels[0][0], (None if len(levels) == 1 else (out, (oi, oj)))
    return (i0, j0), out


def paste(base, patch, i0, j0):
    """`base` (Lh, Lw) with `patch` (Ph, Pw) written at (i0, j0) (int or () int32; the patch must
    fit): as `lax.dynamic_update_slice`, but by a select over `base` and two gathers from the patch,
    so that under vmap (one offset per robot) it stays elementwise and fusible instead of becoming
    a scatter with an index per cell."""
    lh, lw = base.shape
    ph, pw = patch.shape
    if isinstance(i0, int) and isinstance(j0, int):
        return jax.lax.dynamic_update_slice(base, patch, (i0, j0))
    ri = jnp.arange(lh, dtype=jnp.int32) - i0
    cj = jnp.arange(lw, dtype=jnp.int32) - j0
    inside = ((ri >= 0) & (ri < ph))[:, None] & ((cj >= 0) & (cj < pw))[None, :]
    g = jnp.take(jnp.take(patch, jnp.clip(ri, 0, ph - 1), axis=0), jnp.clip(cj, 0, pw - 1), axis=1)
    return jnp.where(inside, g, base)


def _window_update(grid: OccupancyGrid, i0, j0, inc, patch=None):
    """Add a window of increments at (i0, j0) to the grid's log-odds and clamp (cells with a zero
    increment keep their stored value exactly). patch: None or ((Ph, Pw) increments, (pi0, pj0)
    offset in the window) that replace `inc` there (the only part written at a per-robot offset
    inside the window: a scatter of Ph x Pw cells under vmap)."""
    lh, lw = inc.shape
    stored = jax.lax.dynamic_slice(grid.log_odds, (i0, j0), (lh, lw))
    new = encode_log_odds(grid, jnp.clip(log_odds_value(grid, stored) + inc, grid.l_min, grid.l_max))
    if patch is not None:
        pinc, (pi0, pj0) = patch
        pold = jax.lax.dynamic_slice(stored, (pi0, pj0), pinc.shape)
        pnew = jnp.clip(log_odds_value(grid, pold) + pinc, grid.l_min, grid.l_max)
        new = jax.lax.dynamic_update_slice(new, encode_log_odds(grid, pnew), (pi0, pj0))
    return jax.lax.dynamic_update_slice(grid.log_odds, new, (i0, j0))


def _dense_update(grid: OccupancyGrid, pose, ranges, angles, max_range, mode, softness, layout):
    who = "mapping.update"
    res = grid.resolution
    h, w = grid.shape
    rmax, bound = range_and_bound(max_range, who, (h, w), res)
    u, v, dx, dy, feats, extent, consts = _beam_setup(pose, ranges, angles, rmax, mode, softness, res)
    extra = HIT_OFFSET / res + (_soft_extra(res, softness) if mode == "soft" else 0.0)
    reach_cells = None if isinstance(rmax, jax.Array) else bound + extra
    (i0, j0), inc, patch = _dense_eval((h, w), layout, reach_cells, pose[2], u, v, dx, dy, feats, extent, mode,
                                       consts, grid.l_free, grid.l_occ, split=True)
    out = _window_update(grid, i0, j0, inc, patch)
    finite = jnp.all(jnp.isfinite(pose))
    return grid.replace(log_odds=jnp.where(finite, out, jnp.asarray(jnp.nan, out.dtype) if out.dtype != jnp.int8
                                           else out))


def update_method(method: str, angles) -> str:
    """The update formulation used for `method` ('auto', 'dense' or 'exact') and these angles:
    'auto' is 'dense' on an accelerator backend when the angles are concrete at trace time, and
    'exact' on the CPU (where the traversal with a sort is as fast or faster: measured in
    docs/benchmarks.md) or for traced angles. 'dense' with traced angles raises."""
    if method not in ("auto", "dense", "exact"):
        raise ValueError(f"mapping.update: method must be 'auto', 'dense' or 'exact', got {method!r}")
    layout_known = angle_layout(angles) is not None
    if method == "auto":
        return "dense" if layout_known and jax.default_backend() != "cpu" else "exact"
    if method == "dense" and not layout_known:
        raise ValueError("mapping.update: method='dense' needs concrete angles (close over them instead of "
                         "passing them as a traced argument), or use method='exact'")
    return method


def update(grid: OccupancyGrid, pose, ranges, angles, max_range, *, mode: str = "soft",
           softness: float | None = None, method: str = "auto", dedup: str = "auto") -> OccupancyGrid:
    """Fuse one lidar scan into the grid: per touched cell one log-odds increment, then clamp.

    pose: (3,) (x, y, theta) metres / radians of the lidar. ranges: (N,) metres (>= max_range or
    non-finite: no hit). angles: (N,) radians relative to the heading. max_range: metres (a Python
    float fixes the static work per beam; a traced value costs a grid-diagonal's worth per beam).
    mode: 'soft' (default: continuous and piecewise C1 in the pose and every range, differentiable
    through the hits) or 'hard' (cell indicators). softness: metres, the soft model's length scale
    (default one resolution; unused in hard mode); soft -> hard as softness -> 0.

    Per scan and cell, with W = 1 - prod(1 - o) and S = 1 - prod(1 - s) over the beams' occupied
    weights o and free strengths s (see the module docstring), the increment is
    W l_occ + (1 - W) S l_free; cells no beam reaches get exactly 0.

    method: 'dense' (every cell of a window bounded by the scan tests the beams that can cross it,
    found from a pseudo-angle table; coalesced reads and writes), 'exact' (the
    traversal of each beam's cells, reduced by a sort or scatters, see `dedup`) or 'auto' ('dense'
    on GPU / TPU when the angles are concrete at trace time, as when closed over; 'exact' on the CPU
    and for traced angles, see `update_method`). Both evaluate the same function on the same
    (cell, beam) pairs: the maps agree up to float rounding. dedup ('exact' only): 'scatter',
    'sort' or 'auto' (by backend).
    A concrete non-finite pose raises ValueError; under jit a non-finite pose makes a float map all
    NaN (an int8 map cannot hold NaN and is left unchanged). jit / vmap / grad friendly.
    """
    who = "mapping.update"
    pose, ranges, angles_a = check_scan(pose, ranges, angles, who)
    _check_options(mode, softness, who)
    range_and_bound(max_range, who, grid.shape, grid.resolution)
    _check_pose_value(pose, who)
    if update_method(method, angles) == "dense":
        return _dense_update(grid, pose, ranges, angles_a, max_range, mode, softness, angle_layout(angles))
    out = _exact_update(grid, pose, ranges, angles_a, max_range, mode, softness, dedup)
    if out.log_odds.dtype == jnp.int8:
        return out
    return out.replace(log_odds=jnp.where(jnp.all(jnp.isfinite(pose)), out.log_odds, jnp.nan))


def _exact_pairs(shape, res, pose, ranges, angles, max_range, kind, softness, who):
    """The traversal's (cell, beam) pairs of one scan: (flat index (N*C,) int32, H*W for nothing;
    the `_pair` values, each (N*C,))."""
    h, w = shape
    rmax, bound = range_and_bound(max_range, who, (h, w), res)
    u, v, dx, dy, feats, extent, consts = _beam_setup(pose, ranges, angles, rmax, kind, softness, res)
    extra = HIT_OFFSET / res + (_soft_extra(res, softness) if kind == "soft" else 0.0)
    flat, _, _, ok, (ci, cj) = _traverse(u, v, dx, dy, extent, num_candidates(bound + extra), h, w)
    vals = _pair(kind, consts, cj + 0.5 - u, ci + 0.5 - v, [x[:, None] for x in feats])
    return jnp.where(ok, flat, h * w).reshape(-1), [x.reshape(-1) for x in vals]


def scan_evidence(grid: OccupancyGrid, pose, ranges, angles, max_range, *, mode: str = "soft",
                  softness: float | None = None):
    """Per-(cell, beam) evidence of one scan by exact traversal, before it is combined per cell.

    Returns (flat index (M,) int32 into the row-major (H*W) grid, H*W for nothing; occupied weight
    o (M,) and free strength s (M,), float32 in [0, 1] (hard: 0 or 1)), M = N * candidates. See
    `update` for the arguments.
    """
    who = "mapping.update"
    pose, ranges, angles = check_scan(pose, ranges, angles, who)
    _check_options(mode, softness, who)
    flat, (o, s) = _exact_pairs(grid.shape, grid.resolution, pose, ranges, angles, max_range, mode, softness, who)
    return flat, o.astype(jnp.float32), s.astype(jnp.float32)


def _exact_update(grid, pose, ranges, angles, max_range, mode, softness, dedup):
    flat, o, s = scan_evidence(grid, pose, ranges, angles, max_range, mode=mode, softness=softness)
    h, w = grid.shape
    n = h * w
    lo = log_odds_value(grid).reshape(n)
    if dedup_method(dedup) == "sort":
        key, o, s = jax.lax.sort((flat, o, s), num_keys=1)
        if mode == "soft":  # per cell products of (1 - o) and (1 - s)
            o, s = 1.0 - o, 1.0 - s
        start = key != jnp.concatenate([jnp.full((1,), -1, key.dtype), key[:-1]])

        def comb(a, b):
            fa, oa, sa = a
            fb, ob, sb = b
            if mode == "soft":
                return fa | fb, jnp.where(fb, ob, oa * ob), jnp.where(fb, sb, sa * sb)
            return fa | fb, jnp.where(fb, ob, jnp.maximum(oa, ob)), jnp.where(fb, sb, jnp.maximum(sa, sb))

        _, o, s = jax.lax.associative_scan(comb, (start, o, s))
        if mode == "soft":
            o, s = 1.0 - o, 1.0 - s
        idx = jnp.where((key != jnp.concatenate([key[1:], jnp.full((1,), n, key.dtype)])) & (key < n), key, n)
    else:  # scatters into temporary buffers (per cell: max, or a sum of log(1 - x) for the product)
        idx = flat
        if mode == "soft":
            def por(x):
                acc = jnp.zeros((n,), jnp.float32).at[flat].add(jnp.log1p(-jnp.minimum(x, 1.0 - 1e-7)), mode="drop")
                return 1.0 - jnp.exp(acc.at[flat].get(mode="fill", fill_value=0.0))
            o, s = por(o), por(s)
        else:
            o = jnp.zeros((n,), jnp.float32).at[flat].max(o, mode="drop").at[flat].get(mode="fill", fill_value=0.0)
            s = jnp.zeros((n,), jnp.float32).at[flat].max(s, mode="drop").at[flat].get(mode="fill", fill_value=0.0)
    if mode == "hard":
        inc = _cell_increment("hard", grid.l_free, grid.l_occ, (o > 0.5, s > 0.5), axis=None)
    else:
        inc = _cell_increment("soft", grid.l_free, grid.l_occ, (o, s), axis=None)
    # every copy of a cell carries the same value, so duplicate writes agree
    val = jnp.clip(lo.at[idx].get(mode="fill", fill_value=0.0) + inc, grid.l_min, grid.l_max)
    stored = grid.log_odds.reshape(n).at[idx].set(encode_log_odds(grid, val), mode="drop")
    return grid.replace(log_odds=stored.reshape(h, w))


def observed_cells(pose, ranges, angles, max_range, shape, resolution: float):
    """Cells a scan observes: every cell a beam crosses up to its hit, and the hit cell (the one
    holding the point 1 mm past the hit); a beam without a hit observes up to max_range.

    pose (3,), ranges (N,), angles (N,) as for `update`; shape (H, W); resolution metres.
    Returns flat indices (M,) int32 into the row-major grid (H*W for nothing; duplicates possible).
    """
    who = "observed_cells"
    pose, ranges, angles = check_scan(pose, ranges, angles, who)
    h, w = int(shape[0]), int(shape[1])
    flat, (obs,) = _exact_pairs((h, w), float(resolution), pose, ranges, angles, max_range, "observed", None, who)
    return jnp.where(obs, flat, h * w)


def observed_window(pose, ranges, angles, max_range, shape, resolution: float):
    """The cells of `observed_cells` as a dense mask over a window bounded by the scan (no scatter).

    pose (3,), ranges (N,), angles (N,) (concrete at trace time) as for `update`; shape (H, W);
    resolution metres. Returns ((i0, j0) () int32 window origin, (Lh, Lw) bool mask of the window)."""
    who = "observed_cells"
    pose, ranges, angles_a = check_scan(pose, ranges, angles, who)
    layout = angle_layout(angles)
    if layout is None:
        raise ValueError(f"{who}: the dense form needs concrete angles (close over them)")
    h, w = int(shape[0]), int(shape[1])
    res = float(resolution)
    rmax, bound = range_and_bound(max_range, who, (h, w), res)
    u, v, dx, dy, feats, extent, consts = _beam_setup(pose, ranges, angles_a, rmax, "observed", None, res)
    reach_cells = None if isinstance(rmax, jax.Array) else bound + HIT_OFFSET / res
    return _dense_eval((h, w), layout, reach_cells, pose[2], u, v, dx, dy, feats, extent, "observed", consts,
                       0.0, 0.0)


def dedup_method(method: str = "auto") -> str:
    """The duplicate-removal formulation for scan updates: 'scatter' (a scatter + gather through a
    scratch buffer; fastest on GPU) or 'sort' (a sort of the touched indices, no scratch traffic;
    about 2x faster on CPU, where XLA's scatters are serial). 'auto' picks by the default backend."""
    if method == "auto":
        return "sort" if jax.default_backend() == "cpu" else "scatter"
    if method not in ("scatter", "sort"):
        raise ValueError(f"dedup method must be 'auto', 'scatter' or 'sort', got {method!r}")
    return method


def unique_sorted(flat, n: int):
    """(sorted indices (M,) int32, first (M,) bool): `flat` sorted ascending with one True per
    distinct index < n (the padding index n and repeats are False). O(M log M), no scatter."""
    s = jnp.sort(flat)
    first = (s != jnp.concatenate([jnp.full((1,), -1, s.dtype), s[:-1]])) & (s < n)
    return s, first


def unique_first(flat, scratch):
    """Mark one occurrence of each distinct index (the others and the padding index are False).

    flat: (M,) int32 indices into [0, n] (n = scratch.size = padding). scratch: (n,) int32, any
    contents (a reusable buffer; only the entries at `flat` are written and read). Returns
    (first (M,) bool, new scratch). O(M): a scatter of the candidate number, then a gather.
    """
    n = scratch.shape[0]
    ids = jnp.arange(flat.shape[0], dtype=jnp.int32)
    scratch = scratch.at[flat].set(ids, mode="drop")
    first = (scratch.at[flat].get(mode="fill", fill_value=-1) == ids) & (flat < n)
    return first, scratch
