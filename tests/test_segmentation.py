"""Depth segmentation + SegBoxes against hand-built scenes ray-cast analytically in float64 numpy
(truth from the scene's own primitives), plus symmetry / invariant property tests."""
from __future__ import annotations

import math
from types import SimpleNamespace

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st
from _hyp import examples
from scipy import ndimage

from jaxrobot.perception.segmentation import (INVALID, NOT_SALIENT, SALIENT, UNDETERMINED, SegConfig,
                                              backproject, segment_depth)

W, H = 128, 96
CAM = SimpleNamespace(width=W, height=H, hfov=math.radians(90.0), z=1.5, pitch=-0.6)
seg_j = jax.jit(segment_depth, static_argnums=1)
PROP = settings(max_examples=examples(8), deadline=None, suppress_health_check=[HealthCheck.too_slow])


class _Cam(SimpleNamespace):
    """Hashable duck-typed camera (jit static argument)."""

    def __hash__(self):
        return hash(tuple(sorted(vars(self).items())))

    def __eq__(self, o):
        return vars(self) == vars(o)


CAMH = _Cam(**vars(CAM))


def rays(cam):
    """(H, W, 3) float64 ray directions in the gravity frame (x fwd, y left, z up) scaled so that
    their component along the optical axis is 1 (so the hit parameter is the z-depth)."""
    f = (cam.width / 2) / math.tan(cam.hfov / 2)
    u = (np.arange(cam.width) + 0.5 - cam.width / 2) / f
    v = (np.arange(cam.height) + 0.5 - cam.height / 2) / f
    u, v = np.meshgrid(u, v)
    p = cam.pitch
    fwd = np.array([math.cos(p), 0.0, math.sin(p)])
    right = np.array([0.0, -1.0, 0.0])
    down = np.array([math.sin(p), 0.0, -math.cos(p)])
    return fwd + u[..., None] * right + v[..., None] * down


def render(cam, boxes, wall_x=None, max_depth=10.0):
    """Ray-cast floor z = 0, an optional wall plane x = wall_x and axis-aligned 3D boxes
    [(x0, y0, z0, x1, y1, z1), ...]. Returns depth (H, W) float64 (0 = nothing within max_depth),
    id (H, W) int (-1 none, 0 floor, 1 wall, 2 + k box k) and hit points (H, W, 3)."""
    d = rays(cam)
    o = np.array([0.0, 0.0, cam.z])
    t = np.full(d.shape[:2], np.inf)
    ids = np.full(d.shape[:2], -1)
    with np.errstate(divide="ignore", invalid="ignore"):
        tf = np.where(d[..., 2] < 0, -o[2] / d[..., 2], np.inf)
        ids = np.where(tf < t, 0, ids)
        t = np.minimum(t, tf)
        if wall_x is not None:
            tw = np.where(d[..., 0] > 0, (wall_x - o[0]) / d[..., 0], np.inf)
            ids = np.where(tw < t, 1, ids)
            t = np.minimum(t, tw)
        for k, b in enumerate(boxes):
            lo, hi = np.array(b[:3]), np.array(b[3:])
            t1 = (lo - o) / d
            t2 = (hi - o) / d
            tn = np.max(np.minimum(t1, t2), -1)
            tx = np.min(np.maximum(t1, t2), -1)
            hit = (tn <= tx) & (tx > 0)
            tb = np.where(hit, np.maximum(tn, 0), np.inf)
            ids = np.where(tb < t, 2 + k, ids)
            t = np.minimum(t, tb)
    ok = t <= max_depth
    pts = o + np.where(ok, t, 0)[..., None] * d
    return np.where(ok, t, 0.0), np.where(ok, ids, -1), pts


BOX40 = (2.0, 0.2, 0.0, 2.4, 0.6, 0.4)
TINY = (1.0, -0.35, 0.20, 1.03, -0.32, 0.23)  # a 3 cm cube hanging in the air
BORDER = (1.3, 1.8, 0.0, 1.7, 2.3, 0.5)  # cut by the left image edge
TABLE = (1.5, -1.2, 0.67, 2.3, -0.5, 0.70)  # a 3 cm thick table top (no legs)
ON_TABLE = (1.8, -0.95, 0.70, 2.0, -0.75, 0.95)
SCENE = [BOX40, TINY, BORDER, TABLE, ON_TABLE]


@pytest.fixture(scope="module")
def scene():
    depth, ids, pts = render(CAM, SCENE, wall_x=4.0)
    depth = depth.copy()
    hole = (slice(2, 8), slice(60, 70))  # missing depth on the wall
    assert np.all(ids[hole] == 1)
    depth[hole] = 0.0
    ids[hole] = -1
    seg = seg_j(jnp.asarray(depth, jnp.float32), CAMH, SegConfig())
    return depth, ids, pts, jax.tree_util.tree_map(np.asarray, seg)


