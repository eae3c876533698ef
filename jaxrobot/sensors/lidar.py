"""Exact batched 2D lidar: analytic ray casts against a world's merged boxes and object cylinders.

Every beam is intersected exactly (slab test per box, stable quadratic per cylinder, exit from the
grid's bounds) with a running minimum over primitives. The primitives are unrolled into one fused
elementwise expression (chunks of `_CHUNK` inside a `fori_loop` for large worlds), so no
(batch, beams, primitives) array is ever materialised.
"""
from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from ..worlds.types import World

_CHUNK = 32  # primitives unrolled per loop iteration
_UNROLL_ALL = 96  # worlds with at most this many primitives are unrolled completely
_EPS = 1e-9


def slayo_angles() -> jax.Array:
    """The `slayo` beam layout (13,) in radians relative to the heading, counter-clockwise.

    10 beams spread evenly over the 120 deg in front (-60 deg ... +60 deg, 13.33 deg apart) and 3 over
    the 180 deg behind (at 135, 180 and -135 deg: the centres of three 60 deg sectors of the back
    half, i.e. 90 deg ... 270 deg split in thirds).
    """
    front = np.linspace(-np.pi / 3, np.pi / 3, 10)
    back = np.array([3 * np.pi / 4, np.pi, -3 * np.pi / 4])
    return jnp.asarray(np.concatenate([front, back]), jnp.float32)


def uniform_angles(n: int, fov: float = 2 * math.pi) -> jax.Array:
    """(n,) beam angles in radians spread over `fov` centred on the heading (360 deg: no duplicate)."""
    if n < 1:
        raise ValueError(f"number of beams must be >= 1, got {n}")
    if fov >= 2 * math.pi - 1e-9:
        return jnp.asarray(np.linspace(-np.pi, np.pi, n, endpoint=False), jnp.float32)
    return jnp.asarray(np.linspace(-fov / 2, fov / 2, n), jnp.float32)


def _safe_inv(d):
    d = jnp.where(jnp.abs(d) < _EPS, jnp.where(d < 0, -_EPS, _EPS), d)
    return 1.0 / d


def _box_t(b, ox, oy, ix, iy):
    """Distance along the ray to closed box b = [x0, y0, x1, y1]; inf if missed; 0 if inside."""
    tx1 = (b[0] - ox) * ix
    tx2 = (b[2] - ox) * ix
    ty1 = (b[1] - oy) * iy
    ty2 = (b[3] - oy) * iy
    tnear = jnp.maximum(jnp.minimum(tx1, tx2), jnp.minimum(ty1, ty2))
    tfar = jnp.minimum(jnp.maximum(tx1, tx2), jnp.maximum(ty1, ty2))
    hit = (tnear <= tfar) & (tfar >= 0)
    return jnp.where(hit, jnp.maximum(tnear, 0.0), jnp.inf)


def _cyl_t(c, r, ox, oy, dx, dy):
    """Distance along the ray to the circle (c, r) from outside; inf if missed or origin inside."""
    px = c[0] - ox
    py = c[1] - oy
    b = px * dx + py * dy  # distance along the ray to the closest approach
    qx = px - b * dx
    qy = py - b * dy
    disc = r * r - (qx * qx + qy * qy)  # squared half-chord, stable form
    c2 = px * px + py * py - r * r  # > 0: origin outside
    hit = (disc >= 0) & (c2 > 0) & (b > 0) & (r > 0)
    sd = jnp.sqrt(jnp.where(disc > 0, disc, 1.0))  # guarded so that gradients stay finite
    den = jnp.where(hit, b + jnp.where(disc > 0, sd, 0.0), 1.0)
    return jnp.where(hit, c2 / den, jnp.inf)  # c2 / (b + sqrt(disc)) = b - sqrt(disc), no cancellation


