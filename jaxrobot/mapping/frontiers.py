"""Frontiers of an occupancy map: free cells (p < 0.5) 4-adjacent to unknown cells (p == 0.5),
grouped into 8-connected frontiers (the `max_frontiers` largest, padded) with size and centroid."""
from __future__ import annotations

from typing import TYPE_CHECKING, Any
import jax
import jax.numpy as jnp
from flax import struct

from ..perception.components import component_boxes, component_reduce, label_components


@struct.dataclass
class Frontiers:
    if TYPE_CHECKING:  # flax's struct.dataclass adds `replace` at runtime
        def replace(self, **changes: Any) -> Frontiers: ...
    mask: jax.Array  # (H, W) bool frontier cells
    labels: jax.Array  # (H, W) int32: 0 = not a frontier, k + 1 = cell of frontier slot k
    size: jax.Array  # (K,) int32 cells per frontier, size descending
    centroid: jax.Array  # (K, 2) float32 (x, y) metres of the cell centres' mean
    valid: jax.Array  # (K,) bool, False for padding slots (size 0, centroid 0)


def frontier_mask(prob) -> jax.Array:
    """(H, W) bool: cells with prob < 0.5 that have an unknown (== 0.5) 4-neighbour (off-map is not unknown)."""
    prob = jnp.asarray(prob)
    if prob.ndim != 2:
        raise ValueError(f"frontier_mask: prob must be (H, W), got shape {prob.shape}")
    unk = jnp.pad(prob == 0.5, 1, constant_values=False)
    near = unk[:-2, 1:-1] | unk[2:, 1:-1] | unk[1:-1, :-2] | unk[1:-1, 2:]
    return (prob < 0.5) & near


def frontiers(prob, resolution: float, max_frontiers: int = 16, connectivity: int = 8) -> Frontiers:
    """Connected frontiers of an occupancy probability map prob (H, W) (cell (i, j) centred at
    ((j + 0.5) res, (i + 0.5) res) metres): the `max_frontiers` largest, ordered by size."""
    if int(max_frontiers) < 1:
        raise ValueError(f"frontiers: max_frontiers must be >= 1, got {max_frontiers}")
    if not float(resolution) > 0:
        raise ValueError(f"frontiers: resolution must be > 0 metres, got {resolution}")
    mask = frontier_mask(prob)
    h, w = mask.shape
    lab = label_components(mask, connectivity=connectivity)
    _, size, valid, ids = component_boxes(lab, int(max_frontiers), return_ids=True)
    yy, xx = jnp.meshgrid((jnp.arange(h) + 0.5) * resolution, (jnp.arange(w) + 0.5) * resolution, indexing="ij")
    cx = component_reduce(lab, xx, ids, "mean")
    cy = component_reduce(lab, yy, ids, "mean")
    centroid = jnp.where(valid[:, None], jnp.stack([cx, cy], -1), 0.0).astype(jnp.float32)
    # slot of each cell (labels outside the K largest become 0)
    slot = jnp.zeros((h * w + 1,), jnp.int32).at[jnp.where(valid, ids, h * w + 1)].set(
        jnp.arange(1, int(max_frontiers) + 1, dtype=jnp.int32), mode="drop")
    labels = jnp.where(mask, slot[lab], 0)
    return Frontiers(mask=mask, labels=labels, size=size, centroid=centroid, valid=valid)