@pytest.mark.slow
def test_scene_is_as_designed(scene):
    depth, ids, _, _ = scene
    for k in range(len(SCENE)):
        assert np.any(ids == 2 + k), f"box {k} not visible"
    border = ids == 4
    assert border[:, 0].any() and not border[:, -1].any()
    for k in (0, 1, 3, 4):  # these do not touch the image border
        m = ids == 2 + k
        assert not (m[0].any() or m[-1].any() or m[:, 0].any() or m[:, -1].any())
    assert (ids == 0).sum() > 1000 and (ids == 1).sum() > 1000


def test_backproject_matches_ray_cast(scene):
    depth, ids, pts, _ = scene
    p = np.asarray(backproject(jnp.asarray(depth, jnp.float32), CAM))
    ok = depth > 0
    np.testing.assert_allclose(p[ok], pts[ok], atol=2e-5 * 10)
    assert np.all(p[~ok] == np.array([0.0, 0.0, CAM.z], np.float32))


def test_scene_classes(scene):
    depth, ids, pts, seg = scene
    cls = seg.classes
    z = pts[..., 2]
    assert np.all((cls == INVALID) == (depth == 0))
    assert np.all(cls[ids == 0] == NOT_SALIENT), "floor"
    assert np.all(cls[ids == 1] == NOT_SALIENT), "wall"
    assert np.all(cls[ids == 2 + 3] == NOT_SALIENT), "table top and its rim"
    above = z > 0.05 + 1e-6
    assert np.all(cls[(ids == 2) & above] == SALIENT), "40 cm box"
    assert np.all(cls[ids == 3] == UNDETERMINED), "3 cm thing: too small"
    assert np.all(cls[(ids == 4) & above] == UNDETERMINED), "object cut by the border"
    on = (ids == 6) & (z > 0.70 + 0.05 + 1e-6)
    assert on.sum() > 20
    assert np.all(cls[on] == SALIENT), "object on the table"
    # nothing else is salient or undetermined
    objs = (ids >= 2) & (ids != 5)
    assert not np.any((cls == SALIENT) & ~objs)
    assert not np.any((cls == UNDETERMINED) & ~objs)


def test_scene_segboxes(scene):
    depth, ids, pts, seg = scene
    z = pts[..., 2]
    expect = {}  # truth box of the cluster pixels of each object -> class
    for k, cls, zmin in ((0, SALIENT, 0.05), (1, UNDETERMINED, 0.05), (2, UNDETERMINED, 0.05), (4, SALIENT, 0.75)):
        m = (ids == 2 + k) & (z > zmin + 1e-6)
        r, c = np.nonzero(m)
        expect[(r.min(), c.min(), r.max() + 1, c.max() + 1)] = (cls, m.sum())
    got = {tuple(int(v) for v in b): (int(k), int(n))
           for b, k, n, ok in zip(seg.boxes, seg.box_class, seg.box_pixels, seg.box_valid) if ok}
    assert got == expect
    assert seg.boxes.shape == (SegConfig().max_boxes, 4)
    assert np.all(seg.boxes[~seg.box_valid] == 0) and np.all(seg.box_class[~seg.box_valid] == INVALID)
    # extents: the 40 cm box shows its top and front: hypot(0.4, 0.4) horizontally
    i = list(got).index(next(b for b, v in expect.items() if v[1] == (((ids == 2) & (z > 0.05 + 1e-6)).sum())))
    ext = seg.box_extent[seg.box_valid][i]
    assert 0.4 <= ext <= math.hypot(0.4, 0.4) + 1e-3


def test_paper_rule_keeps_supports(scene):
    """`remove_supports=False` (Sec. II-A.2: only the floor and walls are removed): the 0.8 m x 0.7 m
    table top and the object on it form one cluster of extent <= hypot(0.8, 0.7) = 1.06 m, within
    10-150 cm, so both are SALIENT; floor and wall stay NOT_SALIENT, the other boxes as before."""
    depth, ids, pts, seg = scene
    got = jax.tree_util.tree_map(np.asarray, seg_j(jnp.asarray(depth, jnp.float32), CAMH,
                                                   SegConfig(remove_supports=False)))
    z = pts[..., 2]
    table, on = ids == 2 + 3, (ids == 6) & (z > 0.70 + 0.05 + 1e-6)
    assert np.all(got.classes[table] == SALIENT) and np.all(got.classes[on] == SALIENT)
    assert len(np.unique(got.clusters[table | on])) == 1
    assert np.all(got.classes[ids == 0] == NOT_SALIENT) and np.all(got.classes[ids == 1] == NOT_SALIENT)
    for k in (0, 1, 2):
        m = (ids == 2 + k) & (z > 0.05 + 1e-6)
        np.testing.assert_array_equal(got.classes[m], seg.classes[m])


