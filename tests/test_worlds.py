"""Worlds: from_grid's merged boxes, add_objects validation and ordering, from_png."""
from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st
from hypothesis.extra import numpy as hnp
from _hyp import examples

import jaxrobot as jr
import reference as ref
from jaxrobot.worlds.types import FAR

PROP = settings(max_examples=examples(30), deadline=None, suppress_health_check=[HealthCheck.too_slow])


def rasterise_boxes(world):
    """Count, per cell, how many valid boxes of the world cover it (boxes back to cells)."""
    h, w = world.shape
    res = world.resolution
    cover = np.zeros((h, w), np.int64)
    boxes = np.asarray(world.boxes, np.float64)
    valid = np.asarray(world.box_valid)
    for (x0, y0, x1, y1), v in zip(boxes, valid):
        if not v:
            continue
        c = np.array([x0, y0, x1, y1]) / res
        ic = np.round(c)
        assert np.all(np.abs(c - ic) < 1e-3), f"box {[x0, y0, x1, y1]} is not on cell edges"
        j0, i0, j1, i1 = ic.astype(int)
        assert 0 <= i0 < i1 <= h and 0 <= j0 < j1 <= w, f"box {[x0, y0, x1, y1]} outside the grid or empty"
        cover[i0:i1, j0:j1] += 1
    return cover


def check_boxes(world, occ, hts=None, cols=None):
    occ = np.asarray(occ, bool)
    cover = rasterise_boxes(world)
    # exact cover of the solid cells, and disjoint (no cell covered twice)
    np.testing.assert_array_equal(cover, occ.astype(np.int64))
    res = world.resolution
    hts = np.where(occ, 2.5, 0.0) if hts is None else np.asarray(hts, np.float32)
    cols = np.broadcast_to(np.array([200, 200, 200], np.uint8), occ.shape + (3,)) if cols is None else np.asarray(cols)
    bh = np.asarray(world.box_height)
    bc = np.asarray(world.box_color)
    for k, ((x0, y0, x1, y1), v) in enumerate(zip(np.asarray(world.boxes, np.float64), np.asarray(world.box_valid))):
        if not v:
            assert min(x0, y0) >= FAR / 2, "padding boxes must sit far away"
            continue
        j0, i0, j1, i1 = np.round(np.array([x0, y0, x1, y1]) / res).astype(int)
        np.testing.assert_array_equal(hts[i0:i1, j0:j1], bh[k], err_msg=f"box {k} spans several heights")
        np.testing.assert_array_equal(cols[i0:i1, j0:j1], np.broadcast_to(bc[k], (i1 - i0, j1 - j0, 3)),
                                      err_msg=f"box {k} spans several colours")
    np.testing.assert_array_equal(np.asarray(world.occupancy), occ)
    np.testing.assert_allclose(np.asarray(world.heights), np.where(occ, hts, 0.0))


# ------------------------------------------------------------------------------------------------
# from_grid


@pytest.mark.parametrize("seed", range(10))
def test_from_grid_boxes_cover_random_plans(seed):
    rng = np.random.default_rng(seed)
    occ, hts, cols = ref.random_plan(rng, 40, 40)
    world = jr.worlds.from_grid(occ, resolution=0.05, heights=hts, colors=cols)
    check_boxes(world, occ, hts, cols)
    assert world.extent == pytest.approx((2.0, 2.0))


@pytest.mark.parametrize("seed", range(5))
def test_from_grid_boxes_cover_random_noise_grids(seed):
    rng = np.random.default_rng(100 + seed)
    h, w = rng.integers(1, 30, 2)
    occ = rng.random((h, w)) < rng.uniform(0.1, 0.9)
    hts = rng.choice([0.2, 1.0, 2.5], (h, w))
    cols = rng.choice([0, 128, 255], (h, w, 3))
    world = jr.worlds.from_grid(occ, resolution=0.1, heights=hts, colors=cols, max_boxes=h * w + 3)
    check_boxes(world, occ, hts, cols)
    assert world.num_boxes == h * w + 3
    assert int(np.asarray(world.box_valid).sum()) <= occ.sum()


@PROP
@given(occ=hnp.arrays(bool, st.tuples(st.integers(1, 12), st.integers(1, 12))), data=st.data())
def test_property_from_grid_boxes_cover(occ, data):
    h, w = occ.shape
    hts = data.draw(hnp.arrays(np.float64, (h, w), elements=st.sampled_from([0.5, 2.5])))
    cols = data.draw(hnp.arrays(np.uint8, (h, w, 3), elements=st.sampled_from([0, 255])))
    world = jr.worlds.from_grid(occ, resolution=0.05, heights=hts, colors=cols)
    check_boxes(world, occ, hts, cols)


