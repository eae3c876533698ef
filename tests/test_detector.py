"""jaxrobot.perception.detector: the exact box convention on a hand-built scene, detect against a
numpy box of the rendered labels, and the geometric fast path against detect on random scenes."""
from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxrobot as jr
import reference as ref
from jaxrobot.perception.detector import box_from_labels, box_iou, detect, detect_geometric
from jaxrobot.sensors.camera import Camera, render

RES = 0.05
H = W = 40
EXTENT = (W * RES, H * RES)
CAM = Camera(width=32, height=24, hfov=math.radians(70), z=0.7, pitch=math.radians(-15), max_depth=4.0)
MAXO = 6


def make_world(occ, heights=None, colors=None, objects=None):
    w = jr.worlds.from_grid(occ, resolution=RES, heights=heights, colors=colors, max_boxes=48)
    if objects is not None:
        w = jr.worlds.add_objects(w, objects["xy"], objects["radius"], objects["height"], objects["color"],
                                  base=objects.get("base"))
    return jr.worlds.pad_world(w, max_objects=MAXO)


def np_box(label_img, label):
    """Reference box from a label image (numpy)."""
    r, c = np.nonzero(np.asarray(label_img) == label)
    if r.size == 0:
        return np.zeros(4, np.float32)
    h, w = label_img.shape
    return np.array([c.min() / w, r.min() / h, (c.max() + 1) / w, (r.max() + 1) / h], np.float32)


def test_box_convention_hand_built():
    lab = -np.ones((6, 8), np.int32)
    lab[2:4, 3:6] = 5  # rows 2..3, columns 3..5
    lab[5, 7] = 5
    got = np.asarray(box_from_labels(jnp.asarray(lab), 5))
    np.testing.assert_allclose(got, [3 / 8, 2 / 6, 8 / 8, 6 / 6])
    np.testing.assert_array_equal(np.asarray(box_from_labels(jnp.asarray(lab), 4)), 0.0)
    one = -np.ones((6, 8), np.int32)
    one[0, 0] = 2
    np.testing.assert_allclose(np.asarray(box_from_labels(jnp.asarray(one), 2)), [0, 0, 1 / 8, 1 / 6])


@pytest.mark.slow
def test_detect_single_object_straight_ahead():
    """An object dead ahead at pitch 0: its box is centred horizontally and matches the projection."""
    occ = np.zeros((H, W), bool)
    objs = dict(xy=np.array([[1.6, 1.0]]), radius=np.array([0.2]), height=np.array([1.0]), color=np.array([[200, 0, 0]]))
    world = make_world(occ, objects=objs)
    cam = Camera(width=32, height=24, hfov=math.radians(70), z=0.7, pitch=0.0, max_depth=4.0)
    pose = jnp.array([0.4, 1.0, 0.0])
    box = np.asarray(detect(world, pose, cam, 2))
    lab = np.asarray(render(world, pose, cam).label)
    np.testing.assert_array_equal(box, np_box(lab, 2))
    assert box[0] + box[2] == pytest.approx(1.0)  # symmetric about the centre column
    # analytic columns: the tangent half-angle asin(r / d) projects to f * tan(.) pixels from the centre
    f = cam.focal
    half = f * math.tan(math.asin(0.2 / 1.2))
    c0 = math.ceil(cam.width / 2 - half - 0.5)
    assert box[0] == pytest.approx(c0 / cam.width)
    # top of the cylinder (z = 1.0) seen at the near rim, distance 1.0 m: rows above the horizon
    r0 = math.ceil(cam.height / 2 - f * (1.0 - 0.7) / 1.0 - 0.5)
    assert box[1] == pytest.approx(r0 / cam.height)
    assert box[3] == pytest.approx(1.0)  # the base is below the image's lower edge
    g = np.asarray(detect_geometric(world, pose, cam, 2))
    np.testing.assert_allclose(g, box, atol=1e-6)
    np.testing.assert_array_equal(np.asarray(detect(world, pose, cam, 3)), 0.0)  # padding slot: never seen
    np.testing.assert_array_equal(np.asarray(detect_geometric(world, pose, cam, 3)), 0.0)
    np.testing.assert_array_equal(np.asarray(detect_geometric(world, pose, cam, 0)), 0.0)  # floor is no object


@pytest.mark.slow
def test_occluded_object_is_not_detected():
    occ = np.zeros((H, W), bool)
    occ[15:25, 20:22] = True  # a 2.5 m wall between the camera and the object
    objs = dict(xy=np.array([[1.6, 1.0]]), radius=np.array([0.1]), height=np.array([0.5]), color=np.array([[200, 0, 0]]))
    world = make_world(occ, objects=objs)
    pose = jnp.array([0.4, 1.0, 0.0])
    np.testing.assert_array_equal(np.asarray(detect(world, pose, CAM, 2)), 0.0)
    np.testing.assert_array_equal(np.asarray(detect_geometric(world, pose, CAM, 2)), 0.0)
    behind = jnp.array([0.4, 1.0, np.pi])  # looking away
    np.testing.assert_array_equal(np.asarray(detect_geometric(world, behind, CAM, 2)), 0.0)


