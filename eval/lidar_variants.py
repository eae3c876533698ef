"""Times formulations of the lidar's inner loop side by side on one device (kept as the record of
what was tried; see docs/benchmarks.md). Run: python eval/lidar_variants.py [B ...]"""
import sys
import time
import statistics
from pathlib import Path
import numpy as np
import jax
import jax.numpy as jnp
import jaxrobot as jr
from jaxrobot import _geometry as g  # noqa: E402
import importlib
L = importlib.import_module("jaxrobot.sensors.lidar")  # the module (the package re-exports the function)
sys.path.insert(0, str(Path(__file__).parent))
from record import emit  # noqa: E402

def scenes():
    """The benchmark's scenes: the peer scene rasterised at 0.05 m (31 boxes) and `apartment`."""
    sys.path.insert(0, str(Path(__file__).parent))
    import bench

    return {"peer-grid": jr.worlds.from_grid(bench.rasterise_peer(), 0.05), "apartment": jr.worlds.make_generator("apartment").make(0)[0]}


REP = 32


def timeit(f, x, reps=9):
    jax.block_until_ready(f(x))
    ts = []
    for _ in range(reps):
        t = time.perf_counter()
        jax.block_until_ready(f(x))
        ts.append(time.perf_counter() - t)
    return statistics.median(ts), min(ts)

def main():
    Bs = [int(b) for b in sys.argv[1:]] or [16384, 65536]
    ang = jr.sensors.uniform_angles(64)
    print("device", jax.devices()[0].device_kind, "jax", jax.__version__)
    orig_unroll, orig_chunk = g.UNROLL_ALL, g.CHUNK
    variants = {
        "select (default)": lambda: None,
        "select+chunk16-loop": lambda: (setattr(g, "UNROLL_ALL", 0), setattr(g, "CHUNK", 16)),
    }
    for name, w in scenes().items():
        for B in Bs:
            rng = np.random.default_rng(1)
            wx, wy = w.extent
            P = jnp.asarray(np.stack([rng.uniform(0.3, wx - 0.3, B), rng.uniform(0.3, wy - 0.3, B),
                                      rng.uniform(-np.pi, np.pi, B)], -1), jnp.float32)
            ref = None
            for vname, setup in variants.items():
                g.UNROLL_ALL, g.CHUNK = orig_unroll, orig_chunk
                setup()
                f = jax.jit(lambda p, w=w: L.lidar(w, p, ang, 8.0))

                @jax.jit
                def loop(p, w=w):  # REP scans in one program: throughput without per-call host latency
                    def body(i, acc):
                        q = p + jnp.array([1e-4, 1e-4, 1e-3]) * i.astype(jnp.float32)
                        return jnp.minimum(acc, L.lidar(w, q, ang, 8.0))
                    return jax.lax.fori_loop(0, REP, body, jnp.full(p.shape[:-1] + ang.shape, 8.0))
                t0 = time.perf_counter()
                c = f.lower(P).compile()
                tc = time.perf_counter() - t0
                nf = c.as_text().count(" fusion(")
                med, mn = timeit(f, P)
                lmed, lmn = timeit(loop, P, reps=5)
                out = np.asarray(f(P))
                ref = out if ref is None else ref
                print(f"{name:10s} B={B:6d} {vname:20s} compile {tc:5.2f}s fusions {nf:3d} per call "
                      f"{B*64/med:.3e} rays/s (min {B*64/mn:.3e})  in a {REP}-scan loop {B*64*REP/lmed:.3e} "
                      f"(min {B*64*REP/lmn:.3e})  max|diff| {np.abs(out-ref).max():.1e}", flush=True)
                emit("lidar rays/s in a loop", B * 64 * REP / lmed, "rays/s", batch=B, variant=f"{name} {vname}",
                     compile_s=tc, rays_per_s_per_call=B * 64 / med, fusions=nf, beams=64, max_range_m=8.0,
                     max_abs_diff=float(np.abs(out - ref).max()))
    g.UNROLL_ALL, g.CHUNK = orig_unroll, orig_chunk

if __name__ == "__main__":
    main()
