"""Exact 2D ray-primitive intersections shared by the lidar and the robot's swept collision, and
angle wrapping and the world-to-cell conversion of grids."""
from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

CHUNK = 32  # primitives unrolled per loop iteration
UNROLL_ALL = 96  # at most this many primitives are unrolled completely
EPS = 1e-9  # |direction component| below which a ray counts as parallel to that axis


def device_array(x, dtype=None) -> jax.Array:
    """A host value (numpy array, list, scalar) as a device array, by one transfer: no program is
    compiled (`jnp.asarray` of a numpy array compiles a small one per shape and dtype, which adds up
    in an env's construction, most on a GPU). dtype: numpy dtype to convert to on the host first;
    float64 / int64 become float32 / int32 (x64 off)."""
    a = np.asarray(x) if dtype is None else np.asarray(x, dtype)
    return jax.device_put(a)


def wrap_angle(a):
    """Angle(s) wrapped to [-pi, pi) (radians, any shape): floats, numpy and JAX arrays alike."""
    return (a + jnp.pi) % (2 * jnp.pi) - jnp.pi


def world_to_cell(xy, res: float, shape=None):
    """(i, j) int32 grid cell (row, column) of point(s) xy (..., 2) metres on square cells of `res`
    metres, cell (i, j) covering [j res, (j + 1) res) x [i res, (i + 1) res): i = floor(y / res),
    j = floor(x / res); clipped to the grid when `shape` (H, W) is given."""
    xy = jnp.asarray(xy)
    i = jnp.floor(xy[..., 1] / res).astype(jnp.int32)
    j = jnp.floor(xy[..., 0] / res).astype(jnp.int32)
    if shape is not None:
        i, j = jnp.clip(i, 0, shape[0] - 1), jnp.clip(j, 0, shape[1] - 1)
    return i, j


def safe_inv(d):
    """1 / d with |d| raised to at least EPS (keeping its sign; 0 counts as positive)."""
    d = jnp.where(jnp.abs(d) < EPS, jnp.where(d < 0, -EPS, EPS), d)
    return 1.0 / d


def box_t(x0, y0, x1, y1, ox, oy, ix, iy, strict: bool = False):
    """Distance along the ray (origin ox, oy; inverse direction ix, iy) to the closed box
    [x0, x1] x [y0, y1]; inf if missed; 0 if the origin is inside. `strict`: an origin on the
    boundary moving outwards does not hit (for sweeping bodies that touch a wall)."""
    tx1 = (x0 - ox) * ix
    tx2 = (x1 - ox) * ix
    ty1 = (y0 - oy) * iy
    ty2 = (y1 - oy) * iy
    tnear = jnp.maximum(jnp.minimum(tx1, tx2), jnp.minimum(ty1, ty2))
    tfar = jnp.minimum(jnp.maximum(tx1, tx2), jnp.maximum(ty1, ty2))
    hit = (tnear <= tfar) & ((tfar > 0) if strict else (tfar >= 0))
    return jnp.where(hit, jnp.maximum(tnear, 0.0), jnp.inf)


def circle_t(cx, cy, r, ox, oy, dx, dy):
    """Distance along the ray to the circle (c, r) from outside; inf if missed or origin inside."""
    px = cx - ox
    py = cy - oy
    b = px * dx + py * dy  # distance along the ray to the closest approach
    qx = px - b * dx
    qy = py - b * dy
    disc = r * r - (qx * qx + qy * qy)  # squared half-chord, stable form
    c2 = px * px + py * py - r * r  # > 0: origin outside
    hit = (disc >= 0) & (c2 > 0) & (b > 0) & (r > 0)
    sd = jnp.sqrt(jnp.where(disc > 0, disc, 1.0))  # guarded so that gradients stay finite
    den = jnp.where(hit, b + jnp.where(disc > 0, sd, 0.0), 1.0)
    return jnp.where(hit, c2 / den, jnp.inf)  # c2 / (b + sqrt(disc)) = b - sqrt(disc), no cancellation


def running_min(fn, params, n: int, init):
    """min(init, fn(params[0]), ..., fn(params[n-1])) with params a tuple of (n, ...) arrays.

    Padding (for the chunked loop) repeats the last primitive, which leaves the minimum unchanged."""
    if n == 0:
        return init
    if n <= UNROLL_ALL:
        t = init
        for k in range(n):
            t = jnp.minimum(t, fn(*(p[k] for p in params)))
        return t
    nchunk = -(-n // CHUNK)
    pad = nchunk * CHUNK - n

    params = tuple(jnp.concatenate([p, jnp.broadcast_to(p[-1:], (pad,) + p.shape[1:])]) if pad else p
                   for p in params)

    def body(i, t):
        chunk = tuple(jax.lax.dynamic_slice_in_dim(p, i * CHUNK, CHUNK) for p in params)
        for k in range(CHUNK):
            t = jnp.minimum(t, fn(*(p[k] for p in chunk)))
        return t

    return jax.lax.fori_loop(0, nchunk, body, init)
