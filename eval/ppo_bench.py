"""End-to-end PPO throughput (rollout + GAE + SGD, env steps per second) on TMazeSearch.

    python3 eval/ppo_bench.py 1024 16384 [--iters 5] [--rollout 64] [--env TMazeSearch]

One line per batch size: batch, env steps/s (steady state, after compile), compile seconds of
`trainer.run`, seconds per iteration, devices. Uses all local devices (the env batch is sharded).
"""
import argparse
import time

import jax

import jaxrobot as jr
from jaxrobot.agents.ppo import PPOConfig, make_train


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("batch", type=int, nargs="+")
    ap.add_argument("--iters", type=int, default=5, help="iterations per timed run call")
    ap.add_argument("--rollout", type=int, default=64)
    ap.add_argument("--minibatches", type=int, default=4)
    ap.add_argument("--epochs", type=int, default=4)
    ap.add_argument("--env", default="TMazeSearch")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="env override, YAML value (e.g. obs_images=[depth] for the CNN path)")
    a = ap.parse_args()
    import yaml

    over = {}
    for kv in a.set:
        k, v = kv.split("=", 1)
        v = yaml.safe_load(v)
        over[k] = tuple(v) if isinstance(v, list) else v
    env = jr.make(a.env, **over)
    for b in a.batch:
        cfg = PPOConfig(num_envs=b, rollout_length=a.rollout, num_minibatches=a.minibatches,
                        update_epochs=a.epochs, num_iterations=1000, episode_length=500)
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
        print(f"batch={b} env_steps_per_s={steps / dt:.4g} compile_s={max(first - dt, 0.0):.2f} "
              f"iter_s={dt / a.iters:.4f} rollout={a.rollout} devices={len(tr.devices)} "
              f"backend={jax.default_backend()} env={a.env} {over or ''}", flush=True)


if __name__ == "__main__":
    main()
