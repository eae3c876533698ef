"""SeAM layers: cones against a float64 numpy pinhole reference, occlusion against exact ray-box
visibility (tests/reference.py), the paper's Fig. 3 behaviour (cones from several views converge to the
object's cell), surface / object-on-plane votes, log-odds numbers, invariants and vmap."""
from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st
from _hyp import examples

import reference as ref
from jaxrobot.mapping.semantic import (SeamCamera, SeamParams, box_far_limit, detection_cones, init_seam,
                                       log_odds_update, register_detections, register_on_plane,
                                       register_surfaces, seam_camera_from, seam_update, surface_votes)

RES = 0.1
H = W = 80  # 8 m x 8 m
CAM = SeamCamera(hfov=1.0, vfov=0.78, width=160.0, z=0.6, pitch=0.1, near=0.3, far=5.0,
                 object_size=0.2, min_pixels=3.0)
P = SeamParams()
PROP = settings(max_examples=examples(12), deadline=None, suppress_health_check=[HealthCheck.too_slow])

cones_j = jax.jit(lambda occ, pose, b, v: detection_cones(occ, pose, b, v, CAM, RES, P))
cones_raw_j = jax.jit(lambda occ, pose, b, v: detection_cones(occ, pose, b, v, CAM, RES, P, occlusion=False))
register_j = jax.jit(lambda layer, occ, pose, b, v: register_detections(layer, occ, pose, b, v, CAM, RES, P))


def room(walls=()):
    """Occupancy probability grid: 0.1 free, 0.9 on the border and on each wall rect (cells)."""
    occ = np.full((H, W), 0.1, np.float32)
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = 0.9
    for i0, i1, j0, j1 in walls:
        occ[i0:i1, j0:j1] = 0.9
    return occ


def project(cam, pose, pts):
    """Float64 pinhole projection of world points (N, 3) to normalised (u, v); also the camera-frame depth."""
    phi = pose[2] + cam.yaw
    c = np.array([pose[0] + cam.forward * math.cos(pose[2]), pose[1] + cam.forward * math.sin(pose[2]), cam.z])
    d = np.asarray(pts, np.float64) - c
    f = d[:, 0] * math.cos(phi) + d[:, 1] * math.sin(phi)
    left = -d[:, 0] * math.sin(phi) + d[:, 1] * math.cos(phi)
    up = d[:, 2]
    p = cam.pitch
    a = f * math.cos(p) - up * math.sin(p)  # optical axis
    b = f * math.sin(p) + up * math.cos(p)  # camera up
    u = 0.5 - (left / a) / (2 * math.tan(cam.hfov / 2))
    v = 0.5 - (b / a) / (2 * math.tan(cam.vfov / 2))
    return u, v, a


def cylinder_box(cam, pose, xy, r, h, base=0.0):
    """Image box [x_min, y_min, x_max, y_max] of a vertical cylinder: the bounding box of its projected
    bottom and top circles (the cylinder is their convex hull)."""
    t = np.linspace(0, 2 * np.pi, 1441)
    ring = np.stack([xy[0] + r * np.cos(t), xy[1] + r * np.sin(t)], -1)
    pts = np.concatenate([np.c_[ring, np.full(len(t), base)], np.c_[ring, np.full(len(t), base + h)]])
    u, v, a = project(cam, pose, pts)
    assert np.all(a > 0)
    return np.array([u.min(), v.min(), u.max(), v.max()], np.float32)


