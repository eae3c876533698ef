"""Log-odds occupancy grids updated from lidar scans: a soft (differentiable) and a hard form.

Grid convention (the world's): cell (i, j) covers x in [j*res, (j+1)*res], y in [i*res, (i+1)*res]
(metres), row i grows with y. A cell's log-odds is 0 (probability 0.5) until a beam touches it.

Beam traversal is exact and touches only the cells a beam crosses: for each beam, the cell of its
origin plus the cell entered at each crossing of a vertical grid line and at each crossing of a
horizontal grid line (closed form, no sorting, no loop over steps; one static list of
`1 + ceil(sqrt(2) * reach / res) + 4` candidates per beam, the unused ones dropped). Each candidate
carries its entry and exit distance along the beam, so evidence can be integrated over the segment
inside the cell. Updates are scatters of a flat cell index; no (beams, H, W) tensor exists.

Inverse sensor model, per beam of range r (r >= max_range: no hit):
  hard: every cell whose segment before the hit has positive length gets `l_free` once; the cell
        containing the point `HIT_OFFSET` (1 mm) beyond the hit gets `l_occ`; nothing past that. A
        beam without a hit frees the cells up to max_range and touches nothing beyond.
  soft: free density 1 along the beam, ramping linearly down to 0 over the last `softness` metres
        before the hit; a cell's free evidence is l_free * tanh(L / softness) with L the integral of
        that density over the cell's segment (metres). It is a continuous, piecewise smooth
        function of the pose (segment ends move with it), so `jax.grad` through update and readout
        is finite and informative. The occupied evidence is the hard form's (l_occ on the cell 1 mm
        past the hit): a bump any wider spills into cells behind the hit cell at corners, which
        the contract requires to stay unknown. As softness -> 0, tanh -> 1 for every crossed
        cell and the soft map tends to the hard one.
Per scan, a cell takes one increment: l_occ if a beam of the scan hit it (hits override the misses
of other beams of the same scan), otherwise the strongest free evidence of the scan.
Log-odds are clamped to [l_min, l_max] after each update.
"""
from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

HIT_OFFSET = 1e-3  # metres past the hit: the hard form's occupied cell holds this point
_TOL = 1e-4  # cells: segments shorter than this count as not crossed (hard form, exploration)
_MIN_SOFT = 1e-6  # metres: softness is floored at this


@struct.dataclass
class OccupancyGrid:
    """A log-odds occupancy grid (H, W) with static resolution and sensor-model constants."""

    log_odds: jax.Array  # (H, W) float32, 0 = unknown
    scratch: jax.Array  # (2, H*W) float32 work channels of `update`, all zero between calls
    resolution: float = struct.field(pytree_node=False, default=0.05)  # metres per cell
    l_free: float = struct.field(pytree_node=False, default=-0.4)  # log-odds added to a crossed cell
    l_occ: float = struct.field(pytree_node=False, default=0.85)  # log-odds added to a hit cell
    l_min: float = struct.field(pytree_node=False, default=-4.0)
    l_max: float = struct.field(pytree_node=False, default=4.0)

    @property
    def shape(self) -> tuple[int, int]:
        return self.log_odds.shape[-2:]


def init(shape, resolution: float, *, l_free: float = -0.4, l_occ: float = 0.85, l_min: float = -4.0,
         l_max: float = 4.0) -> OccupancyGrid:
    """An all-unknown (log-odds 0, probability 0.5) grid of `shape` (H, W) cells of `resolution` metres.

    l_free < 0 < l_occ: log-odds increments of a crossed / hit cell; l_min < 0 < l_max: clamp.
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
    return OccupancyGrid(log_odds=jnp.zeros(shape, jnp.float32),
                         scratch=jnp.zeros((2, shape[0] * shape[1]), jnp.float32), resolution=float(resolution),
                         l_free=float(l_free), l_occ=float(l_occ), l_min=float(l_min), l_max=float(l_max))


def occupancy_probability(grid: OccupancyGrid) -> jax.Array:
    """(H, W) float32 occupancy probability in [0, 1] (sigmoid of the log-odds); exactly 0.5 unknown."""
    return jax.nn.sigmoid(grid.log_odds)


def _range_and_bound(max_range, who: str, shape, res: float):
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


def _check_scan(pose, ranges, angles, who: str):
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
    and exit distances t_in, t_out (N, C) in cells (t_out >= t_in), and valid (N, C) bool."""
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
    return flat, t_in, t_out, ok


