"""Occupancy map updates (dense vs exact, side by side) and TMazeSearch env steps/s (SLAM vs true pose).

usage: python3 eval/mapping_bench.py [B ...] [--env-batch B ...] [--mode soft|hard] [--steps 20]
                                     [--env-steps 100] [--no-env] [--dtype float32|bfloat16|int8]
                                     [--cost]
Defaults are the GPU sizes: map updates at B = 1,024 and 16,384; env at B = 1,024, 16,384 and
65,536. On a CPU use small batches, e.g. `python3 eval/mapping_bench.py 64 --env-batch 64`.

Map updates: 64 beams over 360 deg, 6 m, 128 x 128 cells of 0.05 m, `mode` (default soft), log-odds
stored as `dtype` (default float32), one jitted fori_loop of `steps` updates with the grids donated.
One line per (method, batch): updates/s, the time of one batched update, compile seconds, and bytes
per robot (the grid pytree: the log-odds only).

Env: TMazeSearch with the GPU config's sensors (configs/slayo_gpu.yaml: the defaults with
pose_source "slam"), random actions, `env-steps` steps inside one jitted lax.scan, for
pose_source "slam" with the dense and with the exact map update, the dense one with
map_mode "soft", and for "true". One line per (variant, batch): env steps/s, compile seconds, bytes
of env state per robot.

Always printed first (no compile): bytes of env state per robot of TMazeSearch(pose_source="slam").
--cost: XLA's cost analysis (compiled for the default backend, vmapped over 8 robots, divided by
8): FLOPs, transcendentals and bytes accessed per robot per map update (dense / exact x soft / hard)
and per SLAM step (scan match + map update of TMazeSearch's SLAM lidar), then exits.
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


def cost_per_robot(fn, *args, batch: int = 8) -> dict:
    """XLA cost analysis of jit(vmap(fn)) over `batch` copies of args, per robot: flops,
    transcendentals, bytes accessed."""
    bat = [jax.tree_util.tree_map(lambda x: jnp.broadcast_to(x, (batch,) + jnp.shape(x)), a) for a in args]
    ca = jax.jit(jax.vmap(fn)).lower(*bat).compile().cost_analysis()
    if isinstance(ca, list):
        ca = ca[0]
    return {k: float(ca.get(k, 0.0) or 0.0) / batch for k in ("flops", "transcendentals", "bytes accessed")}


def bench_cost(dtype):
    ang = uniform_angles(BEAMS)
    pose = jnp.array([3.1, 3.3, 0.4], jnp.float32)
    ranges = jnp.linspace(0.3, RMAX * 1.2, BEAMS)
    g0 = occ.init((H, W), RES, dtype=dtype)
    for mode in ("hard", "soft"):
        for method in ("dense", "exact"):
            c = cost_per_robot(lambda g, p, r, m=method, mo=mode: occ.update(g, p, r, ang, RMAX, mode=mo, method=m),
                               g0, pose, ranges)
            print(f"cost update {method:5s} {mode}  {c['flops'] / 1e6:8.3f} MFLOP  {c['transcendentals']:8.0f} "
                  f"transcendentals  {c['bytes accessed'] / 1e6:8.3f} MB accessed per robot per update "
                  f"({BEAMS} beams, {RMAX} m, {H}x{W}, {dtype}, {jax.default_backend()})", flush=True)
            emit("update MFLOP per robot", c["flops"] / 1e6, "MFLOP", variant=f"{method} {mode} {dtype}",
                 transcendentals=c["transcendentals"], bytes_accessed=c["bytes accessed"],
                 backend=jax.default_backend())
    from jaxrobot.envs.tmaze_search import TMazeSearch, TMazeSearchConfig
    from jaxrobot.mapping import slam as sl

    for method in ("dense", "exact"):
        env = TMazeSearch(TMazeSearchConfig(pose_source="slam", map_method=method))
        c0 = env.config
        st = jax.eval_shape(env.reset, jax.random.PRNGKey(0)).pipeline_state.slam
        grid = occ.init(st.grid.shape, c0.map_resolution)
        sang = env.slam_angles
        sr = jnp.full((sang.shape[0],), 1.5, jnp.float32)

        def slam_step(g, p, r, sang=sang, c0=c0, method=method):
            m = sl.match_scan(g, r, sang, p, c0.map_max_range, levels=c0.slam_levels, iters=c0.slam_iters)
            return occ.update(g, m, r, sang, c0.map_max_range, mode="hard", method=method)

        c = cost_per_robot(slam_step, grid, jnp.array([1.0, 1.0, 0.2], jnp.float32), sr)
        print(f"cost SLAM step {method:5s}  {c['flops'] / 1e6:8.3f} MFLOP  {c['transcendentals']:8.0f} transcendentals  "
              f"{c['bytes accessed'] / 1e6:8.3f} MB accessed per robot per step (TMazeSearch SLAM: {sang.shape[0]} "
              f"beams, {grid.shape[0]}x{grid.shape[1]}, levels {c0.slam_levels}, iters {c0.slam_iters})", flush=True)
        emit("SLAM step MFLOP per robot", c["flops"] / 1e6, "MFLOP", variant=f"TMazeSearch slam-{method}",
             transcendentals=c["transcendentals"], bytes_accessed=c["bytes accessed"], backend=jax.default_backend())


def state_bytes():
    """Bytes of env state per robot of TMazeSearch(pose_source="slam"), from its shapes (no compile)."""
    from jaxrobot.envs.tmaze_search import TMazeSearch, TMazeSearchConfig

    for name, kw in (("slam", dict(pose_source="slam")), ("true", dict(pose_source="true"))):
        st = jax.eval_shape(TMazeSearch(TMazeSearchConfig(**kw)).reset, jax.random.PRNGKey(0))
        nb = sum(int(np.prod(x.shape)) * np.dtype(x.dtype).itemsize for x in jax.tree_util.tree_leaves(st))
        print(f"state TMazeSearch pose_source={name}: {nb} bytes per robot", flush=True)
        emit("state bytes per robot", nb, "bytes", variant=f"TMazeSearch {name}")


def bench_updates(batches, mode, steps, dtype="float32"):
    ang = uniform_angles(BEAMS)
    suffix = "" if dtype == "float32" else f" {dtype}"
    for b in batches:
        key = jax.random.PRNGKey(0)
        poses = jnp.concatenate([jax.random.uniform(key, (b, 2), minval=1.0, maxval=H * RES - 1.0),
                                 jax.random.uniform(key, (b, 1), minval=-np.pi, maxval=np.pi)], -1)
        ranges = jax.random.uniform(jax.random.PRNGKey(1), (b, BEAMS), minval=0.3, maxval=RMAX * 1.2)
        for method in ("dense", "exact"):
            g0 = occ.init((H, W), RES, dtype=dtype)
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
            emit("map update", dt / steps * 1e3, "ms per batched update", batch=b, variant=f"{method} {mode}{suffix}",
                 compile_s=tc, updates_per_s=b * steps / dt, bytes_per_robot=nbytes)
            del grids


def bench_env(batches, steps):
    from jaxrobot.envs.tmaze_search import TMazeSearch, TMazeSearchConfig

    variants = (("slam-dense", dict(pose_source="slam", map_method="dense")),
                ("slam-exact", dict(pose_source="slam", map_method="exact")),
                ("slam-dense-soft", dict(pose_source="slam", map_method="dense", map_mode="soft")),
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


def step_cost(batch: int = 64):
    """XLA's cost analysis of one batched TMazeSearch step (SLAM and true pose): bytes accessed and
    FLOPs per robot per step, beside the state bytes per robot the step reads and writes."""
    from jaxrobot.envs.tmaze_search import TMazeSearch, TMazeSearchConfig

    for name, method in (("slam", "auto"), ("slam", "dense"), ("true", "auto"), ("true", "dense")):
        if method == "dense" and jax.default_backend() != "cpu":
            continue  # 'auto' is the dense form already
        env = TMazeSearch(TMazeSearchConfig(pose_source=name, map_method=method))
        if method == "dense":
            name = f"{name}, dense maps (the GPU's form)"
        st = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(0), batch))
        c = jax.jit(jax.vmap(env.step)).lower(st, jnp.zeros((batch, env.action_size))).compile()
        ca = c.cost_analysis()
        ca = (ca[0] if isinstance(ca, (list, tuple)) else ca) or {}
        acc, fl, sb = ca.get("bytes accessed", 0.0) / batch, ca.get("flops", 0.0) / batch, tree_bytes(st, batch)
        print(f"step TMazeSearch pose_source={name}: {sb} state bytes/robot, {acc:.4g} bytes accessed and "
              f"{fl:.4g} FLOP per robot per step (XLA cost analysis, B = {batch})", flush=True)
        emit("step bytes accessed per robot", acc, "bytes", batch=batch, variant=f"TMazeSearch {name}",
             flops_per_robot=fl, state_bytes_per_robot=sb)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("batch", type=int, nargs="*", default=[1024, 16384])
    ap.add_argument("--env-batch", type=int, nargs="*", default=[1024, 16384, 65536])
    ap.add_argument("--mode", default="soft", choices=["soft", "hard"])
    ap.add_argument("--steps", type=int, default=20, help="map updates inside one fori_loop")
    ap.add_argument("--env-steps", type=int, default=100, help="env steps inside one lax.scan")
    ap.add_argument("--no-env", action="store_true")
    ap.add_argument("--dtype", default="float32", choices=list(occ.LOG_ODDS_DTYPES), help="log-odds storage")
    ap.add_argument("--cost", action="store_true", help="print XLA cost analysis per robot (map update, SLAM step, "
                    "whole env step) and exit")
    a = ap.parse_args()
    print(f"device {jax.devices()[0].device_kind}, mode {a.mode}, {BEAMS} beams, {RMAX} m, {H}x{W} @ {RES} m, "
          f"{a.dtype}", flush=True)
    state_bytes()
    if a.cost:
        bench_cost(a.dtype)
        step_cost()
        return
    bench_updates(a.batch, a.mode, a.steps, a.dtype)
    if not a.no_env and a.env_batch:
        bench_env(a.env_batch, a.env_steps)


if __name__ == "__main__":
    main()
