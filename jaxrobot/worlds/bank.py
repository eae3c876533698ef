"""World generators and banks: worlds built once on the host, drawn by a JAX key inside `jit`.

A `Generator` builds one world (and candidate start poses) from an integer seed with numpy. A
`WorldBank` stacks `size` of them (one static shape) so that `bank.sample(key)` draws a fresh world
and start pose inside `jit` / `vmap` (used by auto-reset). Calling a generator with a key,
`gen(key)`, is the same draw and returns just the World.
"""
from __future__ import annotations

import dataclasses
from typing import Any, Callable, TYPE_CHECKING

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from .._geometry import device_array, wrap_angle
from ..config import UnknownKeyError
from .clearance import clearance
from .grid import pad_world
from .types import World, index_world, stack_worlds

NUM_STARTS = 32  # candidate start poses stored per world


@struct.dataclass
class WorldBank:
    """N worlds of one shape with their start poses."""
    if TYPE_CHECKING:  # flax's struct.dataclass adds `replace` at runtime
        def replace(self, **changes: Any) -> WorldBank: ...

    worlds: World  # stacked, leading axis (N,)
    starts: jax.Array  # (N, S, 3) float32 candidate start poses (x, y, theta), metres / radians
    heading_jitter: jax.Array  # () float32, radians: uniform jitter added to the start heading
    position_jitter: jax.Array  # () float32, metres: uniform jitter of the start position (per axis)
    robot_radius: float = struct.field(pytree_node=False, default=0.15)  # start poses keep this clearance

    @property
    def size(self) -> int:
        return self.starts.shape[0]

    def world(self, world_id) -> World:
        """World number `world_id` (traced int allowed)."""
        return index_world(self.worlds, world_id)

    def sample(self, key) -> tuple[jax.Array, jax.Array]:
        """Draw (world_id () int32, start pose (3,) float32) uniformly; jittable."""
        k1, k2, k3, k4 = jax.random.split(key, 4)
        wid = jax.random.randint(k1, (), 0, self.size, dtype=jnp.int32)
        s = jax.random.randint(k2, (), 0, self.starts.shape[1], dtype=jnp.int32)
        pose = self.starts[wid, s]
        jit_xy = jax.random.uniform(k3, (2,), minval=-1.0, maxval=1.0) * self.position_jitter
        jit_th = jax.random.uniform(k4, (), minval=-1.0, maxval=1.0) * self.heading_jitter
        # keep the jittered start clear of obstacles: fall back to the stored pose if it would overlap
        cand = pose[:2] + jit_xy
        ok = clearance(self.world(wid), cand) >= self.robot_radius
        xy = jnp.where(ok, cand, pose[:2])
        return wid, jnp.concatenate([xy, wrap_angle(pose[2:3] + jit_th)])


@dataclasses.dataclass(frozen=True)
class Generator:
    """Base class of world generators. Subclasses implement `build(rng, seed) -> (World, starts)`.

    Worlds of one generator have one static shape: grid (H, W), `max_boxes`, `max_objects`.
    `starts` is an (S', 3) array of start poses (x, y, theta); it is resampled to NUM_STARTS.
    """

    max_boxes: int = 64
    max_objects: int = 16
    robot_radius: float = 0.15  # start poses keep at least this clearance, metres
    heading_jitter: float = 0.0  # radians
    position_jitter: float = 0.0  # metres

    name = "generator"

    def build(self, rng: np.random.Generator, seed: int) -> tuple[World, np.ndarray]:
        raise NotImplementedError

    def make(self, seed: int) -> tuple[World, np.ndarray]:
        """Host: the world and (NUM_STARTS, 3) start poses for integer `seed` (deterministic)."""
        world, starts = self.build(np.random.default_rng(seed), seed)
        world = pad_world(world, self.max_boxes, self.max_objects)
        starts = np.asarray(starts, np.float32).reshape(-1, 3)
        if len(starts) == 0:
            raise ValueError(f"{self.name}: generator produced no start pose (seed {seed})")
        idx = np.random.default_rng(seed + 1).integers(0, len(starts), NUM_STARTS)
        idx[: min(len(starts), NUM_STARTS)] = np.arange(min(len(starts), NUM_STARTS))
        return world, starts[idx]

    def bank(self, size: int = 1, seed: int = 0) -> WorldBank:
        """Host: a bank of `size` worlds from seeds seed, seed+1, ... (one static shape)."""
        if size < 1:
            raise ValueError(f"bank size must be >= 1, got {size}")
        made = [self.make(seed + i) for i in range(size)]
        return WorldBank(worlds=stack_worlds([m[0] for m in made]),
                         starts=device_array(np.stack([m[1] for m in made]), np.float32),
                         heading_jitter=device_array(self.heading_jitter, np.float32),
                         position_jitter=device_array(self.position_jitter, np.float32),
                         robot_radius=self.robot_radius)

    def __call__(self, key, bank: WorldBank | None = None) -> World:
        """A World drawn by `key` from `bank` (default: a bank of one world, seed 0). Jittable."""
        bank = bank if bank is not None else self.bank(1)
        wid, _ = bank.sample(key)
        return bank.world(wid)


