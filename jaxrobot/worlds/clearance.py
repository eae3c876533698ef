"""Clearance of points in a world: the distance to the nearest solid cell, grid edge or object."""
from __future__ import annotations

import jax
import jax.numpy as jnp

from .types import World

__all__ = ["clearance", "clearance_xy"]


def clearance(world: World, xy, ignore_targets: bool = False) -> jax.Array:
    """Distance in metres from point(s) xy (..., 2) to the nearest solid cell, grid edge or object surface.

    Negative inside an object (its depth), 0 inside a solid cell or outside the grid. A body of radius r
    at xy overlaps nothing exactly when clearance >= r.
    """
    xy = jnp.asarray(xy, jnp.float32)
    return clearance_xy(world, xy[..., 0], xy[..., 1], ignore_targets)


def clearance_xy(world: World, x, y, ignore_targets: bool = False) -> jax.Array:
    """`clearance` of points given as coordinate arrays x, y (broadcastable, metres) -> metres."""
    # Vectorised over primitives with a min-reduce: the reduction materialises each stage, so XLA
    # does not fuse (and recompute) a whole chained stage into every use of its output, which made
    # an unrolled form compile for minutes. Robot code touches few points, so (K,) arrays are cheap.
    x = jnp.asarray(x)[..., None]
    y = jnp.asarray(y)[..., None]
    wx, wy = world.extent
    d = jnp.maximum(jnp.minimum(jnp.minimum(x, wx - x), jnp.minimum(y, wy - y)), 0.0)[..., 0]
    b = world.boxes
    ex = jnp.maximum(jnp.maximum(b[:, 0] - x, x - b[:, 2]), 0.0)
    ey = jnp.maximum(jnp.maximum(b[:, 1] - y, y - b[:, 3]), 0.0)
    db = jnp.where(world.box_valid, jnp.sqrt(ex * ex + ey * ey + 1e-20), jnp.inf)
    valid = world.obj_valid & ~world.obj_target if ignore_targets else world.obj_valid
    ddx, ddy = x - world.obj_xy[:, 0], y - world.obj_xy[:, 1]
    do = jnp.where(valid, jnp.sqrt(ddx * ddx + ddy * ddy + 1e-20) - world.obj_radius, jnp.inf)
    return jnp.minimum(d, jnp.minimum(jnp.min(db, -1, initial=jnp.inf), jnp.min(do, -1, initial=jnp.inf)))
