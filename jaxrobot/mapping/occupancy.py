"""Log-odds occupancy grids updated from lidar scans: a soft (differentiable) and a hard form, each
computed by a dense per-cell formulation (default) or an exact beam traversal (reference).

Grid convention (the world's): cell (i, j) covers x in [j*res, (j+1)*res], y in [i*res, (i+1)*res]
(metres), row i grows with y. A cell's log-odds is 0 (probability 0.5) until a beam touches it.

Dense ('dense'): every cell of the robot's window (the cells within reach, a static-size slice)
finds the beams that can cross it (the m beams on each side of its centre's bearing: index
arithmetic for uniform angles, a binary search otherwise; every beam in a near patch around the
robot, sized so that no crossing beam is missed) and tests each exactly (slab test: entry and exit
distance of the beam in the cell). No scatter except the soft form's 4 cells per hit.
Exact ('exact'): for each beam, the cell of its origin plus the cell entered at each crossing of a
vertical and of a horizontal grid line (closed form; `1 + ceil(sqrt(2) * reach / res) + 4`
candidates per beam), combined per cell by scatters or a sort.

Inverse sensor model, per beam of range r (r >= max_range: no hit):
  hard: every cell whose segment before the hit has positive length gets `l_free` once; the cell
        containing the point `HIT_OFFSET` (1 mm) beyond the hit gets `l_occ`; nothing past that. A
        beam without a hit frees the cells up to max_range and touches nothing beyond.
  soft: free density 1 along the beam, ramping linearly down to 0 over the last `softness` metres
        before the hit; a cell's free evidence is l_free * tanh(L / softness) * fade, L the integral
        of that density over the cell's segment, fade a C2 step in the line's penetration of the
        cell (perpendicular to the line). Occupied evidence: the point 1 mm + min(softness, res/2)
        past the hit spreads l_occ over the 2 x 2 cells around it, weighted by the cells'
        indicators smoothed by a C2 bump (a partition of unity): a smooth function of the hit point
        that reaches at most one cell from the hit cell. As softness -> 0 it tends to the hard form.
Per scan and cell: O = max over beams of the occupied evidence, F = min of the free evidence. The
hit cell (1 mm past a hit) takes O; other cells take F + O * (1 - smoothstep(|F| / 0.05)) (hard: F),
so a crossed cell's free evidence takes over continuously. Log-odds are clamped to [l_min, l_max].
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Any, cast
import math

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

HIT_OFFSET = 1e-3  # metres past the hit: the hard form's occupied cell holds this point
_TOL = 1e-4  # cells: segments shorter than this count as not crossed (hard form, exploration)
_MIN_SOFT = 1e-6  # metres: softness is floored at this
_OCC_FLOOR = 1e-4  # soft form: least occupied evidence of a hit cell, as a fraction of l_occ
_BIG = 1e3  # free-channel code of a hit cell
_PEN = 0.2  # soft free evidence fades in over a line penetration of this many softness units
_CHORD = 0.1  # cells: ... and a chord this long ...
_CHORD_LEVEL = 0.025  # ... gives at least this fraction of l_free (2 _BLEND for l_free = -0.4)
_FREE_FLOOR = 1e-6  # soft: least free evidence of a crossed cell, as a fraction of l_free
_BLEND = 0.005  # log-odds: free evidence over which a crossed cell's occupied evidence fades out


@struct.dataclass
class OccupancyGrid:
    """A log-odds occupancy grid (H, W) with static resolution and sensor-model constants."""
    if TYPE_CHECKING:  # flax's struct.dataclass adds `replace` at runtime
        def replace(self, **changes: Any) -> OccupancyGrid: ...

    log_odds: jax.Array  # (H, W) float32, 0 = unknown
    scratch: jax.Array  # (2, H*W) float32 work channels of `update`, all zero between calls
    resolution: float = struct.field(pytree_node=False, default=0.05)  # metres per cell
    l_free: float = struct.field(pytree_node=False, default=-0.4)  # log-odds added to a crossed cell
    l_occ: float = struct.field(pytree_node=False, default=0.85)  # log-odds added to a hit cell
    l_min: float = struct.field(pytree_node=False, default=-4.0)
    l_max: float = struct.field(pytree_node=False, default=4.0)

    @property
    def shape(self) -> tuple[int, int]:
        return cast(tuple[int, int], self.log_odds.shape[-2:])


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


def _beam_frame(pose, angles, res):
    a = pose[2] + angles
    return pose[0] / res, pose[1] / res, jnp.cos(a), jnp.sin(a)


def _ramp_int(u):
    """Integral from 0 to u of clip(x, 0, 1)."""
    return jnp.where(u <= 0, 0.0, jnp.where(u < 1, 0.5 * u * u, u - 0.5))


def _smootherstep(u):
    """C2 step from 0 (u <= 0) to 1 (u >= 1): the integral of the bump 30 u^2 (1 - u)^2 on [0, 1]."""
    u = jnp.clip(u, 0.0, 1.0)
    return u * u * u * (10.0 + u * (6.0 * u - 15.0))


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


def _beams(grid_res, pose, ranges, angles, rmax, mode, softness, l_free, l_occ, h, w):
    """Per-beam quantities in cell units, shared by the exact and the dense updates."""
    res = grid_res
    s = max(float(res if softness is None else softness), _MIN_SOFT)
    u, v, dx, dy = _beam_frame(pose, angles, res)
    r = jnp.clip(jnp.where(jnp.isfinite(ranges), ranges, rmax), 0.0, rmax)
    hit = r < rmax
    rc = r / res
    rmc = rmax / res
    reach = jnp.where(hit, rc, rmc)  # end of the free evidence
    th = rc + HIT_OFFSET / res  # the hit cell holds this point
    hi = jnp.floor(v + th * dy)
    hj = jnp.floor(u + th * dx)
    hok = hit & (hi >= 0) & (hi < h) & (hj >= 0) & (hj < w)
    # soft occupied evidence: the cells' indicators smoothed by a bump of width kw (cells), read
    # at the point q, kq metres past the hit: the 2 x 2 cells whose centres lie within one cell of q
    kw = min(2.0 * s / res, 1.0)
    kq = (HIT_OFFSET + min(s, 0.5 * res)) / res
    return dict(u=u, v=v, dx=dx, dy=dy, hit=hit, rc=rc, rmc=rmc, reach=reach, r1=th, hi=hi, hj=hj, hok=hok,
                sc=s / res, kw=kw, qx=u + (rc + kq) * dx, qy=v + (rc + kq) * dy)


def _kernel_1d(q, kw):
    """(first cell (N,) float, weights (N, 2)) of the two cells along one axis around q (cell units):
    the indicator of each cell smoothed by a C2 bump of width kw (partition of unity)."""
    base = jnp.floor(q - 0.5 * kw)
    x = (q - base - 1.0) / kw + 0.5  # where q sits relative to the boundary between the two cells
    w1 = _smootherstep(x)
    return base, jnp.stack([1.0 - w1, w1], -1)


def _hit_kernel(b, l_occ, h, w, i0=0, j0=0, lh=None, lw=None):
    """Soft occupied evidence of every beam: (flat index (N, 4) int32 into the (lh, lw) block at
    (i0, j0) (default the grid), lh*lw for nothing; evidence (N, 4) >= 0)."""
    lh = h if lh is None else lh
    lw = w if lw is None else lw
    bi, wi = _kernel_1d(b["qy"], b["kw"])
    bj, wj = _kernel_1d(b["qx"], b["kw"])
    ii = bi[:, None, None] + jnp.arange(2.0)[None, :, None]
    jj = bj[:, None, None] + jnp.arange(2.0)[None, None, :]
    val = l_occ * wi[:, :, None] * wj[:, None, :]
    ok = b["hit"][:, None, None] & (ii >= 0) & (ii < h) & (jj >= 0) & (jj < w) & (val > 0)
    ri = ii.astype(jnp.int32) - i0
    rj = jj.astype(jnp.int32) - j0
    ok = ok & (ri >= 0) & (ri < lh) & (rj >= 0) & (rj < lw)
    flat = jnp.where(ok, ri * lw + rj, lh * lw)
    return flat.reshape(-1, 4), jnp.where(ok, val, 0.0).reshape(-1, 4)


def _pair_evidence(t_in, t_out, ok, b, mode, l_free, l_occ, ci, cj):
    """(0, free evidence <= 0) of beams on the cells (row ci, column cj; float cell indices) whose
    segment along the beam is [t_in, t_out] (cell units, t_out >= t_in); `ok`: the pair is valid.
    `b`: beam quantities broadcast to the pairs (see `_beams`)."""
    reach, hit = b["reach"], b["hit"]
    if mode == "soft":
        # normalised coordinates are clipped directly (not the distances), so that two ends past
        # the same bound give bit-identical values and exactly zero evidence
        sc = b["sc"]
        xa = jnp.clip((reach - t_in) / sc, 0.0, reach / sc)
        xe = jnp.clip((reach - t_out) / sc, 0.0, reach / sc)
        lf_hit = sc * (_ramp_int(xa) - _ramp_int(xe))
        lf = jnp.where(hit, lf_hit, jnp.clip(t_out, 0.0, reach) - jnp.clip(t_in, 0.0, reach))
        # how deep the beam's line cuts into the cell, perpendicular to the line (cells): it grows
        # at unit rate with the line's offset whatever the incidence, unlike the chord length, which
        # jumps for lines nearly parallel to a cell row; the evidence fades in smoothly with it
        dx, dy = b["dx"], b["dy"]
        dist = jnp.abs(dx * (ci + 0.5 - b["v"]) - dy * (cj + 0.5 - b["u"]))
        pen = 0.5 * (jnp.abs(dx) + jnp.abs(dy)) - dist
        fade = _smootherstep(pen / (_PEN * sc))
        # near the hit the ramp makes the evidence weak: a crossing's chord keeps it above 2 _BLEND
        chord = jnp.clip(t_out, 0.0, reach) - jnp.clip(t_in, 0.0, reach)
        strength = jnp.maximum(jnp.tanh(lf / sc), _CHORD_LEVEL * _smootherstep(chord / _CHORD))
        free = l_free * jnp.maximum(strength * fade, _FREE_FLOOR)
        free = jnp.where(ok & (t_in < reach) & (lf > 0), free, 0.0)
        return jnp.zeros_like(free), free
    seg = jnp.minimum(t_out, reach) - jnp.maximum(t_in, 0.0)
    free = jnp.where(ok & (seg > _TOL), l_free, 0.0)
    return jnp.zeros_like(free), free


def _hit_evidence(mode, l_occ):
    """Occupied evidence of the hit cell itself (the soft form's smooth evidence adds to it by max)."""
    return l_occ if mode == "hard" else l_occ * _OCC_FLOOR


def _combine(o, fcode):
    """Per-cell increment from O = max occupied evidence and the min of the free channel, in which
    a hit cell is coded as -_BIG: a hit cell takes O; a crossed cell its free evidence; a cell
    only reached past a hit (soft form) its occupied evidence. Returns (increment, touched)."""
    is_hit = fcode < -0.5 * _BIG
    f = jnp.where(is_hit, 0.0, fcode)
    # a crossed cell's free evidence takes over from its occupied evidence smoothly as |F| grows
    # to _BLEND (log-odds): continuous in F, and exactly F once |F| >= _BLEND
    inc = jnp.where(is_hit, o, f + o * (1.0 - _smootherstep(-f / _BLEND)))
    return inc, is_hit | (f < 0) | (o > 0)


def scan_evidence(grid: OccupancyGrid, pose, ranges, angles, max_range, *, mode: str = "soft",
                  softness: float | None = None):
    """Per-candidate evidence of one scan by exact traversal, before it is combined per cell.

    Returns (flat index (M,) int32 into the row-major (H*W) grid, H*W for nothing; occupied
    evidence (M,) >= 0; free channel (M,) <= 0, -1000 marking the cell that holds the point 1 mm
    past a hit), M = N * (candidates + 1) (+ 4 N soft kernel entries). See `update` for the arguments.
    """
    who = "mapping.update"
    pose, ranges, angles = check_scan(pose, ranges, angles, who)
    _check_options(mode, softness, who)
    res = grid.resolution
    h, w = grid.shape
    rmax, bound = range_and_bound(max_range, who, (h, w), res)
    b = _beams(res, pose, ranges, angles, rmax, mode, softness, grid.l_free, grid.l_occ, h, w)
    flat, t_in, t_out, ok, (ci, cj) = _traverse(b["u"], b["v"], b["dx"], b["dy"], b["reach"], num_candidates(bound),
                                                h, w)
    bb = {k: (val[:, None] if isinstance(val, jax.Array) and val.ndim == 1 else val) for k, val in b.items()}
    occ, free = _pair_evidence(t_in, t_out, ok, bb, mode, grid.l_free, grid.l_occ, ci, cj)
    flat = jnp.where(ok, flat, h * w).reshape(-1)
    hflat = jnp.where(b["hok"], b["hi"].astype(jnp.int32) * w + b["hj"].astype(jnp.int32), h * w)
    flat = jnp.concatenate([flat, hflat])
    occ = jnp.concatenate([occ.reshape(-1), jnp.where(b["hok"], _hit_evidence(mode, grid.l_occ), 0.0)])
    free = jnp.concatenate([free.reshape(-1), jnp.where(b["hok"], -_BIG, 0.0)])
    if mode == "soft":
        kflat, kocc = _hit_kernel(b, grid.l_occ, h, w)
        flat = jnp.concatenate([flat, kflat.reshape(-1)])
        occ = jnp.concatenate([occ, kocc.reshape(-1)])
        free = jnp.concatenate([free, jnp.zeros((kocc.size,), jnp.float32)])
    return flat, occ.astype(jnp.float32), free.astype(jnp.float32)


# ------------------------------------------------------------------------------------------------
# Dense per-cell formulation over the robot's window.

def angle_layout(angles):
    """Static description of a beam layout from concrete angles (N,) radians, or None for traced
    angles: dict(n, order (sorting by angle mod 2 pi), sorted, min_gap (smallest circular gap,
    radians), uniform ((a0, step) when the angles rise by a constant step, else None))."""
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
                uniform=uniform)


