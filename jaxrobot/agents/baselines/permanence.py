"""Object permanence (Curious George, Meger et al. 2008, section IV-D): per potential object, a
histogram over viewing directions in [0, 2 pi); every view votes for nearby angles, and the next
view is taken from the direction with the lowest score (iterated greedy: roughly uniform coverage
of viewing angles).

A viewing direction is the bearing from the object to the camera, atan2(y_cam - y_obj,
x_cam - x_obj), wrapped to [0, 2 pi). Bin b covers [2 pi b / B, 2 pi (b + 1) / B) and is centred at
2 pi (b + 0.5) / B. A view at angle a adds exp(kappa (cos(centre_b - a) - 1)) to every bin b (a von
Mises vote: 1 at the view's own direction, falling off with the angle; kappa = 0 votes uniformly).

`viewpoint_candidates` turns the histogram into places to stand: for each bin, the point at
`distance` metres from the object in the bin's direction; `choose_viewpoint` picks the candidate of
lowest histogram score among those on reachable free cells (ties: the shorter path).
"""
from __future__ import annotations

import jax
import jax.numpy as jnp

from ..._geometry import world_to_cell

__all__ = ["view_angle", "bin_centres", "view_histogram_update", "best_view_angle", "angle_spread",
           "viewpoint_candidates", "choose_viewpoint"]

TWO_PI = 2.0 * 3.141592653589793


def view_angle(obj_xy, cam_xy) -> jax.Array:
    """Viewing direction(s) in [0, 2 pi): bearing from obj_xy (..., 2) to cam_xy (..., 2), metres."""
    d = jnp.asarray(cam_xy, jnp.float32) - jnp.asarray(obj_xy, jnp.float32)
    return jnp.mod(jnp.arctan2(d[..., 1], d[..., 0]), TWO_PI)


def bin_centres(bins: int) -> jax.Array:
    """(bins,) float32 bin centre angles 2 pi (b + 0.5) / bins, radians."""
    if int(bins) < 1:
        raise ValueError(f"bin_centres: bins must be >= 1, got {bins}")
    return (TWO_PI * (jnp.arange(int(bins), dtype=jnp.float32) + 0.5) / int(bins)).astype(jnp.float32)


def view_histogram_update(hist, obj_xy, pose, seen, kappa: float = 2.0) -> jax.Array:
    """Add the votes of one view to the histograms of the objects it saw.

    hist: (P, B) float32 view histograms of P potential objects. obj_xy: (P, 2) metres. pose: (3,)
    or (2,) camera position (x, y metres). seen: (P,) bool objects seen in this view (others keep
    their histogram). kappa: von Mises concentration of the vote (>= 0). Returns (P, B) float32.
    """
    hist = jnp.asarray(hist, jnp.float32)
    if hist.ndim != 2:
        raise ValueError(f"view_histogram_update: hist must be (P, B), got shape {hist.shape}")
    if kappa < 0:
        raise ValueError(f"view_histogram_update: kappa must be >= 0, got {kappa}")
    a = view_angle(obj_xy, jnp.asarray(pose, jnp.float32)[None, :2])  # (P,)
    c = bin_centres(hist.shape[1])
    vote = jnp.exp(kappa * (jnp.cos(c[None, :] - a[:, None]) - 1.0))
    return hist + jnp.where(jnp.asarray(seen, bool)[:, None], vote, 0.0)


def best_view_angle(hist) -> tuple[jax.Array, jax.Array]:
    """The favoured next viewing direction: the centre of the lowest-scoring bin (first on ties).

    hist: (..., B). Returns (angle (...) float32 radians in [0, 2 pi), bin (...) int32)."""
    hist = jnp.asarray(hist, jnp.float32)
    b = jnp.argmin(hist, axis=-1).astype(jnp.int32)
    return bin_centres(hist.shape[-1])[b], b


def angle_spread(angles, valid) -> jax.Array:
    """Angular spread of a set of directions: 2 pi minus the largest gap between circularly
    consecutive angles, i.e. the length (radians) of the shortest arc holding them all.

    angles: (..., N) radians (any range); valid: (..., N) bool. Returns (...) float32 in [0, 2 pi):
    0 for fewer than two valid angles (or all equal)."""
    a = jnp.mod(jnp.asarray(angles, jnp.float32), TWO_PI)
    valid = jnp.asarray(valid, bool)
    n = jnp.sum(valid, axis=-1)
    s = jnp.sort(jnp.where(valid, a, jnp.inf), axis=-1)
    first = s[..., :1]
    nxt = jnp.concatenate([s[..., 1:], first + TWO_PI], axis=-1)
    idx = jnp.arange(a.shape[-1])
    # gap after each sorted valid angle: to the next valid one, the last one wraps to the first
    last = (idx == (n[..., None] - 1))
    gap = jnp.where(last, first + TWO_PI - s, nxt - s)
    gap = jnp.where(idx < n[..., None], gap, -jnp.inf)
    spread = TWO_PI - jnp.max(gap, axis=-1)
    return jnp.where(n >= 2, jnp.maximum(spread, 0.0), 0.0).astype(jnp.float32)


def viewpoint_candidates(obj_xy, bins: int, distance: float) -> jax.Array:
    """(..., B, 2) float32 points at `distance` metres from obj_xy (..., 2) in each bin's direction."""
    c = bin_centres(bins)
    o = jnp.asarray(obj_xy, jnp.float32)[..., None, :]
    return o + distance * jnp.stack([jnp.cos(c), jnp.sin(c)], -1)


def choose_viewpoint(hist, obj_xy, distance: float, free, dist, res: float, path_weight: float = 0.0):
    """Where to stand for the next view of one object.

    hist: (B,) its view histogram; obj_xy: (2,) metres; distance: metres from the object; free:
    (H, W) bool traversable cells; dist: (H, W) metres from the robot (`frontier.robot_field`);
    res: metres per cell. Candidates (`viewpoint_candidates`) on a free cell with finite dist score
    hist[b] + path_weight * dist[cell]; the lowest wins (ties: fewer metres of path).
    Returns (xy (2,) float32 metres, cell (2,) int32 (row, col), bin () int32, ok () bool: some
    candidate was usable)."""
    hist = jnp.asarray(hist, jnp.float32)
    free = jnp.asarray(free, bool)
    dist = jnp.asarray(dist, jnp.float32)
    pts = viewpoint_candidates(obj_xy, hist.shape[0], distance)  # (B, 2)
    h, w = free.shape
    i, j = world_to_cell(pts, res)
    inside = (i >= 0) & (i < h) & (j >= 0) & (j < w)
    ci, cj = jnp.clip(i, 0, h - 1), jnp.clip(j, 0, w - 1)
    d = dist[ci, cj]
    ok = inside & free[ci, cj] & jnp.isfinite(d)
    score = jnp.where(ok, hist + path_weight * jnp.where(ok, d, 0.0), jnp.inf)
    best = jnp.min(score)
    tie = ok & (score <= best + 1e-6)
    b = jnp.argmin(jnp.where(tie, d, jnp.inf)).astype(jnp.int32)
    return pts[b], jnp.stack([ci[b], cj[b]]).astype(jnp.int32), b, jnp.any(ok)
