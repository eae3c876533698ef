"""Grid planning: obstacle inflation, wavefront (distance-transform) planning and a path follower.

Grid convention (as `World`): cell (i, j) is the square x in [j*res, (j+1)*res], y in [i*res, (i+1)*res]
metres, centre ((j + 0.5) * res, (i + 0.5) * res); row i grows with y. Everything is a pure JAX function
of plain arrays with static shapes, so it works under `jit` and `vmap` (a batch of maps, goals or poses).

`wavefront` is a Bellman-Ford relaxation over the 8-connected (or 4-connected) cell graph, edge costs
res (orthogonal) and sqrt(2) * res (diagonal) metres, iterated to its fixed point inside a
`lax.while_loop` (capped at `max_iters`): the result equals Dijkstra's distances on the same graph.
"""
from __future__ import annotations

import math

import jax
import jax.numpy as jnp
from jax import lax

from .._geometry import world_to_cell, wrap_angle

__all__ = ["inflate", "obstacle_grid", "cell_mask", "point_mask", "wavefront", "path_length", "follow", "field_value",
           "descent_step", "steer_to"]

SQRT2 = math.sqrt(2.0)
_ORTH = ((-1, 0), (1, 0), (0, -1), (0, 1))
_DIAG = ((-1, -1), (-1, 1), (1, -1), (1, 1))
_INNER = 4  # relaxation sweeps per convergence check


def _check_grid(name: str, a, ndim: int = 2):
    if a.ndim != ndim:
        raise ValueError(f"{name}: expected a ({'H, W' if ndim == 2 else '...'}) grid, got shape {a.shape}")


def _check_res(name: str, res):
    if not isinstance(res, jax.core.Tracer) and not float(res) > 0:
        raise ValueError(f"{name}: res must be > 0 metres, got {res}")


def _disc_kernel(res: float, radius: float):
    """(2p+1, 2p+1) float32 kernel: 1 where the square of the cell at that offset comes closer than
    `radius` metres to the centre cell's centre."""
    p = max(int(math.ceil(radius / res + 0.5)), 0)
    o = jnp.arange(-p, p + 1, dtype=jnp.float32)
    dx = jnp.maximum(jnp.abs(o) - 0.5, 0.0) * res
    d = jnp.sqrt(dx[:, None] ** 2 + dx[None, :] ** 2)
    return (d < radius).astype(jnp.float32), p


def _dilate(mask, kernel, p: int, border: bool):
    """Binary dilation of (H, W) bool `mask` by a symmetric (2p+1)^2 kernel (cells outside the grid
    count as set when `border`)."""
    if p == 0:
        return mask
    x = jnp.pad(mask.astype(jnp.float32), p, constant_values=1.0 if border else 0.0)
    y = lax.conv_general_dilated(x[None, None], kernel[None, None], (1, 1), "VALID",
                                 precision=lax.Precision.HIGHEST)
    return y[0, 0] > 0.5


def inflate(occupied, res: float, radius: float, border: bool = True) -> jax.Array:
    """Obstacles grown by a robot radius.

    occupied: (H, W) bool, True = obstacle. res: metres per cell. radius: metres (>= 0, static).
    Returns (H, W) bool: True where a disc of `radius` centred on the cell centre would overlap an
    obstacle cell (distance from the centre to the obstacle's square < radius), and, with `border`,
    the grid's edge (outside the grid counts as solid, as in `World`). Obstacle cells stay True.
    """
    occupied = jnp.asarray(occupied, bool)
    _check_grid("inflate", occupied)
    _check_res("inflate", res)
    if not float(radius) >= 0:
        raise ValueError(f"inflate: radius must be >= 0 metres, got {radius}")
    kernel, p = _disc_kernel(float(res), float(radius))
    return _dilate(occupied, kernel, p, border) | occupied


def obstacle_grid(world) -> jax.Array:
    """(H, W) bool true obstacle grid of a `World`: its solid cells plus every cell whose square meets
    a valid object's disc (objects block the robot whatever their base height, as in `step_robot`)."""
    h, w = world.shape
    res = world.resolution
    x0 = jnp.arange(w, dtype=jnp.float32) * res
    y0 = jnp.arange(h, dtype=jnp.float32) * res
    cx, cy = world.obj_xy[:, 0], world.obj_xy[:, 1]
    ex = jnp.maximum(jnp.maximum(x0[None, :] - cx[:, None], cx[:, None] - (x0[None, :] + res)), 0.0)  # (M, W)
    ey = jnp.maximum(jnp.maximum(y0[None, :] - cy[:, None], cy[:, None] - (y0[None, :] + res)), 0.0)  # (M, H)
    r = jnp.where(world.obj_valid, world.obj_radius, -1.0)
    hit = (ey[:, :, None] ** 2 + ex[:, None, :] ** 2) < (r * r)[:, None, None]
    hit = hit & (r > 0)[:, None, None]
    return world.occupancy | jnp.any(hit, axis=0)


