"""The exploration map of SLAYO-RL (Montes et al., Eq. 1-2): uint8 observation counts and R_exp.

Each update increments (saturating at 255) by `step` every cell the mapping lidar observes this
step: cells its beams cross up to the hit and the hit cell (see `occupancy.observed_cells`), each
cell at most once per update. The running sum of the counts is carried as an exact integer, so

    Map_exp^t = sum_n Pixel[n] / 255 / MapSize      (Eq. 1)
    R_exp     = Map_exp^t - Map_exp^(t-1)           (Eq. 2)

are obtained from the touched cells only (no sum over the whole map). The mapping lidar is meant to
cover about the camera's field of view: `mapping_angles(n, fov)` gives such a layout (default 60 deg).
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Any
import math

import jax
import jax.numpy as jnp
from flax import struct

from ..sensors.lidar import uniform_angles
from .occupancy import dedup_method, observed_cells, observed_window, unique_first, unique_sorted, update_method


@struct.dataclass
class ExplorationState:
    """Exploration counts and their running sums (reset with `init` each episode)."""
    if TYPE_CHECKING:  # flax's struct.dataclass adds `replace` at runtime
        def replace(self, **changes: Any) -> ExplorationState: ...

    counts: jax.Array  # (H, W) uint8, 0 ... 255
    total: jax.Array  # () int32, sum of counts (exact)
    seen: jax.Array  # () int32, number of cells with count > 0
    resolution: float = struct.field(pytree_node=False, default=0.05)  # metres per cell
    step: int = struct.field(pytree_node=False, default=25)  # count added per observation

    @property
    def map_exp(self) -> jax.Array:
        """() float32 Map_exp (Eq. 1): mean count / 255, in [0, 1]."""
        return map_exp(self)

    @property
    def coverage(self) -> jax.Array:
        """() float32 fraction of the map's cells observed at least once."""
        return coverage(self)


def init(shape, resolution: float, step: int = 25) -> ExplorationState:
    """All-zero exploration map of `shape` (H, W) cells of `resolution` metres; `step` in 1 ... 255
    is added (saturating at 255) to a cell each update that observes it."""
    shape = tuple(int(s) for s in shape)
    if len(shape) != 2 or min(shape) < 1:
        raise ValueError(f"exploration.init: shape must be (H, W) with H, W >= 1, got {shape}")
    if not float(resolution) > 0:
        raise ValueError(f"exploration.init: resolution must be > 0 metres, got {resolution}")
    if not (isinstance(step, int) and 1 <= step <= 255):
        raise ValueError(f"exploration.init: step must be an int in [1, 255], got {step!r}")
    if shape[0] * shape[1] * 255 >= 2 ** 31:
        raise ValueError(f"exploration.init: map {shape} too large for an int32 running sum")
    return ExplorationState(counts=jnp.zeros(shape, jnp.uint8), total=jnp.zeros((), jnp.int32),
                            seen=jnp.zeros((), jnp.int32), resolution=float(resolution), step=int(step))


def map_exp(state: ExplorationState) -> jax.Array:
    """() float32 Map_exp (Eq. 1) = sum(counts) / 255 / MapSize, from the running integer sum."""
    return state.total.astype(jnp.float32) / (255.0 * state.counts.size)


def coverage(state: ExplorationState) -> jax.Array:
    """() float32 fraction of cells observed at least once."""
    return state.seen.astype(jnp.float32) / state.counts.size


def mapping_angles(n: int = 32, fov: float = math.radians(60.0)) -> jax.Array:
    """(n,) beam angles (radians, relative to the heading) of a mapping lidar spanning `fov`."""
    return uniform_angles(n, fov)


def update(state: ExplorationState, pose, ranges, angles, max_range, *, method: str = "auto",
           dedup: str = "auto") -> tuple[ExplorationState, jax.Array]:
    """Add one mapping-lidar scan; returns (new state, R_exp () float32 (Eq. 2)).

    pose: (3,) metres / radians; ranges, angles: (N,) metres / radians relative to the heading
    (range >= max_range: no hit); max_range: metres (a Python float is cheapest). jit / vmap
    friendly. method: 'dense' (a mask of the observed cells over a window bounded by the scan, no
    scatter), 'exact' (the traversal's cell list; only the observed cells are read and written) or 'auto'
    ('dense' for concrete angles, see `occupancy.update_method`); the counts are the same.
    dedup ('exact' only): how repeated cells are counted once ('auto', 'scatter' or 'sort', see
    `occupancy.dedup_method`; the results are identical).
    """
    h, w = state.counts.shape
    if update_method(method, angles) == "dense":
        (i0, j0), obs = observed_window(pose, ranges, angles, max_range, (h, w), state.resolution)
        old = jax.lax.dynamic_slice(state.counts, (i0, j0), obs.shape).astype(jnp.int32)
        new = jnp.where(obs, jnp.minimum(old + state.step, 255), old)
        dsum = jnp.sum(new - old)
        dseen = jnp.sum(obs & (old == 0))
        counts = jax.lax.dynamic_update_slice(state.counts, new.astype(jnp.uint8), (i0, j0))
        out = state.replace(counts=counts, total=state.total + dsum, seen=state.seen + dseen)
        return out, dsum.astype(jnp.float32) / (255.0 * h * w)
    flat = observed_cells(pose, ranges, angles, max_range, (h, w), state.resolution)
    if dedup_method(dedup) == "sort":
        flat, first = unique_sorted(flat, h * w)
    else:  # a temporary buffer (not carried in the state)
        first, _ = unique_first(flat, jnp.zeros((h * w,), jnp.int32))
    cnt = state.counts.reshape(-1)
    old = cnt.at[flat].get(mode="fill", fill_value=0).astype(jnp.int32)
    new = jnp.minimum(old + state.step, 255)
    dsum = jnp.sum(jnp.where(first, new - old, 0))
    dseen = jnp.sum(first & (old == 0))
    cnt = cnt.at[flat].set(new.astype(jnp.uint8), mode="drop")  # copies of a cell agree
    out = state.replace(counts=cnt.reshape(h, w), total=state.total + dsum, seen=state.seen + dseen)
    return out, dsum.astype(jnp.float32) / (255.0 * h * w)