def _beam_frame(pose, angles, res):
    a = pose[2] + angles
    return pose[0] / res, pose[1] / res, jnp.cos(a), jnp.sin(a)


def _ramp_int(u):
    """Integral from 0 to u of clip(x, 0, 1)."""
    return jnp.where(u <= 0, 0.0, jnp.where(u < 1, 0.5 * u * u, u - 0.5))


def scan_evidence(grid: OccupancyGrid, pose, ranges, angles, max_range, *, mode: str = "soft",
                  softness: float | None = None):
    """Per-candidate evidence of one scan, before it is combined per cell.

    Returns (flat index (M,) int32 into the row-major (H*W) grid, H*W for nothing; occupied
    evidence (M,) >= 0; free evidence (M,) <= 0), M = N * candidates (+ N in hard mode).
    See `update` for the arguments.
    """
    who = "mapping.update"
    pose, ranges, angles = _check_scan(pose, ranges, angles, who)
    if mode not in ("soft", "hard"):
        raise ValueError(f"{who}: mode must be 'soft' or 'hard', got {mode!r}")
    if softness is not None and not float(softness) >= 0:
        raise ValueError(f"{who}: softness must be >= 0 metres, got {softness}")
    res = grid.resolution
    h, w = grid.shape
    rmax, bound = _range_and_bound(max_range, who, (h, w), res)
    s = max(float(0.5 * res if softness is None else softness), _MIN_SOFT)
    u, v, dx, dy = _beam_frame(pose, angles, res)
    r = jnp.clip(jnp.where(jnp.isfinite(ranges), ranges, rmax), 0.0, rmax)
    hit = r < rmax
    rc = r / res
    rmc = rmax / res
    if mode == "soft":
        sc = s / res
        reach = jnp.where(hit, rc, rmc)
        flat, t_in, t_out, ok = _traverse(u, v, dx, dy, reach, num_candidates(bound), h, w)
        a = jnp.clip(t_in, 0.0, reach[:, None])
        b = jnp.clip(t_out, 0.0, reach[:, None])
        lf_hit = sc * (_ramp_int((reach[:, None] - a) / sc) - _ramp_int((reach[:, None] - b) / sc))
        lf = jnp.where(hit[:, None], lf_hit, b - a)
        free = jnp.where(ok, grid.l_free * jnp.tanh(lf / sc), 0.0).reshape(-1)
        flat = flat.reshape(-1)
    else:
        reach = jnp.where(hit, rc, rmc)
        flat, t_in, t_out, ok = _traverse(u, v, dx, dy, reach, num_candidates(bound), h, w)
        seg = jnp.minimum(t_out, reach[:, None]) - jnp.maximum(t_in, 0.0)
        ok = ok & (seg > _TOL)
        flat = jnp.where(ok, flat, h * w).reshape(-1)
        free = jnp.where(ok, grid.l_free, 0.0).reshape(-1)
    # the occupied cell (both forms): the one holding the point HIT_OFFSET past the hit
    th = rc + HIT_OFFSET / res
    hi = jnp.floor(v + th * dy)
    hj = jnp.floor(u + th * dx)
    hok = hit & (hi >= 0) & (hi < h) & (hj >= 0) & (hj < w)
    hflat = jnp.where(hok, hi.astype(jnp.int32) * w + hj.astype(jnp.int32), h * w)
    nb = hflat.shape[0]
    flat = jnp.concatenate([flat, hflat])
    occ = jnp.concatenate([jnp.zeros(free.shape, jnp.float32), jnp.where(hok, grid.l_occ, 0.0)])
    free = jnp.concatenate([free, jnp.zeros((nb,), jnp.float32)])
    return flat, occ.astype(jnp.float32), free.astype(jnp.float32)