def test_from_grid_defaults_and_empty_grid():
    occ = np.zeros((5, 7), bool)
    world = jr.worlds.from_grid(occ)
    assert world.num_boxes == 1 and not bool(world.box_valid[0])
    assert world.num_objects == 0 and world.resolution == 0.05
    occ[2, 3] = True
    world = jr.worlds.from_grid(occ)
    check_boxes(world, occ)
    assert float(world.box_height[0]) == 2.5


def test_from_grid_max_boxes_too_small_raises():
    occ = np.eye(6, dtype=bool)  # 6 boxes
    with pytest.raises(ValueError, match="max_boxes"):
        jr.worlds.from_grid(occ, max_boxes=5)
    check_boxes(jr.worlds.from_grid(occ, max_boxes=6), occ)


# The scene() of shared/bench/mjx_lidar_peer.py, copied here so that the test does not depend on
# shared/: boxes (cx, cy, hx, hy, hz) in metres, and cylinders (cx, cy, r, h).
PEER_BOXES = [
    (4.0, 0.05, 4.0, 0.05, 1.2),
    (4.0, 5.95, 4.0, 0.05, 1.2),
    (0.05, 3.0, 0.05, 3.0, 1.2),
    (7.95, 3.0, 0.05, 3.0, 1.2),
    (3.0, 1.2, 0.05, 1.2, 1.2),
    (3.0, 4.8, 0.05, 1.2, 1.2),
    (5.5, 3.0, 1.0, 0.05, 1.2),
    (1.5, 3.0, 1.4, 0.05, 1.2),
    (6.8, 1.5, 0.05, 0.6, 1.2),
    (6.8, 4.6, 0.05, 0.5, 1.2),
    (4.931339473785889, 1.8949762260665777, 0.2163894095744779, 0.20495829065855875, 0.7879621435201636),
    (6.806737925488508, 3.511851723682464, 0.49179862439359934, 0.36308749743962687, 0.861043454272661),
    (6.147804168026419, 0.6131448008167109, 0.5429617106350277, 0.2100756725916393, 0.7377932678579665),
    (1.7944582200974013, 4.743258827279456, 0.41658448809963666, 0.2899135671612154, 0.5536123327185951),
    (0.7925737637891481, 1.196559727197907, 0.4682497658774521, 0.394156853472275, 0.6692310668887523),
    (3.209007368980808, 5.386607691788213, 0.5923341355104921, 0.40566259534420845, 0.6902755657606898),
    (5.281437767882393, 2.4668228350996984, 0.2540386020089645, 0.41644650205822453, 0.6152125934854356),
    (2.709644753800899, 2.932009722392588, 0.5557951337396001, 0.4802130547868749, 0.5146771180254421),
    (4.486402848962375, 2.1449730771645226, 0.4377200120798787, 0.30137336765213996, 0.5349714003168968),
    (6.653865593632588, 1.6903564489602227, 0.44927485787441696, 0.22520460307471546, 0.7995864885920387),
    (5.952268490923047, 1.7489733263661704, 0.5505936923242816, 0.2175704104415583, 0.5016702363273963),
    (1.621900374884906, 2.7616289599165778, 0.5185297081149176, 0.26919266269812425, 0.3312127806386458),
    (3.3509525107863922, 1.5528626136444257, 0.23630121824764877, 0.37409971579605517, 0.47921767969135354),
    (5.169565170103244, 1.557674131047424, 0.5768452442025991, 0.3095330504734486, 0.3632971677421377),
]
PEER_CYLS = [
    (4.877935430470023, 5.050341854725764, 0.1, 0.3), (3.5945646520673313, 5.182034369715539, 0.1, 0.3),
    (3.999291533076, 2.641097399275563, 0.1, 0.3), (4.817451473704569, 5.376463225129556, 0.1, 0.3),
    (7.0528169895768045, 2.8082166686836616, 0.1, 0.3), (5.752556148096382, 2.9876289383405714, 0.1, 0.3),
    (4.199322689338039, 4.3717713634262765, 0.1, 0.3), (3.4196597756185616, 4.1255211445859015, 0.1, 0.3),
]


