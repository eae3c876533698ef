"""R_yolo against the robot's distance to the target (SLAYO-RL, Fig. 3(c)), for a camera geometry.

The robot stands on the T-maze's east arm facing a target 3 m ahead and closes in along the arm. For
each gap (metres between body and target) the exact (geometric) detector box gives R_yolo (Eq. 3-4).
Left: R_yolo against the gap, for the paper config's camera (64 x 64, 60 deg, 0.8 m, pitch -0.6)
and the TMazeSearch default (64 x 48, 60 deg, 0.3 m, pitch -0.1). Right: Fig. 3(c)'s reward over
the normalised image, f(distance to the bottom centre) * 1e-3, with the box centres of the approach.

    python3 eval/slayo_ryolo.py [--out docs/img/slayo/r_yolo_distance.png] [--json PATH]
"""
import argparse
import json
import os

import jax.numpy as jnp
import numpy as np

import jaxrobot as jr
from jaxrobot import rewards as rw
from jaxrobot.perception.detector import detect_geometric

CAMERAS = {
    "paper config: 0.8 m, pitch -0.6, 64x64": dict(camera_width=64, camera_height=64, camera_z=0.8,
                                                    camera_pitch=-0.6),
    "TMazeSearch default: 0.3 m, pitch -0.1, 64x48": {},
}


def approach(env, gaps):
    """(R_yolo (G,), box centres (G, 2) in [0, 1]) for the robot `gaps` (G,) metres from the east arm's
    far target, facing it."""
    for i in range(env.bank.worlds.obj_xy.shape[0]):
        w = env.bank.world(i)
        t = np.asarray(w.obj_xy)[0]
        if t[0] > 4.5:
            break
    r, c = [], []
    for g in gaps:
        x = t[0] - float(w.obj_radius[0]) - env.config.robot_radius - g
        box = detect_geometric(w, jnp.array([x, t[1], 0.0]), env.camera, 2)
        r.append(float(rw.r_yolo(box)))
        b = np.asarray(box)
        c.append(((b[0] + b[2]) / 2, (b[1] + b[3]) / 2) if b.any() else (np.nan, np.nan))
    return np.array(r), np.array(c)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default="docs/img/slayo/r_yolo_distance.png")
    ap.add_argument("--json", default=None, help="also write the numbers here")
    args = ap.parse_args(argv)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    gaps = np.linspace(0.0, 3.0, 31)
    fig, (a0, a1) = plt.subplots(1, 2, figsize=(11, 4.2))
    u = np.linspace(0, 1, 321)
    X, Y = np.meshgrid(u, u)
    field = 1e-3 / (1 + 10 ** (4 * np.hypot(X - 0.5, Y - 1.0) - 2))
    a1.imshow(field, extent=(0, 1, 1, 0), cmap="gray", vmin=0, vmax=1e-3)
    out = {}
    for k, (name, cam) in enumerate(CAMERAS.items()):
        r, c = approach(jr.make("TMazeSearch", **cam), gaps)
        out[name] = {"gap_m": gaps.tolist(), "r_yolo": r.tolist()}
        a0.plot(gaps, r * 1e3, "o-", ms=3, color=f"C{k}", label=name)
        a1.plot(c[:, 0], c[:, 1], "o-", ms=3, color=f"C{k}", label=name)
    a0.set_xlabel("gap between robot and target (m)")
    a0.set_ylabel("R_yolo (x 1e-3)")
    a0.set_ylim(0, 1)
    a0.grid(alpha=0.3)
    a0.legend(fontsize=8)
    a0.set_title("R_yolo along a straight approach")
    a1.set_xlabel("x (normalised image)")
    a1.set_ylabel("y (normalised image, 1 = bottom)")
    a1.set_title("Fig. 3(c): f(distance) over the image, box centres")
    a1.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    os.makedirs(os.path.dirname(args.out) or ".", exist_ok=True)
    fig.savefig(args.out, dpi=110)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=1)
    for name, v in out.items():
        r = np.array(v["r_yolo"])
        print(f"{name}: R_yolo {r[-1]:.2e} at 3 m, {r[0]:.2e} at contact")


if __name__ == "__main__":
    main()
