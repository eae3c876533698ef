"""Figures of docs/perception.md and docs/mapping.md, made from real runs (CPU, about a minute).

    python3 eval/figures.py [--out docs/img]

1. camera_panels.png: a robot in the `apartment` world; the top-down view next to its camera's
   RGB, depth, labels, spectral saliency and RL-IAC depth segmentation (with SegBoxes).
2. mapping_build.png: a robot driving through the `office` world with a frontier-seeking
   controller (wavefront to the nearest frontier, `planning.follow`); at four moments the
   occupancy map built from its 64-beam lidar, the exploration (SLAYO) counts and the frontiers.
3. seam_cones.png: SeAM colour-cone registration of a red object seen from four poses in the
   apartment: the colour layer after 1, 2 and 4 views (red = attention), with the viewpoints.
Prints what each figure shows, with the numbers that the docs quote.
"""
from __future__ import annotations

import argparse
import math
import os

import jax
import jax.numpy as jnp
import numpy as np

import jaxrobot as jr
from jaxrobot.mapping import exploration as ex
from jaxrobot.viz import maps as vm


def camera_figure(out):
    world, starts = jr.worlds.make_generator("apartment").make(1)
    cam = jr.sensors.Camera(width=128, height=96, hfov=math.radians(70), z=0.9, pitch=math.radians(-20),
                            max_depth=6.0)
    # look from a start toward the middle of the room
    wx, wy = world.extent
    p = np.asarray(starts[0], np.float32)
    p[2] = math.atan2(wy / 2 - p[1], wx / 2 - p[0])
    frame = jax.jit(lambda q: jr.sensors.render(world, q, cam))(jnp.asarray(p))
    sal = jr.perception.saliency(frame.rgb, width=64)
    seg = jr.perception.segment_depth(frame.depth, cam)
    panels = jr.viz.camera_panels(frame, seg, np.asarray(sal), max_depth=cam.max_depth)
    top = jr.viz.draw_robots(jr.viz.draw_world(world, 50.0), world, p[None], 0.15, scale=50.0)
    img = jr.viz.compose(top, panels, panel_size=(192, 256), columns=3)
    jr.viz.save_png(img, os.path.join(out, "camera_panels.png"))
    cls = np.asarray(seg.classes)
    print(f"camera_panels.png: apartment seed 1, pose {np.round(p, 2).tolist()}; labels present "
          f"{sorted(np.unique(np.asarray(frame.label)).tolist())}; segmentation pixels: "
          + ", ".join(f"{n} {np.mean(cls == v):.2f}" for n, v in (("invalid", 0), ("not salient", 1),
                                                                   ("salient", 2), ("undetermined", 3)))
          + f"; {int(np.asarray(seg.box_valid).sum())} SegBoxes")