def ref_cone(cam, pose, box, near_far=True):
    """Float64 reference membership (no occlusion): signed margins (bearing, range) of every cell
    centre; a cell is in the cone when both margins are >= 0."""
    phi = pose[2] + cam.yaw
    cx = pose[0] + cam.forward * math.cos(pose[2])
    cy = pose[1] + cam.forward * math.sin(pose[2])
    ii, jj = np.mgrid[:H, :W]
    x, y = (jj + 0.5) * RES, (ii + 0.5) * RES
    rng = np.hypot(x - cx, y - cy)
    rel = (np.arctan2(y - cy, x - cx) - phi + np.pi) % (2 * np.pi) - np.pi
    tx, tz = math.tan(cam.hfov / 2), math.tan(cam.vfov / 2)
    vc = 0.5 * (box[1] + box[3])
    uc = 0.5 * (box[0] + box[2])
    lz = (0.5 - vc) * 2 * tz
    p = cam.pitch

    def bearing(u):
        return math.atan2((0.5 - u) * 2 * tx, math.cos(p) + math.sin(p) * lz)

    lo, hi = bearing(box[2]), bearing(box[0])
    # floor point of the box-centre ray: intersect the ray with the plane z = 0
    ray = np.array([math.cos(p) + math.sin(p) * lz, (0.5 - uc) * 2 * tx, -math.sin(p) + math.cos(p) * lz])
    floor = cam.z / -ray[2] * math.hypot(ray[0], ray[1]) if ray[2] < 0 else np.inf
    focal = 0.5 * cam.width / tx
    far = min(cam.far, cam.object_size * focal / cam.min_pixels, floor)
    m_bear = np.minimum(rel - lo, hi - rel)
    m_rng = np.minimum(rng - cam.near, far - rng)
    m_view = np.minimum(cam.hfov / 2 - np.abs(rel), np.minimum(rng - cam.near, cam.far - rng))
    return m_bear, m_rng, m_view, far


def test_cone_matches_numpy_reference():
    occ = np.zeros((H, W), np.float32)  # nothing occludes
    pose = np.array([1.2, 2.0, 0.5], np.float32)
    obj = (4.0, 3.6)
    box = cylinder_box(CAM, pose, obj, 0.12, 0.3)
    boxes = np.stack([box, [0.0, 0.0, 0.1, 0.1]]).astype(np.float32)
    cone, view = map(np.asarray, cones_raw_j(occ, pose, boxes, np.array([True, False])))
    m_bear, m_rng, m_view, far = ref_cone(CAM, pose, box)
    np.testing.assert_allclose(float(box_far_limit(CAM, box[None])[0]), far, rtol=1e-5)
    robust = (np.abs(m_bear) > 1e-4) & (np.abs(m_rng) > 1e-4)
    want = (m_bear >= 0) & (m_rng >= 0)
    assert want.sum() > 20
    np.testing.assert_array_equal(cone[robust], want[robust])
    rv = np.abs(m_view) > 1e-4
    np.testing.assert_array_equal(view[rv], (m_view >= 0)[rv])
    # the object's centre cell is in its cone; an invalid box votes for nothing
    assert cone[int(obj[1] / RES), int(obj[0] / RES)]
    none, _ = cones_raw_j(occ, pose, boxes, np.array([False, False]))
    assert not np.any(np.asarray(none))


def test_far_limit_floor_and_resolution():
    level = SeamCamera(hfov=1.0, vfov=0.78, width=160.0, z=0.6, pitch=0.0, far=5.0, object_size=0.2, min_pixels=3.0)
    tz = math.tan(0.39)
    # centre row 0.75: ray 0.5 * tan(vfov / 2) down per metre -> floor at z / (0.5 tz)
    b = np.array([[0.45, 0.7, 0.55, 0.8], [0.45, 0.2, 0.55, 0.4], [0.45, 0.9, 0.55, 1.0]], np.float32)
    far = np.asarray(box_far_limit(level, b))
    resolve = 0.2 * (80.0 / math.tan(0.5)) / 3.0
    assert far[0] == pytest.approx(min(5.0, resolve, 0.6 / (0.5 * tz)), rel=1e-5)
    assert far[1] == pytest.approx(min(5.0, resolve), rel=1e-5)  # box centre above the horizon: no floor cut
    assert far[2] == pytest.approx(0.6 / (0.9 * tz), rel=1e-5)


