"""Occupancy map updates (dense vs exact, side by side) and TMazeSearch env steps/s (SLAM vs true pose).

usage: python3 eval/mapping_bench.py [B ...] [--env-batch B ...] [--mode soft|hard] [--steps 20]
                                     [--env-steps 100] [--no-env]
Defaults are the GPU sizes: map updates at B = 1,024 and 16,384; env at B = 1,024, 16,384 and
65,536. On a CPU use small batches, e.g. `python3 eval/mapping_bench.py 64 --env-batch 64`.

Map updates: 64 beams over 360 deg, 6 m, 128 x 128 cells of 0.05 m, `mode` (default soft), one
jitted fori_loop of `steps` updates with the grids donated. One line per (method, batch): updates/s,
the time of one batched update, compile seconds, and bytes per robot (the grid pytree: log-odds plus
the scatter scratch channels of the exact form).

Env: TMazeSearch with the GPU config's sensors (configs/slayo_gpu.yaml: the defaults with
pose_source "slam"), random actions, `env-steps` steps inside one jitted lax.scan, for
pose_source "slam" with the dense and with the exact map update, and for "true". One line per
(variant, batch): env steps/s, compile seconds, bytes of env state per robot.
"""
from __future__ import annotations

import argparse
import os
import sys
import time

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if REPO not in sys.path:
    sys.path.insert(0, REPO)
sys.path.insert(0, os.path.join(REPO, "eval"))

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from jaxrobot.mapping import occupancy as occ  # noqa: E402
from jaxrobot.sensors.lidar import uniform_angles  # noqa: E402
from record import emit  # noqa: E402

H = W = 128
RES = 0.05
RMAX = 6.0
BEAMS = 64


def tree_bytes(tree, batch: int) -> int:
    """Bytes per robot of a batched pytree."""
    return sum(x.size * x.dtype.itemsize for x in jax.tree_util.tree_leaves(tree)) // batch


def bench_updates(batches, mode, steps):
    ang = uniform_angles(BEAMS)
    for b in batches:
        key = jax.random.PRNGKey(0)
        poses = jnp.concatenate([jax.random.uniform(key, (b, 2), minval=1.0, maxval=H * RES - 1.0),
                                 jax.random.uniform(key, (b, 1), minval=-np.pi, maxval=np.pi)], -1)
        ranges = jax.random.uniform(jax.random.PRNGKey(1), (b, BEAMS), minval=0.3, maxval=RMAX * 1.2)
        for method in ("dense", "exact"):
            g0 = occ.init((H, W), RES)
            grids = jax.tree_util.tree_map(lambda x: jnp.broadcast_to(x, (b,) + x.shape).copy(), g0)
            step = jax.vmap(lambda g, p, r, m=method: occ.update(g, p, r, ang, RMAX, mode=mode, method=m))

            def loop(grids, poses, ranges, step=step):
                def body(i, g):
                    return step(g, poses.at[:, 2].add(0.01 * i), ranges)
                return jax.lax.fori_loop(0, steps, body, grids)

            f = jax.jit(loop, donate_argnums=(0,))
            t0 = time.perf_counter()
            c = f.lower(grids, poses, ranges).compile()
            tc = time.perf_counter() - t0
            nbytes = tree_bytes(grids, b)
            grids = c(grids, poses, ranges)
            jax.block_until_ready(grids)
            t0 = time.perf_counter()
            grids = c(grids, poses, ranges)
            jax.block_until_ready(grids)
            dt = time.perf_counter() - t0
            print(f"update {method:5s} batch {b:7d}  {b * steps / dt:12.4g} updates/s  {dt / steps * 1e3:9.3f} ms per "
                  f"batched update  compile {tc:6.2f} s  {nbytes:7d} bytes/robot", flush=True)
            emit("map update", dt / steps * 1e3, "ms per batched update", batch=b, variant=f"{method} {mode}",
                 compile_s=tc, updates_per_s=b * steps / dt, bytes_per_robot=nbytes)
            del grids


def bench_env(batches, steps):
    from jaxrobot.envs.tmaze_search import TMazeSearch, TMazeSearchConfig

    variants = (("slam-dense", dict(pose_source="slam", map_method="dense")),
                ("slam-exact", dict(pose_source="slam", map_method="exact")),
                ("true", dict(pose_source="true")))
    for b in batches:
        for name, kw in variants:
            env = TMazeSearch(TMazeSearchConfig(**kw))
            keys = jax.random.split(jax.random.PRNGKey(0), b)
            state = jax.jit(jax.vmap(env.reset))(keys)
            jax.block_until_ready(state)

            def rollout(state, key, env=env):
                def body(carry, _):
                    s, k = carry
                    k, ka = jax.random.split(k)
                    a = jax.random.uniform(ka, (b, env.action_size), minval=-1.0, maxval=1.0)
                    return (jax.vmap(env.step)(s, a), k), None
                (s, _), _ = jax.lax.scan(body, (state, key), None, length=steps)
                return s

            f = jax.jit(rollout)
            t0 = time.perf_counter()
            c = f.lower(state, jax.random.PRNGKey(1)).compile()
            tc = time.perf_counter() - t0
            out = c(state, jax.random.PRNGKey(1))
            jax.block_until_ready(out)
            t0 = time.perf_counter()
            out = c(state, jax.random.PRNGKey(2))
            jax.block_until_ready(out)
            dt = time.perf_counter() - t0
            print(f"env {name:10s} batch {b:7d}  {b * steps / dt:12.4g} env steps/s  ({steps}-step scan "
                  f"{dt * 1e3:9.1f} ms)  compile {tc:6.2f} s  {tree_bytes(state, b):7d} bytes/robot", flush=True)
            emit("env steps/s", b * steps / dt, "env steps/s", batch=b, variant=f"TMazeSearch {name}", compile_s=tc,
                 scan_steps=steps, bytes_per_robot=tree_bytes(state, b))
            del state, out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("batch", type=int, nargs="*", default=[1024, 16384])
    ap.add_argument("--env-batch", type=int, nargs="*", default=[1024, 16384, 65536])
    ap.add_argument("--mode", default="soft", choices=["soft", "hard"])
    ap.add_argument("--steps", type=int, default=20, help="map updates inside one fori_loop")
    ap.add_argument("--env-steps", type=int, default=100, help="env steps inside one lax.scan")
    ap.add_argument("--no-env", action="store_true")
    a = ap.parse_args()
    print(f"device {jax.devices()[0].device_kind}, mode {a.mode}, {BEAMS} beams, {RMAX} m, {H}x{W} @ {RES} m",
          flush=True)
    bench_updates(a.batch, a.mode, a.steps)
    if not a.no_env and a.env_batch:
        bench_env(a.env_batch, a.env_steps)


if __name__ == "__main__":
    main()
