"""The RL-IAC simulation's ground truth of objects of interest (furniture of 10-150 cm and the
objects, against a numpy back-projection of the rendered depth) and the frame bank's poses spread
across each region (farthest-point positions, stratified headings)."""
from __future__ import annotations

import functools
import math

import jax.numpy as jnp
import numpy as np
import pytest

from jaxrobot.sensors.camera import render
from jaxrobot.tasks import rliac as T


@functools.cache
def _sim():
    cfg = T.RliacSimConfig(regions="rooms", num_orientations=2)  # 10 regions: quick to build
    world, regions = T.build_world(cfg)
    return cfg, world, regions


def test_interest_boxes_are_the_furniture_of_10_to_150_cm():
    """max(hypot(dx, dy), height) in [0.1, 1.5] m, by hand from `Office.FURNITURE`: the lab and
    office cabinets (e.g. 0.6 x 0.8 x 1.2 m: 1.2), office2's table (0.8 x 0.8: 1.13) and the three
    hall tables (1.0 x 0.9: 1.35); desks (1.6 x 0.7: 1.75), benches, shelves (1.8 m tall), the
    counter (1.8 x 0.6: 1.9) and the display are not."""
    got = {tuple(np.round(b, 2)) for b in T.interest_boxes().tolist()}
    want = {(6.4, 0.1, 7.0, 0.9, 1.2), (7.1, 3.3, 7.6, 4.1, 1.1), (13.4, 1.7, 14.2, 2.5, 0.72),
            (14.7, 3.55, 15.9, 4.1, 1.1), (5.4, 8.3, 6.4, 9.2, 0.72), (9.0, 6.6, 10.0, 7.3, 0.72),
            (13.6, 7.0, 14.6, 7.9, 0.72)}
    assert got == want


@pytest.mark.slow
def test_interest_ids_against_numpy_backprojection():
    """A frame looking at the hall's centre table (9.0-10.0 x 6.6-7.3 m, 0.72 m) from 2 m: its
    structure pixels whose 3D point (numpy ray geometry from the rendered depth) lies within 3 cm
    of the table's block get the table's id, objects keep their labels, nothing else changes."""
    cfg, world, _ = _sim()
    cam = T.camera_of(cfg)
    pose = jnp.array([9.5, 8.8, -math.pi / 2], jnp.float32)  # in the hall, facing south to the table
    f = render(world, pose, cam)
    boxes = T.interest_boxes()
    m = int(world.obj_xy.shape[0])
    got = np.asarray(T.interest_ids(f.depth, f.label, pose, cam, boxes, m))
    depth, label = np.asarray(f.depth, np.float64), np.asarray(f.label)
    # numpy: pixel rays in the camera frame (x right, y down, z forward), pitched, then yawed
    fpx = (cam.width / 2) / math.tan(cam.hfov / 2)
    u = (np.arange(cam.width) + 0.5 - cam.width / 2) / fpx
    v = (np.arange(cam.height) + 0.5 - cam.height / 2) / fpx
    u, v = np.meshgrid(u, v)
    p = cam.pitch
    fwd = depth * (math.cos(p) + v * math.sin(p))  # horizontal distance along the heading
    left = -u * depth
    z = cam.z + depth * (math.sin(p) - v * math.cos(p))
    th = float(pose[2])
    wx = 9.5 + math.cos(th) * fwd - math.sin(th) * left
    wy = 8.8 + math.sin(th) * fwd + math.cos(th) * left
    want = label.copy()
    tol = 0.03
    for k, (x0, y0, x1, y1, h) in enumerate(boxes):
        inb = (wx >= x0 - tol) & (wx <= x1 + tol) & (wy >= y0 - tol) & (wy <= y1 + tol) & (z <= h + tol)
        want = np.where(inb & (label == 1) & (depth > 0) & (want == 1), 2 + m + k, want)
    assert (got != want).sum() <= 2  # float rounding at the block's faces
    table = 2 + m + 5  # hall_table_c
    assert (got == table).sum() > 50
    assert np.all(z[got == table] <= 0.72 + tol + 1e-6)
    assert np.all(got[label >= 2] == label[label >= 2]) and np.all(got[label <= 0] == label[label <= 0])


def test_spread_poses_cover_each_region_and_stratify_headings():
    cfg, world, regions = _sim()
    n = 8
    poses = T.spread_poses(regions, n, seed=3)
    assert poses.shape == (regions.num_regions, n, 3)
    pts = np.asarray(regions.samples)
    th, half = np.asarray(regions.theta), np.asarray(regions.theta_half)
    rng = np.random.default_rng(0)
    wins = 0
    for r in range(regions.num_regions):
        d = np.linalg.norm(pts[r][:, None] - poses[r, :, :2][None], axis=-1)
        assert np.allclose(d.min(0), 0.0, atol=1e-5)  # every position is a stored floor point
        cover = d.min(1).max()  # the farthest stored point from the chosen ones
        rand = [np.linalg.norm(pts[r][:, None] - pts[r][rng.choice(len(pts[r]), n, replace=False)][None],
                               axis=-1).min(1).max() for _ in range(9)]
        wins += cover <= np.median(rand)
        # headings: one per stratum of the orientation bin
        strata = np.floor((poses[r, :, 2] - (th[r] - half[r])) / (2 * half[r] / n) + 1e-6).astype(int)
        assert sorted(strata.tolist()) == list(range(n))
    assert wins >= 0.9 * regions.num_regions
    with pytest.raises(ValueError, match="n must be"):
        T.spread_poses(regions, 0)
