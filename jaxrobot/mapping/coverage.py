"""Camera coverage map: how often each cell has been seen by the camera.

A cell is seen in a step when it lies inside the camera's horizontal field of view and is visible:
rays like the lidar's, spread over the hfov, are cast up to `visible_range`; every cell a ray
crosses up to its hit, and the hit cell, counts as seen (once per step however many rays see it).
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Any
import math

import jax
import jax.numpy as jnp
from flax import struct

from ..sensors.lidar import lidar, uniform_angles
from ..worlds.types import World
from .occupancy import dedup_method, observed_cells, observed_window, unique_first, unique_sorted, update_method


@struct.dataclass
class CoverageState:
    """Camera sightings per cell and the running number of cells seen (reset with `init`)."""
    if TYPE_CHECKING:  # flax's struct.dataclass adds `replace` at runtime
        def replace(self, **changes: Any) -> CoverageState: ...
    counts: jax.Array  # (H, W) int32: number of steps in which each cell was seen
    seen: jax.Array  # () int32: number of cells with count > 0 (exact running sum)
    resolution: float = struct.field(pytree_node=False, default=0.05)  # metres per cell

    @property
    def fraction(self) -> jax.Array:
        """() float32 fraction of the map's cells seen at least once (from the running count)."""
        return self.seen.astype(jnp.float32) / self.counts.size


def init(shape, resolution: float) -> CoverageState:
    """All-zero coverage map of `shape` (H, W) cells of `resolution` metres."""
    shape = tuple(int(s) for s in shape)
    if len(shape) != 2 or min(shape) < 1:
        raise ValueError(f"coverage.init: shape must be (H, W) with H, W >= 1, got {shape}")
    if not float(resolution) > 0:
        raise ValueError(f"coverage.init: resolution must be > 0 metres, got {resolution}")
    return CoverageState(counts=jnp.zeros(shape, jnp.int32), seen=jnp.zeros((), jnp.int32),
                         resolution=float(resolution))


def update(state: CoverageState, pose, ranges, angles, visible_range, *, method: str = "auto",
           dedup: str = "auto") -> CoverageState:
    """Count the cells seen by rays (ranges (N,) metres at angles (N,) radians relative to the
    heading, from pose (3,)) up to `visible_range` metres (static float): +1 per cell per call.

    Only the cells the rays reach are read and written. method: 'dense' (a mask over a window
    bounded by the scan, no scatter), 'exact' (the traversal's cell list) or 'auto' (see
    `occupancy.update_method`); dedup ('exact' only, see `occupancy.dedup_method`). The counts are
    the same for every choice."""
    h, w = state.counts.shape
    r = jnp.minimum(jnp.asarray(ranges, jnp.float32), visible_range)
    if update_method(method, angles) == "dense":
        (i0, j0), obs = observed_window(pose, r, angles, visible_range, (h, w), state.resolution)
        old = jax.lax.dynamic_slice(state.counts, (i0, j0), obs.shape)
        counts = jax.lax.dynamic_update_slice(state.counts, old + obs.astype(jnp.int32), (i0, j0))
        return state.replace(counts=counts, seen=state.seen + jnp.sum(obs & (old == 0)))
    flat = observed_cells(pose, r, angles, visible_range, (h, w), state.resolution)
    if dedup_method(dedup) == "sort":
        flat, first = unique_sorted(flat, h * w)
    else:  # a temporary buffer (not carried in the state)
        first, _ = unique_first(flat, jnp.zeros((h * w,), jnp.int32))
    cnt = state.counts.reshape(-1)
    old = cnt.at[flat].get(mode="fill", fill_value=1)
    dseen = jnp.sum(first & (old == 0))
    cnt = cnt.at[flat].add(first.astype(jnp.int32), mode="drop")
    return state.replace(counts=cnt.reshape(h, w), seen=state.seen + dseen)


def observe(state: CoverageState, world: World, pose, hfov: float = math.radians(60.0), num_rays: int = 64,
            visible_range: float = 4.0) -> CoverageState:
    """Cast `num_rays` exact rays over the camera's horizontal field of view `hfov` (radians) from
    pose (3,) against `world` and count the visible cells up to `visible_range` metres."""
    if not 0 < hfov <= 2 * math.pi:
        raise ValueError(f"coverage.observe: hfov must be in (0, 2 pi] radians, got {hfov}")
    if visible_range <= 0:
        raise ValueError(f"coverage.observe: visible_range must be > 0 metres, got {visible_range}")
    ang = uniform_angles(num_rays, hfov)
    return update(state, pose, lidar(world, pose, ang, visible_range), ang, visible_range)


def coverage_fraction(state: CoverageState, mask=None) -> jax.Array:
    """() float32 fraction of cells seen at least once (among `mask` (H, W) bool cells if given)."""
    seen = state.counts > 0
    if mask is None:
        return jnp.mean(seen.astype(jnp.float32))
    mask = jnp.asarray(mask, bool)
    return jnp.sum(seen & mask) / jnp.maximum(jnp.sum(mask), 1)
