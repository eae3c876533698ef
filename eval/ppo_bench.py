"""End-to-end PPO throughput (rollout + GAE + SGD, env steps per second), with a time breakdown.

    python3 eval/ppo_bench.py 16384 65536 [--config configs/slayo_gpu.yaml] [--set env.pose_source=slam]
                              [--iters 5] [--rollout 32] [--minibatches 8] [--epochs 4] [--no-breakdown]

The env and PPO settings come from a training config (`--config`, default the packaged
`slayo_tmaze`, with `--set key.sub=value` overrides by the config system's rules); `--rollout`,
`--minibatches` and `--epochs` override its `ppo` section when given, and the positional batch sizes
replace `ppo.num_envs`.

One line per batch size: env steps/s of whole PPO iterations (steady state, after compile), the
compile seconds of `trainer.run`, seconds per iteration, devices. With the breakdown (default), one
more line splits an iteration into
- env: `rollout_length` batched env steps with auto-reset under uniform random actions,
- network: the policy and value forward passes of the rollout (rollout time minus env time),
- update: GAE, SGD epochs and the normaliser update (iteration time minus rollout time),
each timed as its own jitted program after a warm-up call.
"""
from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time

import jax
import jax.numpy as jnp

from jaxrobot.agents import config as C
from jaxrobot.agents.ppo import make_train

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from record import emit  # noqa: E402


def _timed(fn, *args, reps: int = 3):
    """Seconds per call of `fn(*args)` (after one warm-up call), and the warm-up's seconds."""
    t0 = time.perf_counter()
    jax.block_until_ready(fn(*args))
    first = time.perf_counter() - t0
    t0 = time.perf_counter()
    for _ in range(reps):
        out = fn(*args)
    jax.block_until_ready(out)
    return (time.perf_counter() - t0) / reps, first


def breakdown(tr, state):
    """Seconds per iteration spent in env steps, network forward passes and the update."""
    cfg = tr.cfg

    def env_only(env_state, key):
        def one(s, k):
            a = jax.random.uniform(k, (cfg.num_envs, tr.action_size), minval=-1.0, maxval=1.0)
            nxt, _ = tr.step_batch(s, a)
            return nxt, nxt.reward
        return jax.lax.scan(one, env_state, jax.random.split(key, cfg.rollout_length))

    env_fn = jax.jit(env_only)
    roll_fn = jax.jit(lambda ts, k: tr.rollout(ts, k)[3]["reward"])
    key = jax.random.PRNGKey(1)
    t_env, _ = _timed(env_fn, state.env_state, key)
    t_roll, _ = _timed(roll_fn, state, key)
    return t_env, max(t_roll - t_env, 0.0), t_roll


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("batch", type=int, nargs="+")
    ap.add_argument("--config", default=None, help="training config (default: the packaged slayo_tmaze)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="config override, e.g. env.pose_source=slam or 'env.obs_images=[depth]'")
    ap.add_argument("--iters", type=int, default=5, help="iterations per timed run call")
    ap.add_argument("--rollout", type=int, default=None)
    ap.add_argument("--minibatches", type=int, default=None)
    ap.add_argument("--epochs", type=int, default=None)
    ap.add_argument("--no-breakdown", action="store_true")
    a = ap.parse_args(argv)
    if a.iters < 1 or any(b < 1 for b in a.batch):
        ap.error("--iters and batch sizes must be >= 1")
    spec = C.load(a.config, a.set)
    env = spec.make_env()
    over = {k: v for k, v in (("rollout_length", a.rollout), ("num_minibatches", a.minibatches),
                              ("update_epochs", a.epochs)) if v is not None}
    for b in a.batch:
        cfg = dataclasses.replace(spec.ppo, num_envs=b, num_iterations=1000,
                                  episode_length=int(env.config.episode_length), **over)
        tr = make_train(cfg, env)
        state = tr.init(jax.random.PRNGKey(0))
        jax.block_until_ready(state)
        t0 = time.perf_counter()
        state, m = tr.run(state, a.iters)
        jax.block_until_ready(m)
        first = time.perf_counter() - t0
        t0 = time.perf_counter()
        state, m = tr.run(state, a.iters)
        jax.block_until_ready(m)
        dt = time.perf_counter() - t0
        steps = a.iters * cfg.steps_per_iteration
        it = dt / a.iters
        print(f"batch={b} env_steps_per_s={steps / dt:.4g} compile_s={max(first - dt, 0.0):.2f} "
              f"iter_s={it:.4f} rollout={cfg.rollout_length} minibatches={cfg.num_minibatches} "
              f"epochs={cfg.update_epochs} devices={len(tr.devices)} backend={jax.default_backend()} "
              f"env={spec.env_name} {spec.env_overrides or ''}", flush=True)
        variant = f"{a.config or 'slayo_tmaze'} {' '.join(a.set)}".strip()
        emit("PPO env steps/s", steps / dt, "env steps/s", batch=b, variant=variant, compile_s=max(first - dt, 0.0),
             iter_s=it, rollout=cfg.rollout_length, minibatches=cfg.num_minibatches, epochs=cfg.update_epochs,
             devices=len(tr.devices))
        if not a.no_breakdown:
            t_env, t_net, t_roll = breakdown(tr, state)
            upd = max(it - t_roll, 0.0)
            print(f"  breakdown per iteration: env={t_env:.4f}s ({100 * t_env / it:.0f}%) "
                  f"network={t_net:.4f}s ({100 * t_net / it:.0f}%) update={upd:.4f}s ({100 * upd / it:.0f}%) "
                  f"env-only steps/s={cfg.steps_per_iteration / t_env:.4g}", flush=True)
            emit("PPO iteration split", it, "s per iteration", batch=b, variant=variant, env_s=t_env,
                 network_s=t_net, update_s=upd, env_frac=t_env / it, network_frac=t_net / it, update_frac=upd / it,
                 env_only_steps_per_s=cfg.steps_per_iteration / t_env)
        del state, m
        jnp.zeros(()).block_until_ready()


if __name__ == "__main__":
    main()
