"""Figure of the wheeled MJX robot in an imported MJCF scene (docs/img/mjx_wheeled.png).

A room written as MJCF (walls, a table on 4 cm legs, a shelf turned 90 deg, a crate; every face off
the 0.05 m grid) is imported with `jr.worlds.from_mjcf`, and `MjxScene` with `physics.robot: wheeled`
drives the differential-drive robot through it under gravity: forward, an arc to the left, then
straight into the east wall, where it stops, and back off. Left: top-down, the World's exact boxes,
the path (blue) and the robot (bumper circle, the two tyres) at six times. Right: the robot seen from
its left side when it presses on the wall (tyres and casters on the floor, the bumper at the wall),
and its chassis height and pitch over time. Prints the numbers of the run.

  python eval/mjx_wheeled_figure.py [--out docs/img/mjx_wheeled.png]
"""
from __future__ import annotations

import argparse
import os
import sys

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if REPO not in sys.path:
    sys.path.insert(0, REPO)

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import jaxrobot as jr  # noqa: E402
from jaxrobot.physics import MjxScene, PhysicsConfig  # noqa: E402

ROOM = os.path.join(REPO, "eval", "scenes", "off_grid_room.xml")  # walls, a table, a shelf turned 90 deg, a crate

# (seconds, linear m/s, angular rad/s): forward, an arc to the left, straight at the east wall, back
PLAN = ((1.0, 0.4, 0.0), (1.0, 0.35, 0.8), (1.0, 0.35, -0.8), (6.0, 0.5, 0.0), (1.0, -0.3, 0.0))
DT = 0.1


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default=os.path.join(REPO, "docs", "img", "mjx_wheeled.png"))
    args = ap.parse_args(argv)
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import mujoco

    world = jr.worlds.from_mjcf(ROOM, others="ignore")
    radius = 0.15
    cfg = PhysicsConfig(robot="wheeled")
    scene = MjxScene(jr.worlds.stack_worlds([world]), radius, cfg)
    m = scene.mj_model
    gid = {n: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, n)
           for n in ("robot", "wheel_left", "wheel_right", "caster_front", "caster_back")}
    wx, wy = (float(v) for v in world.extent)
    start = jnp.asarray([0.5, 2.0, 0.0], jnp.float32)  # World metres (the room's south-west inner corner is
    # at about (0.2, 0.2)); the path passes between the crate and the table at y = 2.0 ... 2.3
    data = scene.init(0, start, world.obj_xy)
    step = jax.jit(lambda d, c: scene.step(d, 0, c, DT))
    t, poses, z, pitch, geoms = [], [], [], [], []
    for dur, v, w in PLAN:
        for _ in range(int(round(dur / DT))):
            data = step(data, jnp.asarray([v, w], jnp.float32))
            q = np.asarray(data.qpos, np.float64)
            qw, qx, qy, qz = q[3:7]
            t.append(float(data.time))
            poses.append(np.asarray(scene.pose(data), np.float64))
            z.append(q[2])
            pitch.append(np.degrees(np.arcsin(np.clip(2 * (qw * qy - qz * qx), -1, 1))))
            geoms.append({n: np.asarray(data.geom_xpos[g], np.float64) for n, g in gid.items()})
    t, poses, z, pitch = np.array(t), np.array(poses), np.array(z), np.array(pitch)
    # the step where the robot is closest to the east wall (the wall's inner face in World metres)
    east = float(np.max(np.asarray(world.boxes)[np.asarray(world.box_valid), 0]))
    k_wall = int(np.argmax(poses[:, 0]))
    gap = east - (poses[k_wall, 0] + radius)

    fig = plt.figure(figsize=(12, 5.2))
    ax = fig.add_axes([0.03, 0.08, 0.45, 0.86])
    for (x0, y0, x1, y1), ok in zip(np.asarray(world.boxes), np.asarray(world.box_valid)):
        if ok:
            ax.add_patch(plt.Rectangle((x0, y0), x1 - x0, y1 - y0, color="0.55"))
    ax.plot(poses[:, 0], poses[:, 1], color=(0.12, 0.35, 0.86), lw=1.5)
    for k in (0, 19, 29, 49, 69, len(t) - 1):
        x, y, th = poses[k]
        ax.add_patch(plt.Circle((x, y), radius, fill=False, color=(0.12, 0.35, 0.86), lw=1.2))
        for side in ("wheel_left", "wheel_right"):
            gx, gy, _ = geoms[k][side]
            c, s = np.cos(th), np.sin(th)
            ax.plot([gx - cfg.wheel_radius * c, gx + cfg.wheel_radius * c],
                    [gy - cfg.wheel_radius * s, gy + cfg.wheel_radius * s], color="k", lw=3, solid_capstyle="butt")
        ax.text(x, y + (radius + 0.05) * (1 if k % 20 < 10 else -1.6), f"{t[k]:.1f} s", ha="center", fontsize=8)
    ax.set_xlim(0, wx)
    ax.set_ylim(0, wy)
    ax.set_aspect("equal")
    ax.set_title("imported MJCF room (exact boxes), wheeled robot's path", fontsize=10)

    side = fig.add_axes([0.53, 0.45, 0.45, 0.5])
    x, y, th = poses[k_wall]
    fwd = np.array([np.cos(th), np.sin(th)])
    origin = poses[k_wall, :2]
    side.axhline(0.0, color="0.3", lw=1)
    side.axvspan(float((np.array([east, origin[1]]) - origin) @ fwd), 0.6, color="0.55")
    for name, rr, style in (("robot", radius, dict(fill=False, ls="--", color=(0.12, 0.35, 0.86))),
                            ("wheel_left", cfg.wheel_radius, dict(color="k")),
                            ("caster_front", cfg.caster_radius, dict(color="0.4")),
                            ("caster_back", cfg.caster_radius, dict(color="0.4"))):
        gx, gy, gz = geoms[k_wall][name]
        side.add_patch(plt.Circle(((np.array([gx, gy]) - origin) @ fwd, gz), rr, **style))
    side.set_xlim(-0.35, 0.35)
    side.set_ylim(-0.03, 0.25)
    side.set_aspect("equal")
    side.set_title(f"{t[k_wall]:.1f} s, from its left: tyre, casters, bumper (dashed); wall gap {1000 * gap:.1f} mm",
                   fontsize=9)
    side.set_xlabel("forward (m)", fontsize=8)

    hz = fig.add_axes([0.56, 0.08, 0.42, 0.25])
    hz.plot(t, 1000 * z, label="chassis z (mm)")
    hz.plot(t, pitch, label="pitch (deg)")
    hz.axvline(t[k_wall], color="0.6", ls=":")
    hz.set_xlabel("time (s)", fontsize=8)
    hz.legend(fontsize=8, loc="upper left")
    os.makedirs(os.path.dirname(args.out), exist_ok=True)
    fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out}: {len(t)} steps of {DT} s; end pose {np.round(poses[-1], 3).tolist()}; "
          f"closest to the east wall at {t[k_wall]:.1f} s: gap {1000 * gap:.2f} mm; chassis z "
          f"{1000 * z.min():.2f} .. {1000 * z.max():.2f} mm; |pitch| <= {np.abs(pitch).max():.2f} deg")


if __name__ == "__main__":
    main()
