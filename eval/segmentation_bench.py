"""Throughput of RL-IAC depth segmentation (+ SegBoxes) and of the 39-d per-pixel RGB features on
batches of 96 x 128 frames.

usage: python3 eval/segmentation_bench.py [batch sizes...]   (default 64 1024)
Prints one line per (function, batch size): name, batch, frames/s, compile seconds.
Frames: floor + a wall + random boxes ray-cast analytically in numpy (16 distinct scenes tiled over
the batch); RGB: random colours. Timing: median of 5 calls after one warm-up (block_until_ready).
"""
import math
import statistics
import sys
import time
from types import SimpleNamespace

import jax
import jax.numpy as jnp
import numpy as np

from jaxrobot.perception.features import rgb_features
from jaxrobot.perception.segmentation import SegConfig, segment_depth

H, W = 96, 128


class Cam(SimpleNamespace):
    def __hash__(self):
        return hash(tuple(sorted(vars(self).items())))


CAM = Cam(width=W, height=H, hfov=math.radians(90.0), z=1.5, pitch=-0.6)


def scene_depth(rng):
    f = (W / 2) / math.tan(CAM.hfov / 2)
    u, v = np.meshgrid((np.arange(W) + 0.5 - W / 2) / f, (np.arange(H) + 0.5 - H / 2) / f)
    p = CAM.pitch
    d = (np.array([math.cos(p), 0, math.sin(p)]) + u[..., None] * np.array([0, -1.0, 0])
         + v[..., None] * np.array([math.sin(p), 0, -math.cos(p)]))
    o = np.array([0.0, 0.0, CAM.z])
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(d[..., 2] < 0, -o[2] / d[..., 2], np.inf)
        t = np.minimum(t, np.where(d[..., 0] > 0, rng.uniform(3, 6) / d[..., 0], np.inf))
        for _ in range(rng.integers(2, 8)):
            lo = np.array([rng.uniform(1, 4), rng.uniform(-2, 2), rng.choice([0.0, 0.4])])
            hi = lo + rng.uniform(0.05, 0.8, 3)
            t1, t2 = (lo - o) / d, (hi - o) / d
            tn, tx = np.max(np.minimum(t1, t2), -1), np.min(np.maximum(t1, t2), -1)
            t = np.minimum(t, np.where((tn <= tx) & (tx > 0), np.maximum(tn, 0), np.inf))
    return np.where(t <= 8.0, t, 0.0).astype(np.float32)


def bench(name, fn, x, batch):
    t0 = time.perf_counter()
    c = jax.jit(fn).lower(x).compile()
    comp = time.perf_counter() - t0
    jax.block_until_ready(c(x))
    ts = []
    for _ in range(5):
        t0 = time.perf_counter()
        jax.block_until_ready(c(x))
        ts.append(time.perf_counter() - t0)
    print(f"{name} batch={batch} frames_per_s={batch / statistics.median(ts):.1f} compile_s={comp:.2f} "
          f"device={jax.devices()[0].platform} size={H}x{W}", flush=True)


def main(sizes):
    rng = np.random.default_rng(0)
    scenes = np.stack([scene_depth(rng) for _ in range(16)])
    cfg = SegConfig()
    for b in sizes:
        depth = jnp.asarray(np.resize(scenes, (b, H, W)))
        rgb = jnp.asarray(rng.integers(0, 256, (b, H, W, 3), dtype=np.uint8))
        bench("segment_depth", lambda d: segment_depth(d, CAM, cfg), depth, b)
        bench("rgb_features", lambda x: rgb_features(x), rgb, b)


if __name__ == "__main__":
    main([int(a) for a in sys.argv[1:]] or [64, 1024])
