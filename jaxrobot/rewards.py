"""Reward terms as pure JAX functions (SLAYO-RL's, and RL-IAC's curiosity rewards), and their
weighted combination.

SLAYO-RL (Montes, Kohwalter, Clua; `../shared/papers/003_*.txt`):
  Map_exp^t = sum_n Pixel[n] / 255 / MapSize                       (Eq. 1)
  R_exp     = Map_exp^t − Map_exp^{t−1}                            (Eq. 2)
  f(d)      = 1 / (1 + 10^(4 d − 2))                               (Eq. 3)
  R_yolo    = f(d) · 1e-3, d = distance (normalised image units) from the detection box centre to
              the bottom centre (0.5, 1) of the image; 0 when nothing is detected  (Eq. 4)
  R_hit     = 10 when the body touches the target (the episode ends); −0.001 every step (weighted
              by `SlayoWeights.hit` / `.step`).

`SlayoWeights` is a pytree of dynamic scalars, so a sweep can `vmap` over reward settings; the env
forms the weighted sum and logs each weighted term separately.
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Any
import jax
import jax.numpy as jnp
from flax import struct

# curiosity rewards of RL-IAC: defined in jaxrobot.curiosity.intrinsic, offered here with the SLAYO terms
from .curiosity.intrinsic import (DistillConfig, DistillState, learning_progress_reward, novelty_reward, novelty_update,
                                  distill_error, distill_init, distill_reward, distill_update)

__all__ = ["SlayoWeights", "map_exp", "r_exp", "yolo_distance", "r_yolo",
           "learning_progress_reward", "novelty_reward", "novelty_update", "DistillConfig", "DistillState", "distill_init",
           "distill_error", "distill_reward", "distill_update"]


@struct.dataclass
class SlayoWeights:
    """Weights of the SLAYO-RL reward terms (float32 scalars, vmappable).

    total = exp · R_exp + yolo · R_yolo + hit · [touched] + step · (−1 per step).
    The paper's values: exp = yolo = 1 (each term on or off), hit = 10, step = 0.001.
    """
    if TYPE_CHECKING:  # flax's struct.dataclass adds `replace` at runtime
        def replace(self, **changes: Any) -> SlayoWeights: ...

    exp: jax.Array | float = 1.0
    yolo: jax.Array | float = 1.0
    hit: jax.Array | float = 10.0
    step: jax.Array | float = 0.001

    @staticmethod
    def make(exp=1.0, yolo=1.0, hit=10.0, step=0.001) -> "SlayoWeights":
        """Weights as float32 arrays. Scalars for one env; a leading axis (B,) on any of them makes one
        setting per env for a batched env's `reset(keys (B, 2), weights)` (scalars are then shared), or
        a batch of settings for `jax.vmap(env.reset)`."""
        f = lambda v: jnp.asarray(v, jnp.float32)  # noqa: E731
        return SlayoWeights(exp=f(exp), yolo=f(yolo), hit=f(hit), step=f(step))


def map_exp(counts) -> jax.Array:
    """Eq. 1: exploration degree of a uint8 map (..., H, W) of 0…255 counts, in [0, 1] (float32)."""
    c = jnp.asarray(counts).astype(jnp.float32)
    return jnp.sum(c, axis=(-2, -1)) / 255.0 / (c.shape[-1] * c.shape[-2])


def r_exp(map_exp_now, map_exp_prev) -> jax.Array:
    """Eq. 2: the exploration increment Map_exp^t − Map_exp^{t−1} (float32)."""
    return (jnp.asarray(map_exp_now) - jnp.asarray(map_exp_prev)).astype(jnp.float32)


def yolo_distance(box) -> jax.Array:
    """Distance (normalised image units) from the centre of a box (..., 4) [x_min, y_min, x_max,
    y_max] in [0, 1] to the bottom centre (0.5, 1.0) of the image."""
    box = jnp.asarray(box, jnp.float32)
    cx = 0.5 * (box[..., 0] + box[..., 2])
    cy = 0.5 * (box[..., 1] + box[..., 3])
    return jnp.sqrt((cx - 0.5) ** 2 + (cy - 1.0) ** 2)


def r_yolo(box, scale: float = 1e-3) -> jax.Array:
    """Eq. 3-4: `scale` / (1 + 10^(4 d − 2)) for a detection box (..., 4); 0 when the box is all
    zeros (nothing detected)."""
    box = jnp.asarray(box, jnp.float32)
    detected = jnp.any(box != 0, axis=-1)
    f = 1.0 / (1.0 + jnp.power(10.0, 4.0 * yolo_distance(box) - 2.0))
    return jnp.where(detected, scale * f, 0.0).astype(jnp.float32)
