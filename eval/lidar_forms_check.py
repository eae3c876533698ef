"""Checks the two slab-test formulations of the lidar against each other and against the float64
numpy reference of tests/reference.py on B random poses of the peer scene. Run: python eval/lidar_forms_check.py [B]"""
import sys, importlib, numpy as np, jax, jax.numpy as jnp
sys.path.insert(0, "tests"); sys.path.insert(0, "eval")
import jaxrobot as jr, bench
from reference import lidar_ref
L = importlib.import_module("jaxrobot.sensors.lidar")
occ = bench.rasterise_peer(); w = jr.worlds.from_grid(occ, 0.05)
ang = jr.sensors.uniform_angles(64); B = int(sys.argv[1]) if len(sys.argv) > 1 else 65536
rng = np.random.default_rng(1); wx, wy = w.extent
P = jnp.asarray(np.stack([rng.uniform(0.3, wx - 0.3, B), rng.uniform(0.3, wy - 0.3, B), rng.uniform(-np.pi, np.pi, B)], -1), jnp.float32)
outs = {}
for form in ["select", "minmax"]:
    L._BOX_FORM = form
    outs[form] = np.asarray(jax.jit(lambda p: L.lidar(w, p, ang, 8.0))(P))
d = np.abs(outs["select"] - outs["minmax"])
idx = np.argwhere(d > 1e-3)
print("n rays differing > 1e-3:", len(idx))
Pn = np.asarray(P, np.float64)
for b, k in idx[:8]:
    ref = lidar_ref(occ, 0.05, Pn[b], np.asarray(ang, np.float64)[k:k+1], 8.0)[0]
    print(f"pose {Pn[b]} beam {k} angle {float(ang[k]):.6f}: select {outs['select'][b,k]:.6f} minmax {outs['minmax'][b,k]:.6f} ref {ref:.6f}")
# overall error of each against the reference on a sample
sel = rng.choice(B, 300, replace=False)
for form in outs:
    errs = [np.abs(outs[form][b] - lidar_ref(occ, 0.05, Pn[b], np.asarray(ang, np.float64), 8.0)).max() for b in sel]
    print(form, "max err vs float64 reference on 300 poses:", max(errs))