def test_occlusion_matches_exact_visibility():
    occ = room(walls=[(30, 50, 40, 42)])  # a 0.2 m x 2 m wall at x in [4.0, 4.2]
    pose = np.array([1.5, 4.0, 0.0], np.float32)
    box = np.array([[0.0, 0.3, 1.0, 0.6]], np.float32)  # the whole width
    cone, view = map(np.asarray, cones_j(occ, pose, box, np.array([True])))
    _, _, m_view, _ = ref_cone(CAM, pose, box[0])
    solid = occ > P.occ_threshold
    boxes = ref.cell_boxes(solid, RES)
    o = np.array([pose[0], pose[1]], np.float64)
    ii, jj = np.mgrid[:H, :W]
    cxy = np.stack([(jj + 0.5) * RES, (ii + 0.5) * RES], -1).reshape(-1, 2)
    dvec = cxy - o
    rng = np.hypot(dvec[:, 0], dvec[:, 1])
    t = ref.ray_boxes(o, dvec / rng[:, None], boxes)
    visible = (t > rng).reshape(H, W) & ~solid
    in_fov = m_view >= 0
    want = in_fov & visible
    assert not np.any(view & solid)
    agree = np.mean(view[in_fov] == want[in_fov])
    assert agree > 0.97, agree
    # disagreements only at shadow edges: every mismatch has a neighbour where the reference differs
    bad = np.argwhere((view != want) & in_fov)
    for i, j in bad:
        nb = want[max(i - 1, 0):i + 2, max(j - 1, 0):j + 2]
        assert nb.any() and not nb.all(), (i, j)
    # the shadow behind the wall is untouched by a registration
    layer = np.asarray(register_j(jnp.full((H, W), 0.5), occ, pose, box, np.array([True])))
    assert np.all(layer[35:45, 45:60] == 0.5)
    assert np.all(layer[solid] == 0.5)


def test_cones_converge_to_object_fig3():
    """Paper Fig. 3: one view leaves a long cone; views from four sides leave only the cells around the
    object's true position at the minimum."""
    occ = room()
    obj = np.array([4.3, 4.6])
    r, hgt = 0.1, 0.4
    layer = jnp.full((H, W), 0.5, jnp.float32)
    oi, oj = int(obj[1] / RES), int(obj[0] / RES)
    lows = []
    for k, ang in enumerate(np.deg2rad([20.0, 110.0, 200.0, 290.0])):
        d = 2.2 + 0.3 * k
        xy = obj + d * np.array([math.cos(ang), math.sin(ang)])
        heading = math.atan2(obj[1] - xy[1], obj[0] - xy[0]) + (0.2 if k % 2 else -0.15)  # off-centre
        pose = np.array([xy[0], xy[1], heading], np.float32)
        box = cylinder_box(CAM, pose, obj, r, hgt)
        layer = register_j(layer, occ, pose, box[None], np.array([True]))
        lay = np.asarray(layer)
        lows.append(int(np.sum(lay <= lay.min() + 1e-6)))
        assert lay[oi, oj] == pytest.approx(lay.min())  # the true cell is always among the lowest
    lay = np.asarray(layer)
    ai, aj = np.unravel_index(np.argmin(lay), lay.shape)
    assert max(abs(ai - oi), abs(aj - oj)) <= 2
    mi, mj = np.nonzero(lay <= lay.min() + 1e-6)
    assert np.all(np.hypot(mi - obj[1] / RES + 0.5, mj - obj[0] / RES + 0.5) <= 2.5)
    assert lows[0] > 10 * lows[-1] and lows[-1] <= 12, lows  # the attention region shrinks
    # four hits from 0.5: logit 4 * logit(p_hit)
    want = 1 / (1 + math.exp(-4 * math.log(P.p_hit / (1 - P.p_hit))))
    assert lay.min() == pytest.approx(max(want, P.p_min), rel=1e-5)
    # cells seen empty in all four views: logit 4 * logit(p_free)
    assert lay.max() == pytest.approx(1 / (1 + math.exp(-4 * math.log(P.p_free / (1 - P.p_free)))), rel=1e-5)