def free_starts(world: World, clearance_m: float, n: int, rng: np.random.Generator,
                region=None, keepout=None) -> np.ndarray:
    """Host: n random start poses (x, y, theta) on cell centres with at least `clearance_m` metres of
    free space to every solid cell, the grid edge, every object and every `keepout` disc (an optional
    (K, 3) array of (x, y, radius) metres, e.g. geoms that are no part of the World). region: optional
    (x0, y0, x1, y1) metres."""
    import cv2

    occ = np.asarray(world.occupancy)
    res = world.resolution
    h, w = occ.shape
    free = (~occ).astype(np.uint8)
    free = np.pad(free, 1)  # outside the grid is solid
    dist = cv2.distanceTransform(free, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)[1:-1, 1:-1] * res
    jj, ii = np.meshgrid(np.arange(w), np.arange(h))
    x, y = (jj + 0.5) * res, (ii + 0.5) * res
    ok = dist - 0.5 * res >= clearance_m + 0.5 * res  # cell-centre to cell-edge margin
    for k in np.flatnonzero(np.asarray(world.obj_valid)):
        c, r = np.asarray(world.obj_xy[k]), float(world.obj_radius[k])
        ok &= np.hypot(x - c[0], y - c[1]) >= r + clearance_m
    for cx, cy, r in np.asarray(keepout if keepout is not None else np.zeros((0, 3)), np.float64).reshape(-1, 3):
        ok &= np.hypot(x - cx, y - cy) >= r + clearance_m
    if region is not None:
        x0, y0, x1, y1 = region
        ok &= (x >= x0) & (x <= x1) & (y >= y0) & (y <= y1)
    cand = np.flatnonzero(ok.ravel())
    if len(cand) == 0:
        return np.zeros((0, 3), np.float32)
    pick = rng.choice(cand, size=n, replace=len(cand) < n)
    th = rng.uniform(-np.pi, np.pi, n)
    return np.stack([x.ravel()[pick], y.ravel()[pick], th], -1).astype(np.float32)


GENERATORS: dict[str, Callable[..., Generator]] = {}


def register_generator(cls):
    """Class decorator: make a generator available by its `name` to `make_generator`."""
    GENERATORS[cls.name] = cls
    return cls


def make_generator(name: str, **kwargs) -> Generator:
    """The generator registered as `name` with its fields overridden by kwargs (its `world_options`).
    An unknown name or option raises `jaxrobot.config.UnknownKeyError` (a KeyError and a ConfigError)
    listing the known ones."""
    if name not in GENERATORS:
        raise UnknownKeyError(f"unknown world generator {name!r}; known: {sorted(GENERATORS)}")
    cls = GENERATORS[name]
    # GENERATORS holds the registered generator classes, all dataclasses
    fields = {f.name for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    bad = sorted(set(kwargs) - fields)
    if bad:
        raise UnknownKeyError(f"unknown key(s) {bad} in world_options of world generator {name!r}; known keys: "
                              f"{sorted(fields)}")
    return cls(**kwargs)