def update(grid: OccupancyGrid, pose, ranges, angles, max_range, *, mode: str = "soft",
           softness: float | None = None, dedup: str = "auto") -> OccupancyGrid:
    """Fuse one lidar scan into the grid: per touched cell one log-odds increment, then clamp.

    pose: (3,) (x, y, theta) metres / radians of the lidar. ranges: (N,) metres (>= max_range or
    non-finite: no hit). angles: (N,) radians relative to the heading. max_range: metres (a Python
    float fixes the static work per beam; a traced value costs a grid-diagonal's worth per beam). mode: 'soft' (default, differentiable in pose) or 'hard' (cell indices). softness: metres,
    width of the soft model's free-to-hit transition (default resolution / 2; unused in hard mode).

    Per scan and cell: O = max over beams of the occupied evidence (l_occ or 0), F = min over beams
    of the free evidence; the increment is O if O > 0 else F: a hit in this scan overrides the
    misses of other beams of the same scan. Touches only the cells along the beams (scatters into two scratch channels that are
    zero again on return); no pass over the whole map. jit / vmap / grad friendly.
    dedup: how evidence for the same cell is combined: 'scatter' (max / min scatters into the
    scratch channels; fastest on GPU), 'sort' (sort by cell, segmented max / min scan, one gather and
    one scatter; faster on CPU) or 'auto' (by backend); the maps are identical.
    """
    flat, occ, free = scan_evidence(grid, pose, ranges, angles, max_range, mode=mode, softness=softness)
    h, w = grid.shape
    n = h * w
    if dedup_method(dedup) == "sort":
        return _update_sorted(grid, flat, occ, free)
    om = grid.scratch[0].at[flat].max(occ, mode="drop")
    fm = grid.scratch[1].at[flat].min(free, mode="drop")
    o = om.at[flat].get(mode="fill", fill_value=0.0)
    f = fm.at[flat].get(mode="fill", fill_value=0.0)
    inc = jnp.where(o > 0, o, f)
    lo = grid.log_odds.reshape(n)
    # every copy of a cell carries the same value, so the duplicate writes agree
    val = jnp.clip(lo.at[flat].get(mode="fill", fill_value=0.0) + inc, grid.l_min, grid.l_max)
    lo = lo.at[flat].set(val, mode="drop")
    scratch = jnp.stack([om.at[flat].set(0.0, mode="drop"), fm.at[flat].set(0.0, mode="drop")])
    return grid.replace(log_odds=lo.reshape(h, w), scratch=scratch)


def _update_sorted(grid: OccupancyGrid, flat, occ, free) -> OccupancyGrid:
    """`update`'s per-cell combination by sorting: runs of equal cells reduced by a segmented scan."""
    h, w = grid.shape
    n = h * w
    s, o, f = jax.lax.sort((flat, occ, free), num_keys=1)
    start = s != jnp.concatenate([jnp.full((1,), -1, s.dtype), s[:-1]])

    def comb(a, b):
        fa, oa, la = a
        fb, ob, lb = b
        return fa | fb, jnp.where(fb, ob, jnp.maximum(oa, ob)), jnp.where(fb, lb, jnp.minimum(la, lb))

    _, o, f = jax.lax.associative_scan(comb, (start, o, f))
    last = (s != jnp.concatenate([s[1:], jnp.full((1,), n, s.dtype)])) & (s < n)
    inc = jnp.where(o > 0, o, f)
    lo = grid.log_odds.reshape(n)
    idx = jnp.where(last, s, n)
    val = jnp.clip(lo.at[idx].get(mode="fill", fill_value=0.0) + inc, grid.l_min, grid.l_max)
    lo = lo.at[idx].set(val, mode="drop")
    return grid.replace(log_odds=lo.reshape(h, w))


def observed_cells(pose, ranges, angles, max_range, shape, resolution: float):
    """Cells a scan observes: every cell a beam crosses up to its hit, and the hit cell (the one
    holding the point 1 mm past the hit); a beam without a hit observes up to max_range.

    pose (3,), ranges (N,), angles (N,) as for `update`; shape (H, W); resolution metres.
    Returns flat indices (M,) int32 into the row-major grid (H*W for nothing; duplicates possible).
    """
    who = "observed_cells"
    pose, ranges, angles = _check_scan(pose, ranges, angles, who)
    h, w = int(shape[0]), int(shape[1])
    res = float(resolution)
    rmax, bound = _range_and_bound(max_range, who, (h, w), res)
    u, v, dx, dy = _beam_frame(pose, angles, res)
    r = jnp.clip(jnp.where(jnp.isfinite(ranges), ranges, rmax), 0.0, rmax)
    hit = r < rmax
    reach = jnp.where(hit, (r + HIT_OFFSET) / res, rmax / res)
    flat, t_in, t_out, ok = _traverse(u, v, dx, dy, reach, num_candidates(bound + HIT_OFFSET / res), h, w)
    seg = jnp.minimum(t_out, reach[:, None]) - jnp.maximum(t_in, 0.0)
    ok = ok & (seg > 0.5 * _TOL)
    return jnp.where(ok, flat, h * w).reshape(-1)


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
