"""Depth-camera throughput: frames/s of 64x48 depth + label renders, measured inside one jitted program.

Each measurement jits a `lax.fori_loop` of REPS renders of B robots (the poses rotate a little every
iteration, so nothing is hoisted out of the loop; a checksum of depth and labels is carried so
nothing is dead), compiles it (compile seconds reported), runs it once to warm up, then times the
median of 3 calls (block_until_ready). frames/s = B * REPS / time.

Scenes: apartment (make_generator("apartment").make(0)), office (make_generator("office").make(0)),
peer (the 24 boxes + 8 cylinders of /work/shared/bench/xla_render_baseline.py, exact boxes, built as
eval/bench.py does). Variants: full (no culling) and cull (Camera.max_primitives = MAXP, per robot
view culling; the overflow fraction is printed). With the peer script importable (--peer-dir, default
out/peer then ../shared/bench), its own `render` is timed side by side the same way.

    python3 eval/render_bench.py 1024 16384          # batch sizes
    python3 eval/render_bench.py 256 --scenes apartment --variants full
    python3 eval/render_bench.py 1024 4096 --scenes apartment --variants full --mjx   # + render_mjx

--mjx also times `jr.sensors.render_mjx` (`mjx.ray` per pixel, depth + geom id) on the same scenes
exported to MJCF (`jr.worlds.to_mjcf`) with the same camera and poses, as variant `mjx/<scene>`
(the objects, cylinders, which `mjx.ray` does not intersect, are left out).
"""
from __future__ import annotations

import argparse
import dataclasses
import math
import os
import statistics
import sys
import time

import numpy as np

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, REPO)
sys.path.insert(0, os.path.join(REPO, "eval"))

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402

import jaxrobot as jr  # noqa: E402
from jaxrobot.sensors.camera import Camera, render  # noqa: E402
from record import emit  # noqa: E402

REPS = 16
CAM = Camera(width=64, height=48, hfov=math.radians(60), z=1.0, pitch=math.radians(-15), max_depth=8.0)
MAXP = {"apartment": (12, 4), "office": (24, 8), "peer": (16, 8)}  # (box slots, object slots)


def scenes():
    import bench  # eval/bench.py: peer scene helpers
    grid = jr.worlds.from_grid(bench.rasterise_peer(), bench.RES)
    out = {"peer": bench.add_peer_cylinders(bench.peer_exact_world(grid))}
    for name in ("apartment", "office"):
        out[name] = jr.worlds.make_generator(name).make(0)[0]
    return out, bench.free_poses


def mjx_step(world):
    """Pi (B, 3) -> (depth, geom id) of `render_mjx` on `world` exported to MJCF (its own floor and
    boundary walls included), the camera CAM, poses in the World frame (the export keeps it)."""
    import mujoco
    from mujoco import mjx

    m = mujoco.MjModel.from_xml_string(jr.worlds.to_mjcf(world))
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    mx, dx = mjx.put_model(m), mjx.put_data(m, d)

    def step(Pi):
        fr = jr.sensors.render_mjx(mx, dx, Pi, CAM, unsupported="ignore")
        return fr.depth, fr.geom
    return step


def loop_fn(step, b):
    """jit(P -> checksum) running `step(P_i)` REPS times with P_i rotated by 0.01 rad each iteration."""
    def prog(P):
        def body(i, acc):
            Pi = P.at[:, 2].add(0.01 * i.astype(jnp.float32))
            depth, label = step(Pi)
            return acc + jnp.sum(depth) + jnp.sum(label).astype(jnp.float32)
        return jax.lax.fori_loop(0, REPS, body, jnp.float32(0))
    return jax.jit(prog)


def measure(name, fn, P, b, extra=""):
    t0 = time.perf_counter()
    compiled = fn.lower(P).compile()
    tc = time.perf_counter() - t0
    jax.block_until_ready(compiled(P))
    ts = []
    for _ in range(3):
        s = time.perf_counter()
        jax.block_until_ready(compiled(P))
        ts.append(time.perf_counter() - s)
    dt = statistics.median(ts)
    print(f"B={b:6d} {name:<24} {b * REPS / dt:11.3e} frames/s  compile {tc:6.2f} s  "
          f"({dt * 1e3:8.2f} ms / {REPS} renders){extra}", flush=True)
    emit("render frames/s", b * REPS / dt, "frames/s", batch=b, variant=f"{name} 64x48", compile_s=tc,
         ms_per_program=dt * 1e3, renders_per_program=REPS)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("sizes", type=int, nargs="*", default=None)
    ap.add_argument("--scenes", nargs="*", default=["apartment", "office", "peer"])
    ap.add_argument("--variants", nargs="*", default=["full", "cull"])
    ap.add_argument("--peer-dir", default=None)
    ap.add_argument("--mjx", action="store_true", help="also time render_mjx on each scene exported to MJCF")
    args = ap.parse_args()
    dev = jax.devices()[0]
    sizes = args.sizes or ([64, 256] if dev.platform == "cpu" else [1024, 4096, 16384])
    print(f"# device {dev.device_kind} ({dev.platform})  jax {jax.__version__}  camera 64x48  reps/program {REPS}",
          flush=True)
    worlds, free_poses = scenes()
    peer = None
    for d in ([args.peer_dir] if args.peer_dir else [os.path.join(REPO, ".peer"), os.path.join(REPO, "out", "peer"),
                                                      os.path.join(REPO, "..", "shared", "bench")]):
        if d and os.path.exists(os.path.join(d, "xla_render_baseline.py")):
            sys.path.insert(0, d)
            try:
                import xla_render_baseline as peer  # noqa: F811
            except Exception as e:  # noqa: BLE001
                print(f"# peer baseline not importable from {d}: {type(e).__name__}: {e}", flush=True)
            break
    for b in sizes:
        for s in args.scenes:
            world = worlds[s]
            P = jnp.asarray(free_poses(world, b))
            for v in args.variants:
                cam = CAM if v == "full" else dataclasses.replace(CAM, max_primitives=MAXP[s][0], max_objects=MAXP[s][1])

                def step(Pi, world=world, cam=cam):
                    fr = render(world, Pi, cam)
                    return fr.depth, fr.label
                extra = ""
                if v == "cull":
                    over = jax.jit(lambda P, world=world, cam=cam: render(world, P, cam).overflow)(P)
                    extra = f"  overflow {float(np.mean(np.asarray(over))):.3%} (max_primitives={cam.max_primitives}, max_objects={cam.max_objects})"
                measure(f"ours/{v}/{s}", loop_fn(step, b), P, b, extra)
            if args.mjx:
                measure(f"mjx/{s}", loop_fn(mjx_step(world), b), P, b)
        if peer is not None:
            P = jnp.asarray(free_poses(worlds["peer"], b))
            measure("xla-baseline/peer", loop_fn(peer.render, b), P, b)


if __name__ == "__main__":
    main()
