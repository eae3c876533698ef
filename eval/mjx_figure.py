"""Figure of the MJX backend (docs/img/mjx_push.png): an ObjectSearch apartment on `backend="mjx"`
with movable objects; the robot drives straight at the object with the most room behind it, pushes it
and backs off. Top-down at three times, with the robot's path (blue) and the object's (red): the
object slides where the robot pushes it, with floor friction, and the World the sensors see moves it
too. Prints the numbers of the run.

  python eval/mjx_figure.py [--out docs/img/mjx_push.png]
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
from jaxrobot.viz.topdown import draw_robots, draw_world, save_png  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default=os.path.join(REPO, "docs", "img", "mjx_push.png"))
    ap.add_argument("--steps", type=int, default=60)
    args = ap.parse_args(argv)
    import cv2

    from jaxrobot import robot as rb
    from jaxrobot.worlds.clearance import clearance

    env = jr.make("ObjectSearch", backend="mjx", physics={"movable": "all"})
    scene, world = env.physics, env.bank.world(0)
    oxy = np.asarray(world.obj_xy)
    valid = np.asarray(world.obj_valid)
    # the object with the longest free push line: robot 1 m on one side, 1 m of room on the other
    best = None
    for k in np.flatnonzero(valid):
        rk = float(np.asarray(world.obj_radius)[k])
        for ang in np.linspace(0, 2 * np.pi, 16, endpoint=False):
            u = np.array([np.cos(ang), np.sin(ang)])
            w_wo = world.replace(obj_valid=world.obj_valid.at[k].set(False))
            line = [oxy[k] - u * d for d in np.linspace(0.3, 1.0, 8)] + [oxy[k] + u * d for d in np.linspace(0, 1.2, 13)]
            room = min(float(clearance(w_wo, jnp.asarray(p))) for p in line)
            if best is None or room > best[0]:
                best = (room, k, u, rk)
    _, k_obj, u, rk = best
    start = oxy[k_obj] - u * 1.0
    pose = jnp.asarray([start[0], start[1], np.arctan2(u[1], u[0])], jnp.float32)
    target = oxy[k_obj]
    data = scene.init(0, pose, world.obj_xy)
    st = rb.init_robot(pose)
    drive = jax.jit(lambda d, st, a: scene.drive(d, 0, world, st, a, env.robot_params))
    robot, obj, worlds = [], [], []
    for k in range(args.steps):
        a = jnp.asarray([0.8 if k < args.steps * 2 // 3 else -0.6, 0.0], jnp.float32)
        st, data, w = drive(data, st, a)
        robot.append(np.asarray(st.pose))
        worlds.append(w)
        obj.append(np.asarray(w.obj_xy)[k_obj])
    robot, obj = np.array(robot), np.array(obj)
    scale = 60.0
    tiles = []
    for k in (0, args.steps // 2, args.steps - 1):
        img = draw_world(worlds[k], scale)
        h = img.shape[0]
        for path, col in ((robot[:k + 1, :2], (30, 90, 220)), (obj[:k + 1], (220, 40, 40))):
            pts = np.stack([path[:, 0] * scale, h - path[:, 1] * scale], -1).round().astype(np.int32)
            cv2.polylines(img, [pts.reshape(-1, 1, 2)], False, col, 2, cv2.LINE_AA)
        img = draw_robots(img, worlds[k], robot[k], radius=env.config.robot_radius, scale=scale)
        cv2.putText(img, f"t = {(k + 1) * env.config.dt:.1f} s", (8, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (0, 0, 0), 1)
        tiles.append(img)
    pad = np.full((tiles[0].shape[0], 6, 3), 255, np.uint8)
    out = np.concatenate([tiles[0], pad, tiles[1], pad, tiles[2]], 1)
    os.makedirs(os.path.dirname(args.out), exist_ok=True)
    save_png(out, args.out)
    moved = float(np.hypot(*(obj[-1] - target)))
    print(f"target moved {moved:.3f} m (from {np.round(target, 3)} to {np.round(obj[-1], 3)}); "
          f"robot path {np.hypot(*np.diff(robot[:, :2], axis=0).T).sum():.2f} m; "
          f"mjx time {float(data.time):.2f} s")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