def cell_mask(shape: tuple[int, int], ij) -> jax.Array:
    """(H, W) bool goal mask with the cell(s) ij = (2,) or (N, 2) int (row, column) set; cells outside
    the grid are dropped."""
    ij = jnp.asarray(ij, jnp.int32).reshape(-1, 2)
    h, w = shape
    inside = (ij[:, 0] >= 0) & (ij[:, 0] < h) & (ij[:, 1] >= 0) & (ij[:, 1] < w)
    flat = jnp.where(inside, ij[:, 0] * w + ij[:, 1], h * w)
    return jnp.zeros(h * w, bool).at[flat].set(True, mode="drop").reshape(h, w)


def point_mask(shape: tuple[int, int], res: float, xy) -> jax.Array:
    """(H, W) bool goal mask with the cell containing each point xy = (2,) or (N, 2) metres set
    (points outside the grid are dropped)."""
    _check_res("point_mask", res)
    xy = jnp.asarray(xy, jnp.float32).reshape(-1, 2)
    ij = jnp.floor(xy[:, ::-1] / res)
    big = jnp.float32(-1e9)
    ij = jnp.where(jnp.isfinite(ij), ij, big)
    return cell_mask(shape, jnp.clip(ij, -1, 1 << 30).astype(jnp.int32))


def _shift(a, di: int, dj: int, fill):
    """b[i, j] = a[i + di, j + dj] (fill outside)."""
    h, w = a.shape
    p = jnp.pad(a, 1, constant_values=fill)
    return lax.dynamic_slice(p, (1 + di, 1 + dj), (h, w))


def _edges(free, connectivity: int, corner_cutting: bool):
    """[(di, dj, cost in cells, allowed (H, W) bool)] for the moves into each cell from its neighbour at
    offset (di, dj)."""
    moves = [(di, dj, 1.0, None) for di, dj in _ORTH]
    if connectivity == 8:
        for di, dj in _DIAG:
            ok = None if corner_cutting else (_shift(free, di, 0, False) & _shift(free, 0, dj, False))
            moves.append((di, dj, SQRT2, ok))
    return moves


def wavefront(free, goal, res: float, *, connectivity: int = 8, corner_cutting: bool = False,
              max_iters: int | None = None) -> jax.Array:
    """Distance field (metres) from the goal through free space.

    free: (H, W) bool traversable cells (e.g. `~inflate(occupied, res, radius)`). goal: (H, W) bool
    goal cells (see `cell_mask`, `point_mask`); goal cells are sources (0) even when not free.
    res: metres per cell. connectivity 8: moves to the 8 neighbours cost res and sqrt(2) * res; a
    diagonal move needs both cells beside it free unless `corner_cutting`. connectivity 4: moves cost
    res (a breadth-first distance times res). max_iters: cap on relaxation sweeps (None: H * W, always
    enough; the loop stops as soon as nothing changes).
    Returns (H, W) float32: shortest-path length to the nearest goal cell, metres; inf where no path
    exists (blocked cells included).
    """
    free = jnp.asarray(free, bool)
    goal = jnp.asarray(goal, bool)
    _check_grid("wavefront", free)
    if goal.shape != free.shape:
        raise ValueError(f"wavefront: goal {goal.shape} and free {free.shape} must have one shape")
    if connectivity not in (4, 8):
        raise ValueError(f"wavefront: connectivity must be 4 or 8, got {connectivity}")
    _check_res("wavefront", res)
    h, w = free.shape
    cap = h * w if max_iters is None else int(max_iters)
    if cap < 0:
        raise ValueError(f"wavefront: max_iters must be >= 0, got {max_iters}")
    moves = _edges(free, connectivity, corner_cutting)
    upd = free & ~goal
    inf = jnp.float32(jnp.inf)
    d0 = jnp.where(goal, 0.0, inf).astype(jnp.float32)
    res_f = jnp.asarray(res, jnp.float32)

    def sweep(d):
        best = d
        for di, dj, cost, ok in moves:
            c = _shift(d, di, dj, inf) + cost * res_f
            if ok is not None:
                c = jnp.where(ok, c, inf)
            best = jnp.minimum(best, c)
        return jnp.where(upd, best, d)

    def cond(c):
        return c[1] & (c[2] < cap)

    def body(c):
        d, _, it = c
        n = jnp.minimum(_INNER, cap - it)
        e = lax.fori_loop(0, n, lambda _, x: sweep(x), d)
        return e, jnp.any(e != d), it + n

    d, _, _ = lax.while_loop(cond, body, (d0, jnp.bool_(True), jnp.int32(0)))
    return d


