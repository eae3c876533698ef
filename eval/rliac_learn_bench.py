"""Throughput of the whole RL-IAC *learn* step, rendering excluded, vmapped over B robots.

usage: python3 eval/rliac_learn_bench.py [batch sizes...] [--kind logistic,mlp] [--size 64x48]
       (default batches 16 256 1024)
Prints one line per (learner kind, batch): kind, batch, frames/s (learn steps per second summed
over robots), compile seconds.

One learn step per robot = depth segmentation (`segment_depth`) + 39-d RGB features
(`rgb_features`) + saliency estimation and the region error 1 - F1 against the segmentation
(`frame_errors`, Eq. 2) + meta-learner update (`meta_record`) + learner update (`learner_learn`
with the default LearnerConfig: 512 samples into a 4096-sample memory, 16 Adam steps of 256).
Frames: rendered once beforehand from the office world (seed 0) at random free poses, then tiled
over the batch. Timing: median of 5 calls after a warm-up (block_until_ready); each robot keeps
its own learner state.
"""
import math
import statistics
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

from jaxrobot.curiosity.learners import LearnerConfig, learner_init, learner_learn
from jaxrobot.curiosity.metrics import frame_errors
from jaxrobot.curiosity.progress import meta_init, meta_record, region_progress
from jaxrobot.perception.features import rgb_features
from jaxrobot.perception.segmentation import segment_depth
from jaxrobot.sensors.camera import Camera, render
from jaxrobot.worlds.bank import free_starts
from jaxrobot.worlds.generators import Office


def parse(argv):
    batches, kinds, size = [], ["logistic", "mlp"], (64, 48)
    it = iter(argv)
    for a in it:
        if a == "--kind":
            kinds = next(it).split(",")
        elif a == "--size":
            w, h = next(it).lower().split("x")
            size = (int(w), int(h))
        else:
            batches.append(int(a))
    return batches or [16, 256, 1024], kinds, size


def main():
    batches, kinds, (w, h) = parse(sys.argv[1:])
    cam = Camera(width=w, height=h, hfov=math.radians(60.0), z=1.0, pitch=-0.3)
    world, _ = Office().make(0)
    poses = free_starts(world, 0.3, 64, np.random.default_rng(0))
    fr = jax.jit(lambda p: render(world, p, cam))(jnp.asarray(poses))
    for kind in kinds:
        cfg = LearnerConfig(kind=kind)

        def step(state, meta, depth, rgb, region, key):
            seg = segment_depth(depth, cam)
            feats = rgb_features(rgb, space=cfg.space)
            err, _ = frame_errors(cfg, state, None, seg.classes, seg.classes, feats=feats)
            meta = meta_record(meta, region, err)
            state = learner_learn(cfg, state, feats, seg.classes, key)
            return state, meta, region_progress(meta)

        vstep = jax.jit(jax.vmap(step))
        for b in batches:
            idx = np.arange(b) % poses.shape[0]
            depth, rgb = fr.depth[idx], fr.rgb[idx]
            keys = jax.random.split(jax.random.PRNGKey(0), b)
            state = jax.vmap(lambda k: learner_init(cfg, k))(keys)
            meta = jax.vmap(lambda _: meta_init(16, 32))(jnp.arange(b))
            region = jnp.asarray(idx % 16, jnp.int32)
            t0 = time.perf_counter()
            c = vstep.lower(state, meta, depth, rgb, region, keys).compile()
            comp = time.perf_counter() - t0
            out = c(state, meta, depth, rgb, region, keys)
            jax.block_until_ready(out)
            ts = []
            for i in range(5):
                ks = jax.random.split(jax.random.PRNGKey(i + 1), b)
                t0 = time.perf_counter()
                out = c(out[0], out[1], depth, rgb, region, ks)
                jax.block_until_ready(out)
                ts.append(time.perf_counter() - t0)
            dt = statistics.median(ts)
            print(f"rliac_learn_{kind} {w}x{h} batch={b} frames_per_s={b / dt:.1f} compile_s={comp:.1f}", flush=True)


if __name__ == "__main__":
    main()