def _near_patch(m: int, min_gap: float) -> int:
    """Chebyshev radius P (cells) beyond which every beam crossing a cell is among the m beams on
    each side of the cell centre's bearing: a cell at Chebyshev distance > P has its centre at
    least (P + 1/2) cells away and subtends at most asin(sqrt(2)/2 / (P + 1/2)) either side."""
    x = min(0.98 * m * min_gap, 0.5 * math.pi)
    if x <= 0:
        return 1 << 20
    return max(1, int(math.floor(math.sqrt(0.5) / math.sin(x) - 0.5)) + 1)


def dense_plan(layout, window_cells: int):
    """(m, P): beams per side of a cell's bearing and the near patch radius (cells) in which every
    beam is tested, minimising window_cells * 2m + (2P + 1)^2 * N; (0, 0) tests every beam
    everywhere (few beams)."""
    n = layout["n"]
    best = (window_cells * n, 0, 0)
    for m in range(1, 5):
        if 2 * m >= n:
            break
        p = _near_patch(m, layout["min_gap"])
        cost = window_cells * 2 * m + min((2 * p + 1) ** 2, window_cells) * n
        if cost < best[0]:
            best = (cost, m, p)
    return best[1], best[2]


def _window(lo_dim: int, reach_cells, centre):
    """(static length, dynamic start) of a window along one axis of length lo_dim."""
    if reach_cells is None:
        return lo_dim, jnp.zeros((), jnp.int32)
    r = int(math.ceil(reach_cells)) + 2
    length = min(lo_dim, 2 * r + 1)
    if length == lo_dim:
        return lo_dim, jnp.zeros((), jnp.int32)
    c = jnp.floor(jnp.where(jnp.isfinite(centre), centre, 0.0)).astype(jnp.int32)
    return length, jnp.clip(c - r, 0, lo_dim - length)