def _window(dist, xy, res, half: int):
    """Cells of the (2*half+1)^2 window around the cell of xy: (rows, cols, dist values, distance in
    metres from xy to each cell centre), all flat (n,); cells outside the grid have dist inf."""
    h, w = dist.shape
    i0, j0 = world_to_cell(xy, res)
    o = jnp.arange(-half, half + 1, dtype=jnp.int32)
    ii = (i0 + o[:, None] + 0 * o[None, :]).reshape(-1)
    jj = (j0 + 0 * o[:, None] + o[None, :]).reshape(-1)
    inside = (ii >= 0) & (ii < h) & (jj >= 0) & (jj < w)
    v = jnp.where(inside, dist[jnp.clip(ii, 0, h - 1), jnp.clip(jj, 0, w - 1)], jnp.inf)
    cx = (jj.astype(jnp.float32) + 0.5) * res
    cy = (ii.astype(jnp.float32) + 0.5) * res
    return ii, jj, v, jnp.hypot(cx - xy[0], cy - xy[1])


def path_length(dist, start_xy, res: float, window: int = 1) -> jax.Array:
    """Shortest path length (metres) from a point to the goal of a `wavefront` field.

    dist: (H, W) metres from `wavefront`; start_xy: (2,) metres; res: metres per cell. The path leaves
    the point straight to the centre of a reachable cell of the (2*window+1)^2 block around it and then
    follows the grid: min over that block of dist + |start - centre|. Returns () float32, inf when no
    cell nearby is reachable. (For SPL: success * L / max(L, travelled) with L this length.)
    """
    dist = jnp.asarray(dist, jnp.float32)
    _check_grid("path_length", dist)
    xy = jnp.asarray(start_xy, jnp.float32)
    _, _, v, e = _window(dist, xy, res, int(window))
    return jnp.min(v + e)


def follow(dist, pose, res: float, *, lookahead: float = 0.5, goal_tol: float = 0.1,
           turn_gain: float = 2.0, heading_tol: float = 0.5, slow_radius: float = 0.4,
           window: int = 3, samples: int = 12) -> jax.Array:
    """Path-following controller down the gradient of a `wavefront` distance field.

    dist: (H, W) metres (inf = blocked / unreachable; plan on an inflated grid). pose: (3,) (x, y, theta)
    metres / radians. res: metres per cell. From the reachable cell that best starts a path (the
    `window` block around the robot, as in `path_length`), the controller descends the field cell by
    cell (the neighbour minimising dist + move cost; no diagonal past a blocked cell) for
    round(lookahead / res) steps, and aims at the farthest cell of that descent whose straight segment
    from the robot stays on reachable cells (`samples` checks per segment). Turn-then-drive: angular
    = clip(turn_gain * heading error, -1, 1); linear = cos(error) (slowed within `slow_radius` metres of
    the goal) only while |error| < heading_tol radians, else 0. At the goal (remaining path <= goal_tol
    metres) or with nothing reachable nearby it returns zeros.
    Returns (2,) float32 action (linear, angular) in [-1, 1] for `jaxrobot.robot.step_robot`.
    """
    dist = jnp.asarray(dist, jnp.float32)
    _check_grid("follow", dist)
    _check_res("follow", res)
    if not float(lookahead) > 0:
        raise ValueError(f"follow: lookahead must be > 0 metres, got {lookahead}")
    h, w = dist.shape
    pose = jnp.asarray(pose, jnp.float32)
    xy = pose[:2]
    ii, jj, v, e = _window(dist, xy, res, int(window))
    k = jnp.argmin(v + e)
    remaining = (v + e)[k]
    ci, cj = ii[k], jj[k]

    def val(i, j):
        return field_value(dist, i, j)

    def descend(c, _):
        c = descent_step(dist, c[0], c[1], res)
        return c, jnp.stack(c)

    n = max(int(round(float(lookahead) / float(res))), 1)
    _, path = lax.scan(descend, (ci, cj), None, length=n)  # (n, 2) cells
    path = jnp.concatenate([jnp.stack([ci, cj])[None], path])  # (n + 1, 2)
    centres = (path[:, ::-1].astype(jnp.float32) + 0.5) * res  # (n + 1, 2) x, y
    s = (jnp.arange(samples, dtype=jnp.float32) + 1.0) / samples
    pts = xy[None, None, :] + s[None, :, None] * (centres[:, None, :] - xy[None, None, :])  # (n+1, S, 2)
    pi, pj = world_to_cell(pts, res)
    clear = jnp.all(jnp.isfinite(val(pi, pj)), axis=1)  # (n + 1,)
    clear = clear.at[0].set(True)  # the start cell itself is always a valid aim
    # farthest clear cell along the descent that has every earlier one clear too
    ok = jnp.cumprod(clear.astype(jnp.int32)) > 0
    t = jnp.max(jnp.where(ok, jnp.arange(n + 1), 0))
    target = centres[t]
    slow = jnp.clip(remaining / slow_radius, 0.25, 1.0)
    # already on the aim point (within 1e-6 m): no turn, just the remaining bit of path
    action = steer_to(pose, target, turn_gain=turn_gain, heading_tol=heading_tol, speed=slow, near_tol=1e-6)
    stop = ~jnp.isfinite(remaining) | (remaining <= goal_tol)
    return jnp.where(stop, 0.0, action).astype(jnp.float32)


