"""Throughput of the attention pipeline (saliency + bright regions + obstacle map + horizontal
surfaces + colour detector) on a batch of 48 x 64 frames.

usage: python3 eval/perception_bench.py [batch sizes...]   (default 256 4096)
Prints one line per batch size: batch, frames/s, compile seconds.
"""
import math
import sys
import time
from types import SimpleNamespace

import jax
import jax.numpy as jnp
import numpy as np

from jaxrobot.perception.colour import colour_model, detect_colour
from jaxrobot.perception.saliency import obstacle_map, salient_regions
from jaxrobot.perception.surfaces import horizontal_surfaces

H, W = 48, 64
CAM = SimpleNamespace(hfov=math.radians(60), z=1.0, pitch=math.radians(-15), yaw=0.0)
HIST = colour_model(np.array([200.0, 40.0, 30.0]), 0.04)


def frame_step(rgb, depth, pose):
    ob = obstacle_map(depth, CAM)
    sal, reg = salient_regions(rgb, ob)
    surf = horizontal_surfaces(depth, CAM, pose)
    det = detect_colour(rgb, HIST)
    return reg.boxes.sum() + reg.valid.sum() + surf.mask.sum() + surf.xyz.sum() + det.boxes.sum() + sal.sum()


def main(batches):
    f = jax.jit(jax.vmap(frame_step))
    rng = np.random.default_rng(0)
    for b in batches:
        rgb = jnp.asarray(rng.integers(0, 256, (b, H, W, 3)).astype(np.uint8))
        depth = jnp.asarray(rng.uniform(0.5, 6.0, (b, H, W)).astype(np.float32))
        pose = jnp.asarray(rng.uniform(-1, 1, (b, 3)).astype(np.float32))
        t0 = time.perf_counter()
        f(rgb, depth, pose).block_until_ready()
        comp = time.perf_counter() - t0
        n = 5
        t0 = time.perf_counter()
        for _ in range(n):
            out = f(rgb, depth, pose)
        out.block_until_ready()
        dt = (time.perf_counter() - t0) / n
        print(f"batch={b} frames_per_s={b / dt:.1f} compile_s={comp:.2f} device={jax.devices()[0].platform}", flush=True)


if __name__ == "__main__":
    main([int(a) for a in sys.argv[1:]] or [256, 4096])