def _cell_pairs(ii, jj, b, cand, layout, m, fn):
    """Apply fn(t_in, t_out, ok, beams) to the pairs (cell, candidate beam) of the cells
    ii (A, 1) x jj (1, B) (absolute float cell indices) and reduce over the candidates.

    cand: 'all' (every beam) or 'near' (the m beams on each side of the cell centre's bearing)."""
    u, v = b["u"], b["v"]
    n = layout["n"]
    if cand == "all":
        bb = {k: (val[None, None, :] if isinstance(val, jax.Array) and val.ndim == 1 else val) for k, val in b.items()}
    else:
        cx = jj + 0.5 - u
        cy = ii + 0.5 - v
        phi = jnp.arctan2(cy, cx) - b["theta"]
        if layout["uniform"] is not None:
            a0, step = layout["uniform"]
            rel = jnp.mod(phi - a0, 2 * math.pi) / step
            pos = jnp.clip(jnp.ceil(rel), 0, n).astype(jnp.int32)
            offs = jnp.arange(-m, m, dtype=jnp.int32)
            idx = jnp.mod(pos[..., None] + offs, n)
        else:
            pos = jnp.searchsorted(jnp.asarray(layout["sorted"]), jnp.mod(phi, 2 * math.pi)).astype(jnp.int32)
            offs = jnp.arange(-m, m, dtype=jnp.int32)
            idx = jnp.asarray(layout["order"])[jnp.mod(pos[..., None] + offs, n)]
        bb = {k: (val[idx] if isinstance(val, jax.Array) and val.ndim == 1 else val) for k, val in b.items()}
    dx, dy = bb["dx"], bb["dy"]
    big = 1e12
    ix = jnp.where(jnp.abs(dx) > 1e-12, 1.0 / jnp.where(dx == 0, 1.0, dx), big)
    iy = jnp.where(jnp.abs(dy) > 1e-12, 1.0 / jnp.where(dy == 0, 1.0, dy), big)
    j3 = jj[..., None]
    i3 = ii[..., None]
    tx1 = (j3 - u) * ix
    tx2 = (j3 + 1.0 - u) * ix
    ty1 = (i3 - v) * iy
    ty2 = (i3 + 1.0 - v) * iy
    t_in = jnp.maximum(jnp.minimum(tx1, tx2), jnp.minimum(ty1, ty2))
    t_out = jnp.minimum(jnp.maximum(tx1, tx2), jnp.maximum(ty1, ty2))
    ok = t_out > jnp.maximum(t_in, 0.0)
    t_out = jnp.minimum(t_out, 1e9)
    t_in = jnp.minimum(t_in, t_out)
    return fn(t_in, t_out, ok, bb, i3, j3)


