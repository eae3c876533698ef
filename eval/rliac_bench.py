"""RL-IAC planner throughput: simulated Q-learning episodes per second (Eq. 5-7) and exact
value-iteration policies per second, for B robots planning at once (vmapped).

    python3 eval/rliac_bench.py [B ...]          (default: 1 8 64)

The paper: 100 ms per policy (1000 episodes) on an Intel i3 CPU. Graph: the office world's default
grid regions (2 m cells x 2 orientations = 72 regions, 8 actions). One line per measurement:
planner, batch, episodes (per policy), ms per policy, episodes/s (or policies/s), compile s.
"""
from __future__ import annotations

import sys
import time

import jax
import jax.numpy as jnp
import numpy as np


def main(batches):
    from jaxrobot.planning import rliac as P
    from jaxrobot.planning.regions import office_regions
    from jaxrobot.worlds.generators import Office

    world, _ = Office().make(0)
    reg = office_regions(world, kind="grid", cell_size=2.0, num_orientations=2)
    print(f"device {jax.devices()[0]}, {reg.num_regions} regions")
    rng = np.random.default_rng(0)
    for b in batches:
        lp = jnp.asarray(rng.uniform(-0.05, 0.2, (b, reg.max_regions)), jnp.float32)
        start = jnp.asarray(rng.integers(0, reg.num_regions, b), jnp.int32)
        keys = jax.random.split(jax.random.PRNGKey(b), b)
        for name, cfg in (("qlearning", P.PlannerConfig(episodes=1000, max_steps=64)),
                          ("vi", P.PlannerConfig(planner="vi", vi_iters=40))):
            fn = jax.jit(jax.vmap(lambda l, s, k: P.plan(reg, l, s, k, cfg)))
            t = time.perf_counter()
            jax.block_until_ready(fn(lp, start, keys))
            comp = time.perf_counter() - t
            reps = 0
            t = time.perf_counter()
            while reps < 3 or time.perf_counter() - t < 1.0:
                jax.block_until_ready(fn(lp, start, keys))
                reps += 1
            dt = (time.perf_counter() - t) / reps
            ms = 1000 * dt / b
            if name == "qlearning":
                print(f"{name} batch {b} episodes {cfg.episodes}x{cfg.max_steps} steps: {ms:.2f} ms/policy, "
                      f"{b * cfg.episodes / dt:.3g} episodes/s, compile {comp:.1f} s")
            else:
                print(f"{name} batch {b} iters {cfg.vi_iters}: {ms:.3f} ms/policy, {b / dt:.3g} policies/s, "
                      f"compile {comp:.1f} s")


if __name__ == "__main__":
    main([int(a) for a in sys.argv[1:]] or [1, 8, 64])