def rasterise_peer(rule: str, res: float = 0.05):
    """(occupancy, heights) of the peer scene's boxes on an 8 m x 6 m grid at `res`.

    rule 'centre': a cell is solid when its centre lies in a box (the counts quoted in the issue:
    4,508 cells, 491 row runs). rule 'grid_method': the peer's grid_method test
    |c - centre| <= half + res/2 (one more cell ring: 5,310 cells, 497 runs)."""
    h, w = int(6 / res), int(8 / res)
    yy, xx = np.mgrid[0:h, 0:w]
    x, y = (xx + 0.5) * res, (yy + 0.5) * res
    occ = np.zeros((h, w), bool)
    hz = np.zeros((h, w))
    pad = res / 2 if rule == "grid_method" else 0.0
    for cx, cy, hx, hy, top in PEER_BOXES:
        m = (np.abs(x - cx) <= hx + pad) & (np.abs(y - cy) <= hy + pad)
        occ |= m
        hz[m] = np.maximum(hz[m], top)
    return occ, hz


def row_runs(occ):
    return int(sum(np.sum(np.diff(np.concatenate([[0], r.astype(int), [0]])) == 1) for r in occ))


@pytest.mark.parametrize("rule, cells, runs", [("centre", 4508, 491), ("grid_method", 5310, 497)])
def test_greedy_merge_far_fewer_boxes_than_row_runs_on_peer_scene(rule, cells, runs):
    occ, hz = rasterise_peer(rule)
    assert int(occ.sum()) == cells
    assert row_runs(occ) == runs
    world = jr.worlds.from_grid(occ, resolution=0.05)
    check_boxes(world, occ)
    n = int(np.asarray(world.box_valid).sum())
    assert n <= 35, f"{n} greedy rectangles"  # the issue: ~30 (30 for 'centre', 32 for 'grid_method')
    assert n * 10 <= runs
    # merging only equal heights (walls 1.2 m, furniture its own height) still gives few boxes
    hts = np.where(occ, hz, 0.0)
    world_h = jr.worlds.from_grid(occ, resolution=0.05, heights=hts)
    check_boxes(world_h, occ, hts)
    assert int(np.asarray(world_h.box_valid).sum()) * 10 <= runs
    # and merge_rectangles itself agrees
    rects = jr.worlds.merge_rectangles(occ)
    assert len(rects) == n