def mapping_figure(out, steps=400):
    world, starts = jr.worlds.make_generator("office").make(0)
    res = world.resolution
    H, W = world.shape
    angles = jr.sensors.uniform_angles(64)
    rmax = 6.0
    params = jr.robot.RobotParams()
    inflated_true = jr.planning.inflate(jr.planning.obstacle_grid(world), res, 0.25)

    def step(carry, _):
        robot, grid, expl = carry
        pose = robot.pose
        ranges = jr.sensors.lidar(world, pose, angles, rmax)
        grid = jr.mapping.update(grid, pose, ranges, angles, rmax, mode="hard")
        expl, _ = ex.update(expl, pose, ranges[::4], angles[::4], rmax)
        prob = jr.mapping.occupancy_probability(grid)
        known_free = prob < 0.5
        frontier = jr.mapping.frontier_mask(prob)
        # plan through cells not known to be occupied, inflated by the robot radius + margin
        blocked = jr.planning.inflate(prob > 0.5, res, 0.25) | inflated_true
        dist = jr.planning.wavefront(~blocked, frontier & ~blocked, res, max_iters=256)
        action = jr.planning.follow(dist, pose, res)
        action = jnp.where(jnp.isfinite(dist).any(), action, jnp.array([0.0, 1.0]))
        robot = jr.robot.step_robot(world, robot, action, params)
        return (robot, grid, expl), (pose, prob, expl.counts, frontier, known_free.sum())

    robot = jr.robot.init_robot(jnp.asarray(starts[0], jnp.float32))
    carry = (robot, jr.mapping.init((H, W), res), ex.init((H, W), res, step=64))
    _, (poses, probs, counts, fronts, nfree) = jax.jit(lambda c: jax.lax.scan(step, c, None, length=steps))(carry)
    poses, probs, counts, fronts = map(np.asarray, (poses, probs, counts, fronts))
    moments = [0, steps // 8, steps // 3, steps - 1]
    f = 2
    rows = []
    for t in moments:
        occ = vm.overlay_mask(vm.occupancy_image(probs[t]), fronts[t])
        occ = vm.draw_points(vm.upscale(occ, f), poses[: t + 1, :2], res, f, color=(255, 0, 255), radius=1)
        rows.append({f"occupancy + frontiers, step {t}": occ,
                     f"exploration counts, step {t}": vm.upscale(vm.counts_image(counts[t]), f)})
    panels = {k: v for r in rows for k, v in r.items()}
    top = jr.viz.draw_world(world, 2 * f / res / 2)
    img = jr.viz.compose(top, panels, columns=2)
    jr.viz.save_png(img, os.path.join(out, "mapping_build.png"))
    truth = np.asarray(world.occupancy)
    obs = probs[-1] != 0.5
    agree = np.mean((probs[-1][obs] > 0.5) == truth[obs])
    print(f"mapping_build.png: office seed 0, {steps} steps; known cells {obs.mean():.2f} of the grid; "
          f"observed cells agreeing with the floor plan {agree:.4f}; frontier cells at the end {int(fronts[-1].sum())}")


def seam_figure(out):
    world, starts = jr.worlds.make_generator("apartment").make(2)
    res = world.resolution
    H, W = world.shape
    # an object standing on the floor in the open (not on a shelf against a wall)
    ks = [int(i) for i in np.flatnonzero(np.asarray(world.obj_valid)) if float(world.obj_base[i]) == 0.0]
    k = ks[0] if ks else int(np.flatnonzero(np.asarray(world.obj_valid))[0])
    oxy = np.asarray(world.obj_xy[k], np.float64)
    cam = jr.sensors.Camera(width=64, height=48, hfov=math.radians(60), z=1.0, pitch=math.radians(-15), max_depth=6.0)
    scam = jr.mapping.seam_camera_from(cam)
    occ = jnp.asarray(jr.planning.obstacle_grid(world).astype(np.float32))
    layer = jr.mapping.init_seam((H, W)).colour
    # candidate viewpoints: free cells (robot radius + margin) 1-3 m from the object, from which the
    # object is detected; keep four with well-separated bearings
    free = ~np.asarray(jr.planning.inflate(jr.planning.obstacle_grid(world), res, 0.3))
    ii, jj = np.nonzero(free)
    cxy = np.stack([(jj + 0.5) * res, (ii + 0.5) * res], -1)
    d = np.hypot(*(cxy - oxy).T)
    cand = cxy[(d > 1.0) & (d < 3.0)]
    rng = np.random.default_rng(0)
    cand = cand[rng.permutation(len(cand))[:400]]
    poses = np.array([[x, y, math.atan2(oxy[1] - y, oxy[0] - x)] for x, y in cand], np.float32)
    boxes = np.asarray(jax.jit(jax.vmap(lambda q: jr.perception.detect(world, q, cam, 2 + k)))(jnp.asarray(poses)))
    seen = np.any(boxes != 0, -1)
    views = []
    for pose in poses[seen]:
        b = math.atan2(pose[1] - oxy[1], pose[0] - oxy[0])
        if all(abs(jr.robot.wrap_angle(b - math.atan2(v[1] - oxy[1], v[0] - oxy[0]))) > 0.6
               for v in views):
            views.append(pose)
        if len(views) == 4:
            break
    snaps = {}
    for i, pose in enumerate(views):
        box = jr.perception.detect(world, jnp.asarray(pose), cam, 2 + k)
        valid = jnp.any(box != 0)[None]
        layer = jr.mapping.register_detections(layer, occ, jnp.asarray(pose), box[None], valid, scam, res)
        snaps[f"colour layer after {i + 1} view(s)"] = np.asarray(layer)
    if not snaps:
        print("seam_cones.png: no usable views")
        return
    panels = {}
    f = 3
    for name, lay in snaps.items():
        im = vm.draw_points(vm.upscale(vm.seam_image(lay), f), oxy[None], res, f, color=(0, 0, 255), radius=3)
        im = vm.draw_points(im, np.stack(views)[:, :2], res, f, color=(255, 0, 255), headings=np.stack(views)[:, 2])
        panels[name] = im
    top = jr.viz.draw_world(world, f / res)
    img = jr.viz.compose(top, panels, columns=2)
    jr.viz.save_png(img, os.path.join(out, "seam_cones.png"))
    last = list(snaps.values())[-1]
    i, j = np.unravel_index(np.argmin(last), last.shape)
    err = math.hypot((j + 0.5) * res - oxy[0], (i + 0.5) * res - oxy[1])
    print(f"seam_cones.png: apartment seed 2, object {k} at {np.round(oxy, 2).tolist()}, {len(views)} views; "
          f"lowest cell after the last view {err:.2f} m from the object")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default="docs/img")
    ap.add_argument("--only", nargs="*", default=["camera", "mapping", "seam"])
    a = ap.parse_args()
    os.makedirs(a.out, exist_ok=True)
    if "camera" in a.only:
        camera_figure(a.out)
    if "mapping" in a.only:
        mapping_figure(a.out)
    if "seam" in a.only:
        seam_figure(a.out)


if __name__ == "__main__":
    main()