def test_sizes_and_config(scene):
    """A larger min_size turns the 40 cm box undetermined; a smaller max_size too."""
    depth = jnp.asarray(scene[0], jnp.float32)
    ids = scene[1]
    z = scene[2][..., 2]
    m = (ids == 2) & (z > 0.05 + 1e-6)
    for cfg in (SegConfig(min_size=0.7), SegConfig(max_size=0.3)):
        cls = np.asarray(seg_j(depth, CAMH, cfg).classes)
        assert np.all(cls[m] == UNDETERMINED)


@pytest.mark.slow
def test_batch_vmap_matches_single(scene):
    d1 = jnp.asarray(scene[0], jnp.float32)
    d2, _, _ = render(CAM, [BOX40, ON_TABLE], wall_x=3.0)
    batch = jnp.stack([d1, jnp.asarray(d2, jnp.float32)])
    sb = seg_j(batch, CAMH)
    assert sb.classes.shape == (2, H, W) and sb.boxes.shape == (2, 16, 4)
    s2 = seg_j(jnp.asarray(d2, jnp.float32), CAMH, SegConfig())
    np.testing.assert_array_equal(np.asarray(sb.classes[0]), scene[3].classes)
    np.testing.assert_array_equal(np.asarray(sb.classes[1]), np.asarray(s2.classes))
    np.testing.assert_array_equal(np.asarray(sb.boxes[1]), np.asarray(s2.boxes))


def test_bad_input():
    with pytest.raises(ValueError, match="cam is"):
        segment_depth(jnp.zeros((10, 12)), CAM)
    with pytest.raises(ValueError, match="depth must be"):
        segment_depth(jnp.zeros((12,)), CAM)
    with pytest.raises(ValueError, match="needs attribute 'pitch'"):
        segment_depth(jnp.zeros((H, W)), SimpleNamespace(width=W, height=H, hfov=1.0, z=1.0))
    with pytest.raises(ValueError, match="min_size"):
        SegConfig(min_size=2.0, max_size=1.0)
    with pytest.raises(ValueError, match="normal_tol"):
        SegConfig(normal_tol=2.0)
    with pytest.raises(ValueError, match="config must be a SegConfig"):
        segment_depth(jnp.zeros((H, W)), CAM, config={"min_size": 0.1})


# ---------------------------------------------------------------------------------------------
# properties on random box scenes (one compiled shape)

@st.composite
def box_scenes(draw):
    n = draw(st.integers(1, 4))
    boxes = []
    for _ in range(n):
        x = draw(st.floats(1.0, 3.5))
        y = draw(st.floats(-1.5, 1.5))
        sx = draw(st.floats(0.02, 0.8))
        sy = draw(st.floats(0.02, 0.8))
        z0 = draw(st.sampled_from([0.0, 0.0, 0.3]))
        sz = draw(st.floats(0.02, 1.2))
        boxes.append((x, y, z0, x + sx, y + sy, z0 + sz))
    wall = draw(st.sampled_from([None, 4.0, 5.0]))
    drop = draw(st.integers(0, 2**31 - 1))
    return boxes, wall, drop


@PROP
@given(box_scenes())
def test_property_invariants(sc):
    """INVALID exactly where depth is missing; cluster pixels are exactly the SALIENT/UNDETERMINED
    ones; clusters are 4-connected; SegBoxes are the bounding boxes of their clusters (scipy);
    SALIENT clusters do not touch the border and have an extent in [min_size, max_size]."""
    boxes, wall, drop = sc
    depth, ids, _ = render(CAM, boxes, wall_x=wall)
    rng = np.random.default_rng(drop)
    depth = np.where(rng.random(depth.shape) < 0.02, 0.0, depth)
    seg = jax.tree_util.tree_map(np.asarray, seg_j(jnp.asarray(depth, jnp.float32), CAMH, SegConfig()))
    cls, cl = seg.classes, seg.clusters
    assert np.all((cls == INVALID) == (depth == 0))
    assert np.all((cl > 0) == ((cls == SALIENT) | (cls == UNDETERMINED)))
    cfg = SegConfig()
    for b, k, n, ext, lab, ok in zip(seg.boxes, seg.box_class, seg.box_pixels, seg.box_extent, seg.box_ids,
                                     seg.box_valid):
        if not ok:
            continue
        r0, c0, r1, c1 = b
        m = cl == lab
        assert lab == 1 + np.flatnonzero(m.ravel())[0]  # id = 1 + row-major index of its first pixel
        assert m.sum() == n
        assert ndimage.label(m)[1] == 1  # one 4-connected piece
        sl = ndimage.find_objects(m.astype(int))[0]
        assert (sl[0].start, sl[1].start, sl[0].stop, sl[1].stop) == (r0, c0, r1, c1)
        assert np.all(cls[m] == k)
        if k == SALIENT:
            assert cfg.min_size <= ext <= cfg.max_size
            assert not (m[0].any() or m[-1].any() or m[:, 0].any() or m[:, -1].any())
    # boxes are the largest clusters, in size order
    sizes = np.bincount(cl.ravel())[1:]
    sizes = np.sort(sizes[sizes > 0])[::-1][:cfg.max_boxes]
    np.testing.assert_array_equal(seg.box_pixels[seg.box_valid], sizes)


