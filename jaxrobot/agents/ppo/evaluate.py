"""Evaluation of a PPO policy on fresh episodes (one jitted program, no host round trip inside)."""
from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from ...envs.base import raw_key

__all__ = ["evaluate", "evaluate_episodes", "episodes", "episode_batch", "eval_batch_size"]


def episodes(trainer, state, key, num_episodes: int, batch_size: int, deterministic: bool):
    """Traceable (call it under jit / vmap): per-episode arrays (num_episodes,) of fresh episodes of
    at most cfg.episode_length steps, `batch_size` at a time: `episode_batch` on each key of
    `split(key, ceil(num_episodes / batch_size))`, concatenated and cut to num_episodes."""
    n_chunks = math.ceil(num_episodes / batch_size)
    out = jax.lax.map(lambda k: episode_batch(trainer, state, k, batch_size, deterministic),
                      jax.random.split(key, n_chunks))
    return jax.tree_util.tree_map(lambda x: x.reshape((-1,) + x.shape[2:])[:num_episodes], out)


def episode_batch(trainer, state, key, batch_size: int, deterministic: bool):
    """Traceable: per-episode arrays (batch_size,) of `batch_size` fresh whole episodes (step
    counters from 0) run side by side for cfg.episode_length steps, from one key (2,) uint32."""
    cfg = trainer.cfg
    env_params = state.hparams["env_params"] if isinstance(state.hparams, dict) else None
    pp = state.policy_params
    T = cfg.episode_length

    def chunk(k):
        k_reset, k_act = jax.random.split(k)
        keys = trainer.shard_env(jax.random.split(k_reset, batch_size))
        s = jax.vmap(lambda kk: trainer.reset_env(kk, env_params))(keys)
        s = trainer.shard_env(s)
        zeros = jnp.zeros((batch_size,), jnp.float32)
        mzero = {m: zeros for m in s.metrics}

        def step(carry, kt):
            s, alive, ret, length, msum, mfinal, success = carry
            a = trainer.policy(pp, s.obs, kt, deterministic=deterministic)
            s = trainer.shard_env(jax.vmap(trainer.episode_env.step)(s, a))
            done = s.done.astype(jnp.float32)
            ret = ret + alive * s.reward
            length = length + alive
            msum = {m: msum[m] + alive * s.metrics[m] for m in msum}
            ended = alive * done
            mfinal = {m: jnp.where(ended > 0, s.metrics[m], mfinal[m]) for m in mfinal}
            if "success" in s.metrics:
                success = jnp.maximum(success, alive * s.metrics["success"])
            alive = alive * (1.0 - done)
            return (s, alive, ret, length, msum, mfinal, success), None

        init = (s, jnp.ones((batch_size,), jnp.float32), zeros, zeros, mzero, dict(mzero), zeros)
        (_, _, ret, length, msum, mfinal, success), _ = jax.lax.scan(step, init, jax.random.split(k_act, T))
        return {"return": ret, "length": length, "success": success, "sum": msum, "final": mfinal}

    return chunk(key)


def eval_batch_size(trainer, num_episodes: int, batch_size: int | None = None) -> int:
    """Episodes per call of the evaluation program: `batch_size`, or by default min(num_episodes,
    4096) rounded up to a multiple of the trainer's devices; ValueError unless a positive multiple."""
    if batch_size is None:
        nd = len(trainer.devices)
        batch_size = max(nd, (min(int(num_episodes), 4096) + nd - 1) // nd * nd)
    if batch_size < 1 or batch_size % len(trainer.devices):
        raise ValueError(f"evaluate: batch_size must be a positive multiple of the {len(trainer.devices)} "
                         f"devices, got {batch_size}")
    return int(batch_size)


def evaluate_episodes(trainer, state, key, num_episodes: int = 4096, batch_size: int | None = None,
                      deterministic: bool = True):
    """Per-episode results as numpy arrays (num_episodes,): "return", "length" (steps), "success"
    (0/1: the env's `success` metric was 1 at some step; 0 if the env has none), and dicts "sum"
    (each env metric summed over the episode) and "final" (its value at the episode's last step).
    Episodes start fresh (`env.reset` with the state's env_params), last at most
    cfg.episode_length steps and run `batch_size` (default min(num_episodes, 4096)) at a time: one
    compiled program per (batch_size, deterministic), cached in `trainer.eval_cache` and called
    once per batch (keys as `episodes`), so evaluations of any episode count reuse it."""
    if isinstance(num_episodes, bool) or not isinstance(num_episodes, (int, np.integer)) or num_episodes < 1:
        raise ValueError(f"evaluate: num_episodes must be an integer >= 1, got {num_episodes!r}")
    batch_size = eval_batch_size(trainer, num_episodes, batch_size)
    sig = (batch_size, bool(deterministic))
    fn = trainer.eval_cache.get(sig)
    if fn is None:
        fn = jax.jit(lambda st, k: episode_batch(trainer, st, k, *sig))
        trainer.eval_cache[sig] = fn
    keys = jax.random.split(raw_key(key), math.ceil(num_episodes / batch_size))
    parts = [jax.tree_util.tree_map(np.asarray, fn(state, k)) for k in keys]
    return jax.tree_util.tree_map(lambda *x: np.concatenate(x)[:num_episodes], *parts)


def evaluate(trainer, state, key, num_episodes: int = 4096, batch_size: int | None = None,
             deterministic: bool = True) -> dict:
    """Mean results of `num_episodes` fresh episodes of the (by default deterministic) policy of
    `state` (a TrainState of `trainer`). Returns floats: success_rate, mean_return,
    mean_episode_length (steps), episode_length (the limit, steps), and for every env metric m
    `m` (its mean per-episode sum) and `final_m` (its mean value at the last step)."""
    ep = evaluate_episodes(trainer, state, key, num_episodes, batch_size, deterministic)
    res = {"success_rate": float(ep["success"].mean()), "mean_return": float(ep["return"].mean()),
           "mean_episode_length": float(ep["length"].mean()),
           "episode_length": float(trainer.cfg.episode_length), "num_episodes": float(num_episodes)}
    for m, v in ep["sum"].items():
        res[m] = float(v.mean())
    for m, v in ep["final"].items():
        res[f"final_{m}"] = float(v.mean())
    # the per-episode success flag wins over the summed metric of the same name
    res["success_rate"] = float(ep["success"].mean())
    return res