def _dense_cells(shape, res, b, layout, reach_cells, fn, reducers, fills):
    """Evaluate per-cell reductions over the robot's window: the far cells with their near
    candidate beams, the near patch with every beam. Returns (window start (i0, j0), lengths,
    list of (Lh, Lw) reduced arrays)."""
    h, w = shape
    lh, i0 = _window(h, reach_cells, b["v"])
    lw, j0 = _window(w, reach_cells, b["u"])
    m, p = dense_plan(layout, lh * lw)
    ii = (i0 + jnp.arange(lh, dtype=jnp.int32)).astype(jnp.float32)[:, None]
    jj = (j0 + jnp.arange(lw, dtype=jnp.int32)).astype(jnp.float32)[None, :]

    def reduce(vals):
        return [red(x, axis=-1) for red, x in zip(reducers, vals)]

    if m == 0:
        return (i0, j0), (lh, lw), reduce(_cell_pairs(ii, jj, b, "all", layout, 0, fn))
    out = reduce(_cell_pairs(ii, jj, b, "near", layout, m, fn))
    ph, pw = min(2 * p + 1, lh), min(2 * p + 1, lw)
    vi = jnp.floor(jnp.where(jnp.isfinite(b["v"]), b["v"], 0.0)).astype(jnp.int32)
    uj = jnp.floor(jnp.where(jnp.isfinite(b["u"]), b["u"], 0.0)).astype(jnp.int32)
    pi0 = jnp.clip(vi - p - i0, 0, lh - ph)
    pj0 = jnp.clip(uj - p - j0, 0, lw - pw)
    pii = (i0 + pi0 + jnp.arange(ph, dtype=jnp.int32)).astype(jnp.float32)[:, None]
    pjj = (j0 + pj0 + jnp.arange(pw, dtype=jnp.int32)).astype(jnp.float32)[None, :]
    near = reduce(_cell_pairs(pii, pjj, b, "all", layout, 0, fn))
    out = [jax.lax.dynamic_update_slice(o, q.astype(o.dtype), (pi0, pj0)) for o, q in zip(out, near)]
    return (i0, j0), (lh, lw), out