def field_value(dist, i, j) -> jax.Array:
    """dist[i, j] of an (H, W) field at int32 cells (any shape), inf outside the grid."""
    h, w = dist.shape
    inside = (i >= 0) & (i < h) & (j >= 0) & (j < w)
    return jnp.where(inside, dist[jnp.clip(i, 0, h - 1), jnp.clip(j, 0, w - 1)], jnp.inf)


def descent_step(dist, i, j, res: float):
    """One step down a distance field (H, W) metres from cell (i, j) (() int32 each): the 8-neighbour
    minimising dist + move cost (res or sqrt(2) res metres; no diagonal past a blocked cell), or
    (i, j) itself when no neighbour is lower. Returns (i, j) () int32."""
    offs = jnp.asarray(_ORTH + _DIAG, jnp.int32)  # (8, 2)
    cost = jnp.asarray([1.0] * 4 + [SQRT2] * 4, jnp.float32) * res
    ni, nj = i + offs[:, 0], j + offs[:, 1]
    nv = field_value(dist, ni, nj)
    diag_ok = jnp.isfinite(field_value(dist, ni, j)) & jnp.isfinite(field_value(dist, i, nj))
    nv = jnp.where((jnp.arange(8) < 4) | diag_ok, nv, jnp.inf) + cost
    m = jnp.argmin(nv)
    better = nv[m] - cost[m] < field_value(dist, i, j)
    return jnp.where(better, ni[m], i), jnp.where(better, nj[m], j)


def steer_to(pose, aim, *, turn_gain: float = 2.0, heading_tol: float = 0.5, speed=1.0,
             near_tol: float = 1e-6) -> jax.Array:
    """Turn-then-drive from pose (3,) (x, y metres, theta radians) towards the point `aim` (2,) metres:
    angular = clip(turn_gain * heading error, -1, 1); linear = speed * max(cos(error), 0) while
    |error| < heading_tol radians, else 0; zeros when within `near_tol` metres of the aim.
    Returns (2,) float32 (linear, angular) in [-1, 1] (for speed in [0, 1])."""
    pose = jnp.asarray(pose, jnp.float32)
    d = jnp.asarray(aim, jnp.float32) - pose[:2]
    err = wrap_angle(jnp.arctan2(d[1], d[0]) - pose[2])
    near = jnp.hypot(d[0], d[1]) < near_tol
    ang = jnp.where(near, 0.0, jnp.clip(turn_gain * err, -1.0, 1.0))
    lin = jnp.where((jnp.abs(err) < heading_tol) & ~near, jnp.maximum(jnp.cos(err), 0.0) * speed, 0.0)
    return jnp.stack([lin, ang]).astype(jnp.float32)
