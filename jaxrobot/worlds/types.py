"""The `World` pytree: a static 2.5D occupancy grid, its merged boxes and padded objects."""
from __future__ import annotations

from typing import TYPE_CHECKING, Any, cast
import jax
import numpy as np
from flax import struct

from .._geometry import device_array

# Coordinates given to padding boxes: far outside any world, so that no ray or body reaches them.
FAR = 1.0e6
DEFAULT_WALL_HEIGHT = 2.5  # metres
DEFAULT_WALL_COLOR = (200, 200, 200)


@struct.dataclass
class World:
    """A static world. Every array has a fixed shape so that batches of worlds can be vmapped.

    Grid convention: cell (i, j) is the closed square x in [j*res, (j+1)*res], y in [i*res, (i+1)*res]
    (metres); row index i grows with y. Everything outside the grid is solid and infinitely tall.
    Object k (in the order added) gets label 2 + k in camera label images.
    """
    if TYPE_CHECKING:  # flax's struct.dataclass adds `replace` at runtime
        def replace(self, **changes: Any) -> World: ...

    occupancy: jax.Array  # (H, W) bool, True = solid cell
    heights: jax.Array  # (H, W) float32, block height of each cell in metres (0 for free cells)
    colors: jax.Array  # (H, W, 3) uint8, RGB colour of each cell
    # (K, 4) float32 [x0, y0, x1, y1] metres: the solids that sensors, collision and clearance see; the
    # solid cells merged into rectangles (generators, `from_grid`), or exact boxes whose faces may lie
    # off the grid (`boxes_world`, `from_mjcf`; the grid then marks every cell a box overlaps)
    boxes: jax.Array
    box_height: jax.Array  # (K,) float32 metres, top of each box (bottom is the floor, z = 0)
    box_color: jax.Array  # (K, 3) uint8
    box_valid: jax.Array  # (K,) bool, False for padding (padding boxes sit at FAR, zero size)
    obj_xy: jax.Array  # (M, 2) float32 metres, centre of each vertical cylinder
    obj_radius: jax.Array  # (M,) float32 metres
    obj_height: jax.Array  # (M,) float32 metres, cylinder height
    obj_base: jax.Array  # (M,) float32 metres, bottom of the cylinder (0 on the floor)
    obj_color: jax.Array  # (M, 3) uint8
    obj_target: jax.Array  # (M,) bool
    obj_valid: jax.Array  # (M,) bool, False for padding
    resolution: float = struct.field(pytree_node=False, default=0.05)  # metres per cell

    @property
    def shape(self) -> tuple[int, int]:
        """(H, W) of the grid."""
        return cast(tuple[int, int], self.occupancy.shape[-2:])

    @property
    def extent(self) -> tuple[float, float]:
        """(width, height) of the grid in metres: x in [0, width], y in [0, height]."""
        h, w = self.shape
        return (w * self.resolution, h * self.resolution)

    @property
    def num_boxes(self) -> int:
        return self.boxes.shape[-2]

    @property
    def num_objects(self) -> int:
        return self.obj_xy.shape[-2]


def stack_worlds(worlds: list[World]) -> World:
    """Stack worlds of one shape into a batched World with a leading axis (N, ...)."""
    if not worlds:
        raise ValueError("stack_worlds: need at least one world")
    res = {w.resolution for w in worlds}
    if len(res) != 1:
        raise ValueError(f"stack_worlds: worlds have different resolutions {sorted(res)}")
    shapes = {jax.tree_util.tree_map(lambda a: a.shape, w).__repr__() for w in worlds}
    if len(shapes) != 1:
        raise ValueError("stack_worlds: worlds have different shapes; pad them with pad_world first")
    # stacked on the host: one transfer per field, no per-shape op compiled on the device
    return jax.tree_util.tree_map(lambda *xs: device_array(np.stack([np.asarray(x) for x in xs])), *worlds)


def index_world(worlds: World, i) -> World:
    """World number `i` (a traced int works) of a stacked World."""
    return jax.tree_util.tree_map(lambda a: a[i], worlds)