def _dense_update(grid: OccupancyGrid, pose, ranges, angles, max_range, mode, softness, layout):
    who = "mapping.update"
    res = grid.resolution
    h, w = grid.shape
    rmax, bound = range_and_bound(max_range, who, (h, w), res)
    b = _beams(res, pose, ranges, angles, rmax, mode, softness, grid.l_free, grid.l_occ, h, w)
    b["theta"] = pose[2]
    extra = HIT_OFFSET / res + (2.0 if mode == "soft" else 0.0)  # the kernel: <= 1/2 + 3/2 cells past the hit
    traced = isinstance(rmax, jax.Array)
    reach_cells = None if traced else bound + extra
    l_free, l_occ = grid.l_free, grid.l_occ
    hit_occ = _hit_evidence(mode, l_occ)

    def fn(t_in, t_out, ok, bb, i3, j3):
        o, f = _pair_evidence(t_in, t_out, ok, bb, mode, l_free, l_occ, i3, j3)  # window cells lie in the grid
        is_hit = bb["hok"] & (bb["hi"] == i3) & (bb["hj"] == j3)
        o = jnp.where(is_hit, jnp.maximum(o, hit_occ), o)
        f = jnp.where(is_hit, -_BIG, f)
        return o, f

    (i0, j0), (lh, lw), (o, fcode) = _dense_cells((h, w), res, b, layout, reach_cells, fn, (jnp.max, jnp.min), None)
    if mode == "soft":  # the smooth occupied evidence: 4 cells per beam, one small scatter-max
        kflat, kocc = _hit_kernel(b, l_occ, h, w, i0, j0, lh, lw)
        o = o.reshape(-1).at[kflat.reshape(-1)].max(kocc.reshape(-1), mode="drop").reshape(lh, lw)
    inc, touched = _combine(o, fcode)
    lo = jax.lax.dynamic_slice(grid.log_odds, (i0, j0), (lh, lw))
    new = jnp.where(touched, jnp.clip(lo + inc, grid.l_min, grid.l_max), lo)
    out = jax.lax.dynamic_update_slice(grid.log_odds, new.astype(grid.log_odds.dtype), (i0, j0))
    finite = jnp.all(jnp.isfinite(pose))
    return grid.replace(log_odds=jnp.where(finite, out, jnp.nan))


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
    mode: 'soft' (default, differentiable in pose, through the hits too) or 'hard' (cell indices).
    softness: metres, width of the soft model's free-to-hit transition (default one resolution;
    unused in hard mode).

    Per scan and cell, with O = max over beams of the occupied evidence and F = min over beams of
    the free evidence: a hit cell (the one holding the point 1 mm past some beam's hit) takes O, a
    crossed cell F, a cell only reached past a hit (soft form, at most one cell from the hit) O.

    method: 'dense' (every cell of the robot's window finds the beams that can cross it by index
    arithmetic (uniform angles) or a binary search (others), tests them exactly and reduces: no
    scatter, coalesced reads and writes), 'exact' (the traversal of each beam's cells, reduced by
    scatters or a sort, see `dedup`) or 'auto' ('dense' on GPU / TPU when the angles are concrete at
    trace time, as when closed over; 'exact' on the CPU and for traced angles, see
    `update_method`). The two give the same map up to float rounding (<= 1e-4 in log-odds).
    dedup ('exact' only): 'scatter', 'sort' or 'auto' (by backend).
    A concrete non-finite pose raises ValueError; under jit a non-finite pose makes the whole map
    NaN (never a silent no-op). jit / vmap / grad friendly.
    """
    who = "mapping.update"
    pose, ranges, angles_a = check_scan(pose, ranges, angles, who)
    _check_options(mode, softness, who)
    range_and_bound(max_range, who, grid.shape, grid.resolution)
    _check_pose_value(pose, who)
    if update_method(method, angles) == "dense":
        return _dense_update(grid, pose, ranges, angles_a, max_range, mode, softness, angle_layout(angles))
    out = _exact_update(grid, pose, ranges, angles_a, max_range, mode, softness, dedup)
    return out.replace(log_odds=jnp.where(jnp.all(jnp.isfinite(pose)), out.log_odds, jnp.nan))


def _exact_update(grid, pose, ranges, angles, max_range, mode, softness, dedup):
    flat, occ, free = scan_evidence(grid, pose, ranges, angles, max_range, mode=mode, softness=softness)
    h, w = grid.shape
    n = h * w
    if dedup_method(dedup) == "sort":
        return _update_sorted(grid, flat, occ, free)
    om = grid.scratch[0].at[flat].max(occ, mode="drop")
    fm = grid.scratch[1].at[flat].min(free, mode="drop")
    o = om.at[flat].get(mode="fill", fill_value=0.0)
    f = fm.at[flat].get(mode="fill", fill_value=0.0)
    inc, _ = _combine(o, f)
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
    inc, _ = _combine(o, f)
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
    pose, ranges, angles = check_scan(pose, ranges, angles, who)
    h, w = int(shape[0]), int(shape[1])
    res = float(resolution)
    rmax, bound = range_and_bound(max_range, who, (h, w), res)
    u, v, dx, dy = _beam_frame(pose, angles, res)
    r = jnp.clip(jnp.where(jnp.isfinite(ranges), ranges, rmax), 0.0, rmax)
    hit = r < rmax
    reach = jnp.where(hit, (r + HIT_OFFSET) / res, rmax / res)
    flat, t_in, t_out, ok, _ = _traverse(u, v, dx, dy, reach, num_candidates(bound + HIT_OFFSET / res), h, w)
    seg = jnp.minimum(t_out, reach[:, None]) - jnp.maximum(t_in, 0.0)
    ok = ok & (seg > 0.5 * _TOL)
    return jnp.where(ok, flat, h * w).reshape(-1)


def observed_window(pose, ranges, angles, max_range, shape, resolution: float):
    """The cells of `observed_cells` as a dense mask over the robot's window (no scatter).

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
    b = _beams(res, pose, ranges, angles_a, rmax, "hard", None, -1.0, 1.0, h, w)
    b["theta"] = pose[2]
    b["reach"] = jnp.where(b["hit"], b["rc"] + HIT_OFFSET / res, b["rmc"])
    reach_cells = None if isinstance(rmax, jax.Array) else bound + HIT_OFFSET / res

    def fn(t_in, t_out, ok, bb, i3, j3):
        seg = jnp.minimum(t_out, bb["reach"]) - jnp.maximum(t_in, 0.0)
        return (ok & (seg > 0.5 * _TOL),)

    (i0, j0), _, (obs,) = _dense_cells((h, w), res, b, layout, reach_cells, fn, (jnp.any,), None)
    return (i0, j0), obs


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