def test_log_odds_update_numbers():
    layer = jnp.full((2, 3), 0.5)
    lower = jnp.array([[True, False, False], [True, False, False]])
    higher = jnp.array([[True, True, False], [False, True, False]])
    out = np.asarray(log_odds_update(layer, lower, higher, P))
    np.testing.assert_allclose(out[:, 0], P.p_hit, rtol=1e-6)  # lower wins over higher
    np.testing.assert_allclose(out[:, 1], P.p_free, rtol=1e-6)
    assert np.all(out[:, 2] == 0.5)
    out2 = np.asarray(log_odds_update(out, lower, higher, P))
    l = math.log(P.p_hit / (1 - P.p_hit))
    assert out2[0, 0] == pytest.approx(1 / (1 + math.exp(-2 * l)), rel=1e-5)
    x = jnp.full((1, 1), 0.5)
    for _ in range(30):
        x = log_odds_update(x, jnp.ones((1, 1), bool), jnp.zeros((1, 1), bool), P)
    assert float(x[0, 0]) == pytest.approx(P.p_min)


def test_surface_votes_and_layer():
    rng = np.random.default_rng(0)
    n = 300
    pts = np.c_[rng.uniform(-0.5, 8.5, (n, 2)), rng.uniform(0, 1.0, n)].astype(np.float32)
    pts[5] = np.nan
    hor = rng.random(n) < 0.4
    val = rng.random(n) < 0.9
    surface, seen = map(np.asarray, surface_votes(pts, hor, val, (H, W), RES, 0.05))
    ws = np.zeros((H, W), bool)
    wn = np.zeros((H, W), bool)
    for p, hz, v in zip(pts.astype(np.float64), hor, val):
        if not v or not np.all(np.isfinite(p)):
            continue
        i, j = int(np.floor(p[1] / RES)), int(np.floor(p[0] / RES))
        if 0 <= i < H and 0 <= j < W:
            wn[i, j] = True
            ws[i, j] |= bool(hz and p[2] > 0.05)
    np.testing.assert_array_equal(surface, ws)
    np.testing.assert_array_equal(seen, wn)
    layer = np.asarray(register_surfaces(jnp.full((H, W), 0.5), pts, hor, val, RES, P))
    np.testing.assert_allclose(layer[ws], P.p_hit, rtol=1e-6)
    np.testing.assert_allclose(layer[wn & ~ws], P.p_free, rtol=1e-6)
    assert np.all(layer[~wn] == 0.5)


@pytest.mark.slow
def test_object_on_table_reaches_on_plane_layer_only():
    """An object on a low table (an obstacle in the laser map): the colour layer may not change on the
    table, the object-on-plane layer lowers exactly the table cells inside the cone."""
    occ = room(walls=[(40, 50, 40, 50)])  # table x, y in [4, 5]
    obj = np.array([4.5, 4.5])
    pose = np.array([2.0, 4.2, 0.1], np.float32)
    box = cylinder_box(CAM, pose, obj, 0.1, 0.2, base=0.7)
    ti, tj = np.mgrid[40:50, 40:50]
    top = np.c_[(tj.ravel() + 0.5) * RES, (ti.ravel() + 0.5) * RES, np.full(100, 0.7)]
    ii, jj = np.mgrid[:H, :W]
    fl = (ii < 40) & (jj >= 20) & (jj < 40)
    floor = np.c_[(jj[fl] + 0.5) * RES, (ii[fl] + 0.5) * RES, np.zeros(fl.sum())]
    pts = np.concatenate([top, floor]).astype(np.float32)
    hor = np.ones(len(pts), bool)  # floor and table top are both horizontal
    val = np.ones(len(pts), bool)
    maps = jax.jit(lambda m: seam_update(m, occ, pose, box[None], np.array([True]), pts, hor, val, CAM, RES, P))(
        init_seam((H, W)))
    colour, on_plane = np.asarray(maps.colour), np.asarray(maps.on_plane)
    table = np.zeros((H, W), bool)
    table[40:50, 40:50] = True
    assert np.all(colour[table] == 0.5)
    raw_cone, raw_view = map(np.asarray, cones_raw_j(occ, pose, box[None], np.array([True])))
    low = on_plane < 0.5
    np.testing.assert_array_equal(low, raw_cone & table)
    assert low[int(obj[1] / RES), int(obj[0] / RES)]
    surface, seen = map(np.asarray, surface_votes(pts, hor, val, (H, W), RES, P.surface_min_height))
    changed = on_plane != 0.5
    np.testing.assert_array_equal(changed, raw_view & seen)  # only where both cues vote
    np.testing.assert_array_equal(np.asarray(maps.surface) < 0.5, table)  # the floor is not a surface
    # register_on_plane alone gives the same layer
    alone = register_on_plane(jnp.full((H, W), 0.5), raw_cone, raw_view, surface, seen, P)
    np.testing.assert_array_equal(np.asarray(alone), on_plane)


