"""Intrinsic (curiosity) rewards for PPO, as pure JAX functions.

Three kinds, all working under jit and vmap over robots / environments:

- Learning progress (RL-IAC, Craye, Filliat, Goudou, IROS 2016, Eq. 5): the reward of an action that
  leads the robot to learn in region R_j is the learning progress LP_j(t) of that region,

      r(R_j, a) = LP_j(t) if a = learn, else 0,

  with LP_j from `jaxrobot.curiosity.progress` (`learning_progress` / `region_progress`).
- Count-based novelty on a visit-count grid (e.g. the uint8 exploration map of
  `jaxrobot.mapping.exploration`): beta * sum over the distinct cells seen this step of
  1 / sqrt(1 + n), n the cell's count before this visit.
- Prediction-error curiosity in the style of RND (Burda et al. 2018): a fixed, randomly initialised
  target MLP and a predictor MLP trained (optax Adam) to match it on the observations PPO visits; the
  reward is the squared prediction error, divided by the running standard deviation of that error.
"""
from __future__ import annotations

import dataclasses
from typing import Any, TYPE_CHECKING, Tuple, cast

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
import optax
from flax import struct

__all__ = ["learning_progress_reward", "novelty_reward", "novelty_update", "DistillConfig", "DistillState",
           "distill_init", "distill_error", "distill_reward", "distill_update"]


# --------------------------------------------------------------------------- learning progress


def learning_progress_reward(progress, region, scale=1.0, learn=True) -> jax.Array:
    """RL-IAC Eq. 5: the reward `scale * LP_region` of learning in `region`.

    progress: (R,) float learning progress per region (error decrease per sample, as returned by
      `region_progress`); region: () int index of the region the action leads to (or is learning
      in); scale: () float multiplier; learn: () bool, whether the action is `learn` (Eq. 5 gives 0
      for a move action). Returns () float32; 0 for an invalid region (< 0 or >= R) or `learn` false.
    """
    p = jnp.asarray(progress, jnp.float32)
    if p.ndim != 1:
        raise ValueError(f"learning_progress_reward: progress must be (R,), got shape {p.shape}")
    r = jnp.asarray(region)
    if r.ndim != 0 or not jnp.issubdtype(r.dtype, jnp.integer):
        raise ValueError(f"learning_progress_reward: region must be a scalar int, got {r.dtype}{r.shape}")
    valid = (r >= 0) & (r < p.shape[0]) & jnp.asarray(learn, bool)
    lp = p[jnp.clip(r, 0, p.shape[0] - 1)]
    return jnp.where(valid, jnp.asarray(scale, jnp.float32) * lp, 0.0).astype(jnp.float32)


# --------------------------------------------------------------------------- count-based novelty


def _distinct_cells(counts, cells):
    """Sorted flat cells (M,) int32 and a (M,) bool mask of their first, valid (< H*W) occurrence."""
    c = jnp.asarray(counts)
    if c.ndim != 2:
        raise ValueError(f"novelty: counts must be an (H, W) grid, got shape {c.shape}")
    if not jnp.issubdtype(c.dtype, jnp.integer):
        raise ValueError(f"novelty: counts must be an integer grid, got dtype {c.dtype}")
    idx = jnp.asarray(cells)
    if idx.ndim != 1 or not jnp.issubdtype(idx.dtype, jnp.integer):
        raise ValueError(f"novelty: cells must be (M,) int flat indices, got {idx.dtype}{idx.shape}")
    size = c.shape[0] * c.shape[1]
    s = jnp.sort(idx.astype(jnp.int32))
    first = jnp.concatenate([jnp.ones((1,), bool), s[1:] != s[:-1]]) if s.shape[0] else s.astype(bool)
    return s, first & (s >= 0) & (s < size)


def novelty_reward(counts, cells, beta=1.0) -> jax.Array:
    """Count-based novelty: beta * sum over distinct cells of 1 / sqrt(1 + n).

    counts: (H, W) int visit counts (any integer dtype, e.g. the uint8 exploration map); cells: (M,)
    int flat indices (row * W + col) of the cells visited / observed this step, padded with H*W
    (any index outside [0, H*W) is ignored; duplicates count once); beta: () float weight.
    n is the count of a cell before this visit. Returns () float32.
    """
    s, keep = _distinct_cells(counts, cells)
    flat = jnp.asarray(counts).reshape(-1)
    n = flat[jnp.clip(s, 0, flat.shape[0] - 1)].astype(jnp.float32)
    bonus = jnp.where(keep, jax.lax.rsqrt(1.0 + n), 0.0)
    return (jnp.asarray(beta, jnp.float32) * jnp.sum(bonus)).astype(jnp.float32)


def novelty_update(counts, cells) -> jax.Array:
    """Add one visit to each distinct valid cell of `cells` (M,) in `counts` (H, W) int.

    Duplicates count once, indices outside [0, H*W) (the H*W padding) are ignored, and the count
    saturates at the dtype's maximum (255 for uint8). Returns (H, W) counts of the same dtype.
    """
    s, keep = _distinct_cells(counts, cells)
    c = jnp.asarray(counts)
    flat = c.reshape(-1)
    top = np.iinfo(np.dtype(c.dtype)).max
    old = flat[jnp.clip(s, 0, flat.shape[0] - 1)]
    new = jnp.where(old < top, old + jnp.ones((), c.dtype), old)
    tgt = jnp.where(keep, s, flat.shape[0])  # dropped: out of bounds
    return flat.at[tgt].set(new, mode="drop").reshape(c.shape)


# --------------------------------------------------------------------------- distillation curiosity