@PROP
@given(box_scenes())
def test_property_mirror(sc):
    """Mirroring the scene left-right (y -> -y) mirrors the classes."""
    boxes, wall, _ = sc
    mirrored = [(b[0], -b[4], b[2], b[3], -b[1], b[5]) for b in boxes]
    d1, _, _ = render(CAM, boxes, wall_x=wall)
    d2, _, _ = render(CAM, mirrored, wall_x=wall)
    np.testing.assert_allclose(d1[:, ::-1], d2, rtol=1e-12)
    d2 = d1[:, ::-1].copy()  # the same numbers, so that the check is exact
    c1 = np.asarray(seg_j(jnp.asarray(d1, jnp.float32), CAMH, SegConfig()).classes)
    c2 = np.asarray(seg_j(jnp.asarray(d2, jnp.float32), CAMH, SegConfig()).classes)
    np.testing.assert_array_equal(c1[:, ::-1], c2)


# ---------------------------------------------------------------------------------------------
# end to end on a rendered world (truth from the camera's label image)

@pytest.mark.slow
def test_rendered_world_end_to_end():
    cam_mod = pytest.importorskip("jaxrobot.sensors.camera")
    from jaxrobot.worlds.grid import add_objects, from_grid

    res = 0.05
    occ = np.zeros((80, 100), bool)  # 5 m x 4 m room
    occ[:2] = occ[-2:] = True
    occ[:, :2] = occ[:, -2:] = True
    heights = np.where(occ, 2.5, 0.0)
    # the table: x0, y0, x1, y1 = 3.0, 0.6, 3.8, 1.2 metres, a 0.7 m block
    occ[12:24, 60:76] = True
    heights[12:24, 60:76] = 0.7
    world = from_grid(occ, res, heights=heights, max_boxes=12)
    world = add_objects(world, [[2.6, 2.3], [3.4, 0.9], [3.6, 3.2]], [0.15, 0.07, 0.12], [0.5, 0.25, 0.4],
                        [[200, 40, 40], [40, 200, 40], [40, 40, 200]], base=[0.0, 0.7, 0.0])
    cam = cam_mod.Camera(width=W, height=H, hfov=math.radians(90.0), z=1.5, pitch=-0.6, max_depth=8.0)
    pose = jnp.array([0.6, 2.0, 0.0])
    frame = cam_mod.render(world, pose, cam)
    depth, label = np.asarray(frame.depth), np.asarray(frame.label)
    seg = jax.tree_util.tree_map(np.asarray, seg_j(frame.depth, cam, SegConfig()))
    cls = seg.classes
    z = seg.points[..., 2]
    # world xy of each pixel (the gravity frame is at the robot, heading +x here)
    wx = 0.6 + seg.points[..., 0]
    wy = 2.0 + seg.points[..., 1]
    assert np.all((cls == INVALID) == (depth == 0))
    assert np.all(cls[label == 0] == NOT_SALIENT), "floor"
    walls = (label == 1) & ((wx < 0.1 + 1e-3) | (wx > 4.9 - 1e-3) | (wy < 0.1 + 1e-3) | (wy > 3.9 - 1e-3))
    assert walls.sum() > 1000
    assert np.all(cls[walls] == NOT_SALIENT), "walls"
    top = (label == 1) & (np.abs(z - 0.7) < 1e-3)
    assert top.sum() > 30 and np.all(cls[top] == NOT_SALIENT), "table top"
    for k, base in ((0, 0.0), (1, 0.7), (2, 0.0)):
        m = label == 2 + k
        assert m.any()
        touches = m[0].any() or m[-1].any() or m[:, 0].any() or m[:, -1].any()
        m = m & (z > base + 0.05 + 1e-4)
        assert m.sum() > 10
        want = UNDETERMINED if touches else SALIENT
        assert np.all(cls[m] == want), f"object {k}"
    salient_objects = {int(k) for k in np.unique(label[cls == SALIENT])}
    assert {2, 3} <= salient_objects
    # SegBoxes: each salient object has a box holding all its salient pixels
    for k in (0, 1):
        r, c = np.nonzero((label == 2 + k) & (cls == SALIENT))
        assert any(ok and b[0] <= r.min() and b[1] <= c.min() and b[2] > r.max() and b[3] > c.max() and kk == SALIENT
                   for b, kk, ok in zip(seg.boxes, seg.box_class, seg.box_valid))
