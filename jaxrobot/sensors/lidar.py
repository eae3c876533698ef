"""Exact batched 2D lidar: analytic ray casts against a world's merged boxes and object cylinders.

Every beam is intersected exactly (slab test per box, stable quadratic per cylinder, exit from the
grid's bounds) with a running minimum over primitives. The primitives are unrolled into one fused
elementwise expression (chunks of `CHUNK` inside a `fori_loop` for large worlds), so no
(batch, beams, primitives) array is ever materialised.
"""
from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from .._geometry import EPS, circle_t, device_array, running_min, safe_inv
from ..worlds.types import World

_GROW = 1e-5  # metres: slab widening for beams exactly parallel to an axis (see `lidar`)


def slayo_angles() -> jax.Array:
    """The `slayo` beam layout (13,) in radians relative to the heading, counter-clockwise.

    10 beams spread evenly over the 120 deg in front (-60 deg ... +60 deg, 13.33 deg apart) and 3 over
    the 180 deg behind (at 135, 180 and -135 deg: the centres of three 60 deg sectors of the back
    half, i.e. 90 deg ... 270 deg split in thirds).
    """
    front = np.linspace(-np.pi / 3, np.pi / 3, 10)
    back = np.array([3 * np.pi / 4, np.pi, -3 * np.pi / 4])
    return device_array(np.concatenate([front, back]), np.float32)


def uniform_angles(n: int, fov: float = 2 * math.pi) -> jax.Array:
    """(n,) beam angles in radians spread over `fov` centred on the heading (360 deg: no duplicate)."""
    if n < 1:
        raise ValueError(f"number of beams must be >= 1, got {n}")
    if fov >= 2 * math.pi - 1e-9:
        return device_array(np.linspace(-np.pi, np.pi, n, endpoint=False), np.float32)
    return device_array(np.linspace(-fov / 2, fov / 2, n), np.float32)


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

    Bad inputs: a concrete `max_range` (number or array) with an element <= 0 (or NaN), a `dropout`
    outside [0, 1] or a negative `noise_std` raise ValueError naming the argument. A traced
    `max_range` (a value only known inside `jit` / `vmap`) cannot be checked there: the beams of a
    traced `max_range` <= 0 (or NaN) return NaN, never a plausible-looking 0.
    """
    traced_range = _check_inputs(max_range, noise_std, dropout)
    if (noise_std or dropout) and key is None:
        raise ValueError("lidar noise or dropout needs a `key`")
    pose = jnp.asarray(pose, jnp.float32)
    angles = jnp.asarray(angles, jnp.float32)
    ox = pose[..., 0:1]
    oy = pose[..., 1:2]
    a = pose[..., 2:3] + angles
    dx = jnp.cos(a)
    dy = jnp.sin(a)
    ix = safe_inv(dx)
    iy = safe_inv(dy)
    wx, wy = world.extent
    # exit from the grid rectangle; 0 when the origin is outside it (outside is solid)
    tb = jnp.minimum(jnp.maximum(-ox * ix, (wx - ox) * ix), jnp.maximum(-oy * iy, (wy - oy) * iy))
    inside = (ox >= 0) & (ox <= wx) & (oy >= 0) & (oy <= wy)
    t = jnp.where(inside, jnp.maximum(tb, 0.0), 0.0)
    t = jnp.minimum(t, jnp.asarray(max_range, jnp.float32))

    bmask = world.box_valid
    omask = world.obj_valid
    if height is not None:
        bmask = bmask & (world.box_height >= height) & (height >= 0)
        omask = omask & (world.obj_base <= height) & (world.obj_base + world.obj_height >= height)
        boxes = jnp.where(bmask[:, None], world.boxes, jnp.float32(1e6))  # masked boxes moved far away
    else:
        boxes = world.boxes  # padding boxes already sit at FAR with zero size
    # near / far planes chosen once per ray by the direction's signs (selects, not min/max pairs).
    # A beam exactly parallel to an axis (|d| < EPS, e.g. sin 0 = 0) that lies on a cell's edge must
    # hit the closed cell: for such beams only, the slab on that axis is widened by _GROW metres.
    sx, sy = ix >= 0, iy >= 0
    gx = jnp.where(jnp.abs(dx) < EPS, _GROW * jnp.abs(ix), 0.0)
    gy = jnp.where(jnp.abs(dy) < EPS, _GROW * jnp.abs(iy), 0.0)

    def slab(b):
        tn = jnp.maximum((jnp.where(sx, b[0], b[2]) - ox) * ix - gx, (jnp.where(sy, b[1], b[3]) - oy) * iy - gy)
        tf = jnp.minimum((jnp.where(sx, b[2], b[0]) - ox) * ix + gx, (jnp.where(sy, b[3], b[1]) - oy) * iy + gy)
        return jnp.where((tn <= tf) & (tf >= 0), tn, jnp.inf)  # tn < 0: origin inside, clamped below

    t = jnp.maximum(running_min(slab, (boxes,), boxes.shape[0], t), 0.0)
    rad = jnp.where(omask, world.obj_radius, 0.0)  # radius 0 never hits
    t = running_min(lambda c, r: circle_t(c[0], c[1], r, ox, oy, dx, dy), (world.obj_xy, rad), rad.shape[0], t)

    if noise_std or dropout:
        k1, k2 = jax.random.split(key)
        if noise_std:
            noisy = jnp.clip(t + noise_std * jax.random.normal(k1, t.shape, t.dtype), 0.0, max_range)
            t = jnp.where(t > 0, noisy, t)  # a pose inside a solid cell keeps reading 0
        if dropout:
            t = jnp.where(jax.random.bernoulli(k2, dropout, t.shape), jnp.asarray(max_range, t.dtype), t)
    if traced_range:
        t = jnp.where(jnp.asarray(max_range) > 0, t, jnp.nan)
    return t


def _check_inputs(max_range, noise_std, dropout) -> bool:
    """Eager checks of `lidar`'s arguments (ValueError naming the bad one); True when `max_range` is
    traced (checked by NaN ranges instead)."""
    for name, v in (("noise_std", noise_std), ("dropout", dropout)):
        if isinstance(v, jax.core.Tracer):
            raise ValueError(f"lidar: {name} must be a concrete number (it selects the noise model), got a "
                             "traced value")
    if not float(noise_std) >= 0:
        raise ValueError(f"lidar: noise_std must be >= 0 metres, got {noise_std}")
    if not 0 <= float(dropout) <= 1:
        raise ValueError(f"lidar: dropout must be a probability in [0, 1], got {dropout}")
    if isinstance(max_range, jax.core.Tracer):
        return True
    m = np.asarray(max_range, np.float64)
    if not np.all(m > 0):
        bad = m if m.ndim == 0 else m[~(m > 0)].reshape(-1)[0]
        raise ValueError(f"lidar: max_range must be > 0 metres, got {bad}"
                         + ("" if m.ndim == 0 else f" (in an array of shape {m.shape})"))
    return False