@dataclasses.dataclass(frozen=True)
class DistillConfig:
    """Static random-network-distillation settings (hashable; pass as a closure or static argument under jit).

    obs_size: D, length of a flat observation vector; features: size of the target / predictor
    embedding; hidden: MLP hidden widths (ReLU); lr: Adam learning rate of the predictor.
    """

    obs_size: int
    features: int = 32
    hidden: Tuple[int, ...] = (64, 64)
    lr: float = 1e-3

    def __post_init__(self):
        def _posint(name, v):
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise ValueError(f"DistillConfig: {name} must be an int >= 1, got {v!r}")
        _posint("obs_size", self.obs_size)
        _posint("features", self.features)
        object.__setattr__(self, "hidden", tuple(self.hidden))
        for h in self.hidden:
            _posint("hidden width", h)
        if not (isinstance(self.lr, (int, float)) and self.lr > 0 and np.isfinite(self.lr)):
            raise ValueError(f"DistillConfig: lr must be a finite float > 0, got {self.lr!r}")


class _MLP(nn.Module):
    hidden: Tuple[int, ...]
    features: int

    @nn.compact
    def __call__(self, x):
        for h in self.hidden:
            x = nn.relu(nn.Dense(h)(x))
        return nn.Dense(self.features)(x)


@struct.dataclass
class DistillState:
    """Distillation parameters and statistics of one learner (vmap `distill_init` over keys for a batch).

    target: fixed random target-network params (never trained); predictor: trained params;
    opt_state: optax Adam state of the predictor; err_mean, err_var, err_count: () float32 running
    mean / variance / sample count of the per-observation prediction error (for normalisation).
    """
    if TYPE_CHECKING:  # flax's struct.dataclass adds `replace` at runtime
        def replace(self, **changes: Any) -> DistillState: ...

    target: Any
    predictor: Any
    opt_state: Any
    err_mean: jax.Array
    err_var: jax.Array
    err_count: jax.Array


def _net(cfg: DistillConfig) -> _MLP:
    return _MLP(hidden=cfg.hidden, features=cfg.features)


def _tx(cfg: DistillConfig):
    return optax.adam(cfg.lr)


def _check_obs(cfg: DistillConfig, obs):
    obs = jnp.asarray(obs, jnp.float32)
    if obs.ndim != 2 or obs.shape[-1] != cfg.obs_size:
        raise ValueError(f"distill: obs must be (B, {cfg.obs_size}), got shape {obs.shape}")
    return obs


def distill_init(cfg: DistillConfig, key) -> DistillState:
    """Fresh distillation learner: target and predictor MLPs (D -> hidden -> features) from independent
    random inits, Adam state, and running error stats (mean 0, variance 1, count 0)."""
    k_t, k_p = jax.random.split(key)
    x = jnp.zeros((1, cfg.obs_size), jnp.float32)
    net = _net(cfg)
    target = net.init(k_t, x)["params"]
    predictor = net.init(k_p, x)["params"]
    return DistillState(target=target, predictor=predictor, opt_state=_tx(cfg).init(predictor),
                    err_mean=jnp.zeros((), jnp.float32), err_var=jnp.ones((), jnp.float32),
                    err_count=jnp.zeros((), jnp.float32))


def _errors(cfg: DistillConfig, target, predictor, obs):
    net = _net(cfg)
    f_t = jax.lax.stop_gradient(cast(jax.Array, net.apply({"params": target}, obs)))
    f_p = cast(jax.Array, net.apply({"params": predictor}, obs))
    return jnp.mean(jnp.square(f_p - f_t), axis=-1)


def distill_error(cfg: DistillConfig, state: DistillState, obs) -> jax.Array:
    """Raw prediction error (B,) float32: mean over the `features` of (predictor - target)^2 for
    observations obs (B, D)."""
    obs = _check_obs(cfg, obs)
    return _errors(cfg, state.target, state.predictor, obs)


def distill_reward(cfg: DistillConfig, state: DistillState, obs) -> jax.Array:
    """Distillation curiosity reward (B,) float32 for observations obs (B, D): the raw prediction error
    (`distill_error`) divided by the running standard deviation of the error (sqrt(err_var + 1e-8);
    err_var is 1 before the first `distill_update`). Does not change the state."""
    return distill_error(cfg, state, obs) / jnp.sqrt(state.err_var + 1e-8)


def distill_update(cfg: DistillConfig, state: DistillState, obs):
    """One Adam step of the predictor on obs (B, D) (loss = mean prediction error over the batch),
    and fold the batch's pre-step errors into the running mean / variance (parallel Welford).

    Returns (new DistillState, () float32 loss before the step). The target params are unchanged.
    """
    obs = _check_obs(cfg, obs)

    def loss_fn(p):
        e = _errors(cfg, state.target, p, obs)
        return jnp.mean(e), e

    (loss, err), grads = jax.value_and_grad(loss_fn, has_aux=True)(state.predictor)
    updates, opt_state = _tx(cfg).update(grads, state.opt_state, state.predictor)
    predictor = optax.apply_updates(state.predictor, updates)

    err = jax.lax.stop_gradient(err)
    b = jnp.asarray(err.shape[0], jnp.float32)
    b_mean = jnp.mean(err)
    b_var = jnp.var(err)
    n = state.err_count
    tot = n + b
    delta = b_mean - state.err_mean
    mean = state.err_mean + delta * b / tot
    m2 = state.err_var * n + b_var * b + jnp.square(delta) * n * b / tot
    new = state.replace(predictor=predictor, opt_state=opt_state, err_mean=mean, err_var=m2 / tot,
                        err_count=tot)
    return new, loss