def _running_min(fn, params, n: int, init):
    """min(init, fn(params[0]), ..., fn(params[n-1])) with params a tuple of (n, ...) arrays.

    Padding (for the chunked loop) repeats the last primitive, which leaves the minimum unchanged."""
    if n == 0:
        return init
    if n <= _UNROLL_ALL:
        t = init
        for k in range(n):
            t = jnp.minimum(t, fn(*(p[k] for p in params)))
        return t
    nchunk = -(-n // _CHUNK)
    pad = nchunk * _CHUNK - n

    params = tuple(jnp.concatenate([p, jnp.broadcast_to(p[-1:], (pad,) + p.shape[1:])]) if pad else p
                   for p in params)

    def body(i, t):
        chunk = tuple(jax.lax.dynamic_slice_in_dim(p, i * _CHUNK, _CHUNK) for p in params)
        for k in range(_CHUNK):
            t = jnp.minimum(t, fn(*(p[k] for p in chunk)))
        return t

    return jax.lax.fori_loop(0, nchunk, body, init)


def lidar(world: World, pose, angles, max_range, *, height=None, noise_std: float = 0.0,
          dropout: float = 0.0, key=None) -> jax.Array:
    """Exact planar lidar scan.

    world: a `World` (unbatched; vmap for a batch of worlds). pose: (..., 3) = (x, y, theta) in metres
    and radians, theta counter-clockwise from +x (leading dims broadcast). angles: (N,) beam angles
    relative to the heading, radians. max_range: metres (> 0).
    Returns (..., N) float32: distance in metres from (x, y) to the first solid cell or object along
    each beam, `max_range` where nothing is closer, 0 when (x, y) is inside a solid cell or outside
    the grid. By default every solid cell and object blocks the beam; `height` (metres) keeps only
    blocks and objects spanning that height. A pose inside an object's disc is not blocked by it.
    noise_std: Gaussian range noise (metres); dropout: probability that a beam returns `max_range`;
    both need `key` (a PRNGKey array or typed key) and are off by default. Differentiable in `pose`.
    """
    if isinstance(max_range, (int, float)) and not max_range > 0:
        raise ValueError(f"max_range must be > 0 metres, got {max_range}")
    if (noise_std or dropout) and key is None:
        raise ValueError("lidar noise or dropout needs a `key`")
    pose = jnp.asarray(pose, jnp.float32)
    angles = jnp.asarray(angles, jnp.float32)
    ox = pose[..., 0:1]
    oy = pose[..., 1:2]
    a = pose[..., 2:3] + angles
    dx = jnp.cos(a)
    dy = jnp.sin(a)
    ix = _safe_inv(dx)
    iy = _safe_inv(dy)
    wx, wy = world.extent
    # exit from the grid rectangle; 0 when the origin is outside it (outside is solid)
    tb = jnp.minimum(jnp.maximum(-ox * ix, (wx - ox) * ix), jnp.maximum(-oy * iy, (wy - oy) * iy))
    inside = (ox >= 0) & (ox <= wx) & (oy >= 0) & (oy <= wy)
    t = jnp.where(inside, jnp.maximum(tb, 0.0), 0.0)
    t = jnp.minimum(t, jnp.asarray(max_range, jnp.float32))

    boxes = world.boxes
    bmask = world.box_valid
    omask = world.obj_valid
    if height is not None:
        bmask = bmask & (world.box_height >= height) & (height >= 0)
        omask = omask & (world.obj_base <= height) & (world.obj_base + world.obj_height >= height)
    boxes = jnp.where(bmask[:, None], boxes, jnp.float32(1e6))  # masked boxes moved far away
    t = _running_min(lambda b: _box_t(b, ox, oy, ix, iy), (boxes,), boxes.shape[0], t)
    rad = jnp.where(omask, world.obj_radius, 0.0)  # radius 0 never hits
    t = _running_min(lambda c, r: _cyl_t(c, r, ox, oy, dx, dy), (world.obj_xy, rad), rad.shape[0], t)

    if noise_std or dropout:
        k1, k2 = jax.random.split(key)
        if noise_std:
            t = jnp.clip(t + noise_std * jax.random.normal(k1, t.shape, t.dtype), 0.0, max_range)
        if dropout:
            t = jnp.where(jax.random.bernoulli(k2, dropout, t.shape), jnp.asarray(max_range, t.dtype), t)
    return t