def test_peer_scene_constants_match_shared_file():
    """The copied PEER_BOXES / PEER_CYLS are the peer file's scene() (skipped without shared/)."""
    path = Path(__file__).parents[2] / "shared" / "bench" / "mjx_lidar_peer.py"
    if not path.exists():
        pytest.skip(f"{path} not present")
    spec = importlib.util.spec_from_file_location("mjx_lidar_peer", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    boxes, cyls = mod.scene()
    np.testing.assert_allclose(np.array(boxes, float), np.array(PEER_BOXES), rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.array(cyls, float), np.array(PEER_CYLS), rtol=0, atol=1e-12)


# ------------------------------------------------------------------------------------------------
# add_objects

def base_world():
    occ = np.zeros((20, 20), bool)
    occ[5, 5:15] = True
    return jr.worlds.from_grid(occ, resolution=0.05)


GOOD = dict(xy=[[0.2, 0.3], [0.7, 0.8]], radius=[0.1, 0.2], height=[0.5, 1.0], color=[[255, 0, 0], [0, 255, 0]])


@pytest.mark.parametrize("override, word", [
    (dict(xy=[[np.nan, 0.3], [0.7, 0.8]]), "xy"),
    (dict(xy=[[0.2, np.inf], [0.7, 0.8]]), "xy"),
    (dict(xy=[0.2, 0.3]), "xy"),
    (dict(radius=[0.0, 0.2]), "radius"),
    (dict(radius=[0.1, -0.2]), "radius"),
    (dict(radius=[np.nan, 0.2]), "radius"),
    (dict(radius=[np.inf, 0.2]), "radius"),
    (dict(radius=[0.1]), "radius"),
    (dict(height=[0.0, 1.0]), "height"),
    (dict(height=[0.5, -1.0]), "height"),
    (dict(height=[0.5, np.inf]), "height"),
    (dict(height=[np.nan, 1.0]), "height"),
    (dict(base=[np.nan, 0.0]), "base"),
    (dict(base=[0.0, -np.inf]), "base"),
    (dict(color=[[256, 0, 0], [0, 255, 0]]), "color"),
    (dict(color=[[-1, 0, 0], [0, 255, 0]]), "color"),
    (dict(color=[[0.5, 0, 0], [0, 255, 0]]), "color"),
    (dict(color=[[np.nan, 0, 0], [0, 255, 0]]), "color"),
    (dict(color=[[0, 0, 0, 0], [0, 255, 0, 0]]), "color"),
    (dict(color=[[0, 0, 0]]), "color"),
    (dict(is_target=[True, False, True]), "is_target"),
], ids=lambda v: v if isinstance(v, str) else None)
def test_add_objects_validation_errors_name_the_problem(override, word):
    kw = {**GOOD, **override}
    with pytest.raises(ValueError) as e:
        jr.worlds.add_objects(base_world(), **kw)
    assert word in str(e.value), f"message {str(e.value)!r} does not name {word!r}"


@pytest.mark.parametrize("dtype", [np.uint8, np.int64, np.int32, np.int16, np.uint16, np.int8])
def test_add_objects_accepts_integer_color_dtypes(dtype):
    col = np.array([[255, 0, 0], [0, 127, 255]]).astype(dtype) if dtype != np.int8 else np.array([[1, 2, 3], [4, 5, 6]], dtype)
    world = jr.worlds.add_objects(base_world(), GOOD["xy"], GOOD["radius"], GOOD["height"], col)
    assert world.obj_color.dtype == np.uint8
    np.testing.assert_array_equal(np.asarray(world.obj_color), col.astype(np.int64))


def test_add_objects_accepts_integral_float_colors():
    world = jr.worlds.add_objects(base_world(), GOOD["xy"], GOOD["radius"], GOOD["height"],
                                  np.array([[255.0, 0.0, 0.0], [0.0, 10.0, 20.0]]))
    np.testing.assert_array_equal(np.asarray(world.obj_color), [[255, 0, 0], [0, 10, 20]])


def test_add_objects_order_and_labels_preserved_across_calls():
    w = base_world()
    w = jr.worlds.add_objects(w, [[0.1, 0.1], [0.2, 0.2]], [0.05, 0.06], [0.3, 0.4], [[1, 2, 3], [4, 5, 6]],
                              is_target=[False, True])
    w = jr.worlds.add_objects(w, [[0.3, 0.3], [0.4, 0.4], [0.5, 0.5]], [0.07, 0.08, 0.09], [0.5, 0.6, 0.7],
                              np.array([[7, 8, 9], [10, 11, 12], [13, 14, 15]], np.int64), base=[0.0, 0.2, 0.4],
                              is_target=[True, False, False])
    assert w.num_objects == 5
    # object k (in the order added) is slot k, i.e. label 2 + k
    np.testing.assert_allclose(np.asarray(w.obj_xy), [[0.1, 0.1], [0.2, 0.2], [0.3, 0.3], [0.4, 0.4], [0.5, 0.5]], atol=1e-7)
    np.testing.assert_allclose(np.asarray(w.obj_radius), [0.05, 0.06, 0.07, 0.08, 0.09], atol=1e-7)
    np.testing.assert_allclose(np.asarray(w.obj_height), [0.3, 0.4, 0.5, 0.6, 0.7], atol=1e-7)
    np.testing.assert_allclose(np.asarray(w.obj_base), [0.0, 0.0, 0.0, 0.2, 0.4], atol=1e-7)
    np.testing.assert_array_equal(np.asarray(w.obj_color), np.arange(1, 16).reshape(5, 3))
    np.testing.assert_array_equal(np.asarray(w.obj_target), [False, True, True, False, False])
    np.testing.assert_array_equal(np.asarray(w.obj_valid), True)
    # the boxes are untouched
    check_boxes(w, np.asarray(base_world().occupancy))


def test_add_objects_into_padded_world_reuses_slots():
    w = jr.worlds.pad_world(base_world(), max_objects=4)
    w = jr.worlds.add_objects(w, [[0.1, 0.1]], [0.05], [0.3], [[1, 2, 3]])
    assert w.num_objects == 4
    np.testing.assert_array_equal(np.asarray(w.obj_valid), [True, False, False, False])
    w = jr.worlds.add_objects(w, [[0.2, 0.2], [0.3, 0.3]], [0.05, 0.05], [0.3, 0.3], [[4, 5, 6], [7, 8, 9]])
    assert w.num_objects == 4
    np.testing.assert_array_equal(np.asarray(w.obj_valid), [True, True, True, False])
    np.testing.assert_allclose(np.asarray(w.obj_xy)[:3], [[0.1, 0.1], [0.2, 0.2], [0.3, 0.3]], atol=1e-7)
    w = jr.worlds.add_objects(w, [[0.4, 0.4], [0.5, 0.5]], [0.05, 0.05], [0.3, 0.3], [[1, 1, 1], [2, 2, 2]])
    assert w.num_objects == 5  # grows past the padding
    np.testing.assert_array_equal(np.asarray(w.obj_valid), True)
    np.testing.assert_allclose(np.asarray(w.obj_xy)[:, 0], [0.1, 0.2, 0.3, 0.4, 0.5], atol=1e-7)


def test_add_objects_outside_grid_and_overlapping_cells_allowed():
    w = base_world()  # 1 m x 1 m, wall cells at row 5
    xy = [[-0.5, -0.5], [0.0, 0.5], [5.0, 5.0], [0.5, 0.275], [1.02, 0.98]]
    w = jr.worlds.add_objects(w, xy, [0.1, 0.3, 0.2, 0.2, 0.1], [1.0] * 5, [[0, 0, 0]] * 5)
    np.testing.assert_allclose(np.asarray(w.obj_xy), xy, atol=1e-7)
    assert bool(np.asarray(w.obj_valid).all())


def test_add_objects_zero_objects():
    w = jr.worlds.add_objects(base_world(), np.zeros((0, 2)), np.zeros(0), np.zeros(0), np.zeros((0, 3), np.uint8))
    assert w.num_objects == 0


def test_stack_worlds_needs_same_shapes():
    a = base_world()
    b = jr.worlds.add_objects(base_world(), [[0.1, 0.1]], [0.05], [0.3], [[1, 2, 3]])
    with pytest.raises(ValueError):
        jr.worlds.stack_worlds([a, b])
    s = jr.worlds.stack_worlds([jr.worlds.pad_world(a, max_objects=2), jr.worlds.pad_world(b, max_objects=2)])
    assert s.obj_xy.shape == (2, 2, 2) and s.shape == (20, 20)


# ------------------------------------------------------------------------------------------------
# from_png

cv2 = pytest.importorskip("cv2")


def test_from_png_dark_is_solid_and_top_row_is_largest_y(tmp_path):
    h, w = 20, 30
    img = np.full((h, w), 255, np.uint8)
    img[0, :] = 0  # top row of the image: the north wall
    img[:, 0] = 40  # west wall
    img[12, 7] = 127  # just below the threshold: solid
    img[13, 7] = 128  # at the threshold: free
    img[3:6, 20:25] = 90  # a block
    path = tmp_path / "plan.png"
    assert cv2.imwrite(str(path), img)
    world = jr.worlds.from_png(path, resolution=0.1)
    occ = np.asarray(world.occupancy)
    assert occ.shape == (h, w)
    assert world.extent == pytest.approx((3.0, 2.0))
    np.testing.assert_array_equal(occ, img[::-1] < 128)
    assert occ[h - 1, :].all() and not occ[0, 1:].any()  # image top row = largest y
    assert occ[h - 1 - 12, 7] and not occ[h - 1 - 13, 7]
    # cell (i, j) = x in [j res, (j+1) res], y in [i res, (i+1) res]: the block's box
    check_boxes(world, occ)
    # the lidar sees the north wall at the top: from (1.5, 1.0) looking +y, the wall's face is y = 1.9
    r = float(jr.sensors.lidar(world, np.array([1.55, 1.0, np.pi / 2]), np.zeros(1), 5.0)[0])
    assert abs(r - 0.9) < 1e-3


def test_from_png_colour_image_and_wall_height(tmp_path):
    img = np.full((10, 12, 3), 255, np.uint8)
    img[4, 3:9] = (0, 0, 0)
    path = tmp_path / "plan_rgb.png"
    assert cv2.imwrite(str(path), img)
    world = jr.worlds.from_png(str(path), resolution=0.05, wall_height=1.5)
    occ = np.asarray(world.occupancy)
    assert occ.sum() == 6 and occ[10 - 1 - 4, 3:9].all()
    np.testing.assert_allclose(np.asarray(world.box_height)[np.asarray(world.box_valid)], 1.5)


def test_from_png_missing_file(tmp_path):
    path = tmp_path / "nope" / "missing.png"
    with pytest.raises(FileNotFoundError) as e:
        jr.worlds.from_png(path)
    assert str(path) in str(e.value)


def test_from_png_empty_file(tmp_path):
    path = tmp_path / "empty.png"
    path.write_bytes(b"")
    with pytest.raises(ValueError) as e:
        jr.worlds.from_png(path)
    assert str(path) in str(e.value)


@pytest.mark.parametrize("payload", [b"this is not an image at all\n" * 10, bytes(range(256)) * 4,
                                     b"\x89PNG\r\n\x1a\n" + b"\x00" * 40], ids=["text", "binary", "truncated-png"])
def test_from_png_garbage_file(tmp_path, payload):
    path = tmp_path / "garbage.png"
    path.write_bytes(payload)
    with pytest.raises(ValueError) as e:
        jr.worlds.from_png(path)
    assert str(path) in str(e.value)
