"""Occupancy map updates per second vs batch size (soft form, 64 beams, 6 m, 128 x 128 at 0.05 m).

usage: python3 eval/mapping_bench.py 1024 16384 [--mode hard] [--steps 20]
Prints one line per batch size: batch, updates/s, per-update time at that batch, compile seconds.
Timed inside one jitted fori_loop of `steps` updates with the grids donated.
"""
from __future__ import annotations

import argparse
import time

import jax
import jax.numpy as jnp
import numpy as np

from jaxrobot.mapping import occupancy as occ
from jaxrobot.sensors.lidar import uniform_angles

H = W = 128
RES = 0.05
RMAX = 6.0
BEAMS = 64


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("batch", type=int, nargs="+")
    ap.add_argument("--mode", default="soft", choices=["soft", "hard"])
    ap.add_argument("--steps", type=int, default=20)
    a = ap.parse_args()
    ang = uniform_angles(BEAMS)
    print(f"device {jax.devices()[0].device_kind}, mode {a.mode}, {BEAMS} beams, {RMAX} m, {H}x{W} @ {RES} m")
    for b in a.batch:
        key = jax.random.PRNGKey(0)
        poses = jnp.concatenate([jax.random.uniform(key, (b, 2), minval=1.0, maxval=H * RES - 1.0),
                                 jax.random.uniform(key, (b, 1), minval=-np.pi, maxval=np.pi)], -1)
        ranges = jax.random.uniform(jax.random.PRNGKey(1), (b, BEAMS), minval=0.3, maxval=RMAX * 1.2)
        g0 = occ.init((H, W), RES)
        grids = jax.tree_util.tree_map(lambda x: jnp.broadcast_to(x, (b,) + x.shape).copy(), g0)
        step = jax.vmap(lambda g, p, r: occ.update(g, p, r, ang, RMAX, mode=a.mode))

        def loop(grids, poses, ranges):
            def body(i, g):
                th = poses.at[:, 2].add(0.01 * i)
                return step(g, th, ranges)
            return jax.lax.fori_loop(0, a.steps, body, grids)

        f = jax.jit(loop, donate_argnums=(0,))
        t0 = time.perf_counter()
        c = f.lower(grids, poses, ranges).compile()
        tc = time.perf_counter() - t0
        grids = c(grids, poses, ranges)
        jax.block_until_ready(grids)
        t0 = time.perf_counter()
        grids = c(grids, poses, ranges)
        jax.block_until_ready(grids)
        dt = time.perf_counter() - t0
        print(f"batch {b:7d}  {b * a.steps / dt:12.4g} updates/s  {dt / a.steps * 1e3:9.3f} ms per batched update"
              f"  compile {tc:.2f} s")


if __name__ == "__main__":
    main()