def _random_scene(seed):
    rng = np.random.default_rng(seed)
    occ, hts, cols = ref.random_plan(rng, H, W, n_walls=(1, 2), n_blocks=(2, 5))
    objs = ref.random_objects(rng, EXTENT, MAXO, r=(0.06, 0.2))
    objs["base"] = rng.choice([0.0, 0.3], MAXO)
    world = make_world(occ, hts, cols, objs)
    xy = ref.random_free_points(rng, occ, RES, 16, margin=0.05, objects=objs)
    poses = np.concatenate([xy, rng.uniform(-np.pi, np.pi, (16, 1))], -1).astype(np.float32)
    return world, poses


@pytest.mark.slow
def test_geometric_agrees_with_exact_on_random_scenes():
    """Over random scenes: the visible / not-visible decision agrees for >= 90% of (pose, object)
    pairs, and where both see an unoccluded object the boxes match (IoU high)."""
    exact_fn = jax.jit(jax.vmap(lambda w, p: jax.vmap(lambda l: detect(w, p, CAM, l))(jnp.arange(2, 2 + MAXO)),
                                in_axes=(None, 0)))
    geo_fn = jax.jit(jax.vmap(lambda w, p: jax.vmap(lambda l: detect_geometric(w, p, CAM, l))(jnp.arange(2, 2 + MAXO)),
                              in_axes=(None, 0)))
    agree, n, ious, ious_all, either, agree_either = 0, 0, [], [], 0, 0
    for seed in range(4):
        world, poses = _random_scene(seed)
        ex = np.asarray(exact_fn(world, poses))  # (16, MAXO, 4)
        ge = np.asarray(geo_fn(world, poses))
        assert np.array_equal(np.asarray(detect(world, poses[0], CAM, 2)), ex[0, 0])  # vmapped == single
        np.testing.assert_array_equal(np.asarray(jax.vmap(lambda p: detect(world, p, CAM, 3))(poses)), ex[:, 1])
        ve = ex.any(-1)
        vg = ge.any(-1)
        agree += int((ve == vg).sum())
        either += int((ve | vg).sum())
        agree_either += int((ve & vg).sum())
        n += ve.size
        both = ve & vg
        iou = np.asarray(box_iou(ex[both], ge[both]))
        ious_all.extend(iou.tolist())
        # unoccluded: the exact box equals the silhouette box up to one pixel at each edge
        ious.extend(iou[iou > 0.5].tolist())
        print(f"seed {seed}: visible exact {ve.sum()} geometric {vg.sum()} agree {(ve == vg).mean():.3f} "
              f"median IoU {np.median(iou) if iou.size else float('nan'):.3f}")
    assert n >= 300
    frac = agree / n
    print(f"visibility agreement {frac:.3f} over {n} pairs; IoU median {np.median(ious_all):.3f}, "
          f"p25 {np.percentile(ious_all, 25):.3f}")
    print(f"of {either} pairs seen by either path, both see {agree_either / either:.3f}")
    assert frac >= 0.95
    assert agree_either / either >= 0.8
    assert len(ious_all) >= 20 and np.median(ious_all) >= 0.8


def test_geometric_box_matches_pixels_for_lone_objects():
    """Lone objects in an empty room (no occluders): geometric box == exact box at almost every pose."""
    occ = np.zeros((H, W), bool)
    rng = np.random.default_rng(3)
    objs = dict(xy=rng.uniform(0.4, 1.6, (1, 2)), radius=np.array([0.15]), height=np.array([0.6]),
                base=np.array([0.2]), color=np.array([[0, 0, 250]]))
    world = make_world(occ, objects=objs)
    ang = rng.uniform(-np.pi, np.pi, 48)
    dist = rng.uniform(0.6, 1.8, 48)
    look = rng.uniform(-0.5, 0.5, 48)
    xy = objs["xy"][0] - dist[:, None] * np.stack([np.cos(ang), np.sin(ang)], -1)
    poses = np.concatenate([xy, (ang + look)[:, None]], -1).astype(np.float32)
    poses[:, :2] = np.clip(poses[:, :2], 0.05, 1.95)
    ex = np.asarray(jax.jit(jax.vmap(lambda p: detect(world, p, CAM, 2)))(poses))
    ge = np.asarray(jax.jit(jax.vmap(lambda p: detect_geometric(world, p, CAM, 2)))(poses))
    ve, vg = ex.any(-1), ge.any(-1)
    assert ve.sum() >= 20
    assert (ve == vg).mean() >= 0.95
    both = ve & vg
    px = np.abs(ex[both] - ge[both]) * np.array([CAM.width, CAM.height, CAM.width, CAM.height])
    assert np.mean(px.max(-1) < 0.5) >= 0.9  # identical boxes (pixel borders) in >= 90% of views
    assert px.max() <= 1.01  # never more than one pixel off
