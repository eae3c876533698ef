"""Cost of Curious George's spectral saliency on frames of the paper's size (1024 x 768), one frame
and a batch, after compile, into a results.json.

The paper (Meger et al. 2008, Sec. III-B) reports 0.1 s per frame for spectral saliency + MSER on its
1024 x 768 Bumblebee images, against 3.0 s for the saliency toolbox it replaced. Three programs, each
jitted (the batch vmapped), timed on the host after one compile call (median of `--reps` calls):

    saliency_w64    `perception.saliency.saliency(rgb, width=64)`: opponent channels of the full frame,
                    downsampled to 64 columns (Hou & Zhang's map size, the pipeline's default), three
                    spectral residuals
    saliency_full   the same with width=1024: spectral residuals at the full 1024 x 768
    attend          `agents.baselines.attention.attend` with the default `AttentionConfig`: the obstacle
                    map from a 1024 x 768 depth image, the saliency map (64 columns) and the bright
                    regions (the stand-in for the paper's MSERs), the step whose 48 x 36 figure
                    `jaxrobot experiment curious-george` reports

The frames are synthetic (smooth random colour texture with discs, a depth ramp): the programs have
static shapes, so their cost does not depend on the content.

    python3 eval/saliency_fullres.py --out DIR [--batch 8] [--reps 5]
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
from jaxrobot._provenance import provenance  # noqa: E402
from jaxrobot.agents.baselines.attention import AttentionConfig, attend  # noqa: E402
from jaxrobot.experiments._common import write_json  # noqa: E402
from jaxrobot.perception.saliency import saliency  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from record import emit  # noqa: E402

H, W = 768, 1024


def frames(n: int, seed: int = 0):
    """(n, H, W, 3) uint8 colour frames and (n, H, W) float32 depth (metres)."""
    rng = np.random.default_rng(seed)
    low = rng.uniform(0, 255, (n, H // 32, W // 32, 3))
    rgb = np.repeat(np.repeat(low, 32, 1), 32, 2)
    yy, xx = np.mgrid[0:H, 0:W]
    for i in range(n):
        for _ in range(5):
            cy, cx, r = rng.uniform(0, H), rng.uniform(0, W), rng.uniform(20, 80)
            rgb[i][(yy - cy) ** 2 + (xx - cx) ** 2 < r * r] = rng.uniform(0, 255, 3)
    depth = np.broadcast_to(np.linspace(6.0, 1.0, H, dtype=np.float32)[:, None], (n, H, W)).copy()
    return rgb.astype(np.uint8), depth


def timed(fn, args, reps: int) -> dict:
    """{"compile_s", "call_s": median host seconds of a call after the compile call, "calls_s"}."""
    t0 = time.perf_counter()
    jax.block_until_ready(fn(*args))
    compile_s = time.perf_counter() - t0
    calls = []
    for _ in range(reps):
        t = time.perf_counter()
        jax.block_until_ready(fn(*args))
        calls.append(time.perf_counter() - t)
    return {"compile_s": compile_s, "call_s": statistics.median(calls), "calls_s": calls}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True, help="folder for results.json")
    ap.add_argument("--batch", type=int, default=8)
    ap.add_argument("--reps", type=int, default=5)
    a = ap.parse_args(argv)
    cfg = AttentionConfig()
    progs = {"saliency_w64": lambda rgb, d: saliency(rgb, width=64),
             "saliency_full": lambda rgb, d: saliency(rgb, width=W),
             "attend": lambda rgb, d: attend(rgb, d, cfg)[1].boxes}
    rgb, depth = frames(a.batch)
    rows = []
    for name, f in progs.items():
        for b in (1, a.batch):
            if b == 1:
                fn, args = jax.jit(f), (jnp.asarray(rgb[0]), jnp.asarray(depth[0]))
            else:
                fn, args = jax.jit(jax.vmap(f)), (jnp.asarray(rgb[:b]), jnp.asarray(depth[:b]))
            t = timed(fn, args, a.reps)
            row = {"program": name, "batch": b, "height": H, "width": W, **t,
                   "ms_per_frame": t["call_s"] / b * 1e3}
            rows.append(row)
            emit("ms per 1024 x 768 frame", row["ms_per_frame"], "ms", batch=b, variant=name,
                 compile_s=t["compile_s"], call_s=t["call_s"])
            print(f"{name:14s} batch {b:3d}: {row['ms_per_frame']:9.2f} ms / frame (call {t['call_s']:.3f} s, "
                  f"compile {t['compile_s']:.1f} s)", flush=True)
    os.makedirs(a.out, exist_ok=True)
    res = {"experiment": "saliency_fullres", "image": [H, W], "batch": a.batch, "reps": a.reps,
           "paper": {"s_per_frame": 0.1, "previous_s_per_frame": 3.0, "image": [768, 1024]},
           "compilation_cache_dir": getattr(jax.config, "jax_compilation_cache_dir", None),
           "rows": rows, "provenance": provenance()}
    write_json(os.path.join(a.out, "results.json"), res)
    print(f"wrote {os.path.join(a.out, 'results.json')}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