@PROP
@given(st.floats(0.5, 7.5), st.floats(0.5, 7.5), st.floats(-math.pi, math.pi),
       st.floats(0.0, 0.8), st.floats(0.05, 0.2), st.floats(0.2, 0.8))
def test_invariants(x, y, th, u0, du, v0):
    """cone within view; obstacles and occluded cells never change; values stay in [p_min, p_max]."""
    occ = room(walls=[(20, 24, 10, 60)])
    pose = np.array([x, y, th], np.float32)
    boxes = np.array([[u0, v0 - 0.05, u0 + du, v0 + 0.05]], np.float32)
    cone, view = map(np.asarray, cones_j(occ, pose, boxes, np.array([True])))
    assert not np.any(cone & ~view)
    layer0 = jnp.full((H, W), 0.5)
    layer = np.asarray(register_j(layer0, occ, pose, boxes, np.array([True])))
    solid = occ > P.occ_threshold
    assert np.all(layer[solid] == 0.5)
    assert np.all((layer >= P.p_min - 1e-7) & (layer <= P.p_max + 1e-7))
    np.testing.assert_array_equal(layer < 0.5, cone)
    np.testing.assert_array_equal(layer > 0.5, view & ~cone)


def test_vmap_and_errors():
    occ = room()
    poses = jnp.array([[2.0, 2.0, 0.3], [6.0, 5.0, 2.5], [4.0, 1.0, 1.6]], jnp.float32)
    boxes = jnp.array([[0.4, 0.4, 0.6, 0.6]], jnp.float32)
    v = jnp.array([True])
    batched = jax.jit(jax.vmap(lambda p: register_detections(jnp.full((H, W), 0.5), occ, p, boxes, v, CAM, RES, P)))(poses)
    for k in range(3):
        np.testing.assert_array_equal(np.asarray(batched[k]), np.asarray(register_j(jnp.full((H, W), 0.5), occ, poses[k], boxes, v)))
    with pytest.raises(ValueError, match="boxes must be"):
        detection_cones(occ, poses[0], boxes[0], v, CAM, RES)
    with pytest.raises(ValueError, match="box_valid"):
        detection_cones(occ, poses[0], boxes, jnp.array([True, False]), CAM, RES)
    with pytest.raises(ValueError, match="hfov"):
        detection_cones(occ, poses[0], boxes, v, SeamCamera(hfov=0.0), RES)
    with pytest.raises(ValueError, match="points must be"):
        surface_votes(jnp.zeros((4, 2)), jnp.zeros(4, bool), jnp.zeros(4, bool), (H, W), RES)
    with pytest.raises(ValueError, match="shape"):
        init_seam((0, 3))


def test_seam_camera_from_sensor_camera_convention():
    from types import SimpleNamespace
    cam = SimpleNamespace(width=160, height=120, hfov=1.0, z=0.6, pitch=-0.1, yaw=0.2, max_depth=6.0)
    sc = seam_camera_from(cam, near=0.4)
    assert sc.pitch == pytest.approx(0.1) and sc.far == 6.0 and sc.near == 0.4 and sc.yaw == 0.2
    # one focal length: tan(vfov / 2) / tan(hfov / 2) = height / width
    assert math.tan(sc.vfov / 2) / math.tan(sc.hfov / 2) == pytest.approx(120 / 160)
