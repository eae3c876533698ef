"""Viewpoints: k-means against a numpy Lloyd's with the same init, farthest-point init against numpy,
dilation rings against scipy.ndimage, and the whole pipeline on a hand-built map."""
from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st
from _hyp import examples
from scipy import ndimage

from jaxrobot.planning.viewpoints import farthest_point_init, kmeans, ring_cells, viewpoints
from jaxrobot.planning.wavefront import inflate, point_mask, wavefront

RES = 0.1
H = W = 60  # 6 m x 6 m
PROP = settings(max_examples=examples(15), deadline=None, suppress_health_check=[HealthCheck.too_slow])
N, K = 200, 5

kmeans_j = jax.jit(lambda p, v, c: kmeans(p, v, c, iters=8))
fpi_j = jax.jit(lambda p, v: farthest_point_init(p, v, K))


def np_lloyd(p, valid, init, iters):
    c = init.astype(np.float64).copy()
    p = p.astype(np.float64)
    for _ in range(iters):
        a = np.argmin(((p[:, None] - c[None]) ** 2).sum(-1), 1)
        for m in range(len(c)):
            sel = valid & (a == m)
            if sel.any():
                c[m] = p[sel].mean(0)
    a = np.argmin(((p[:, None] - c[None]) ** 2).sum(-1), 1)
    counts = np.array([(valid & (a == m)).sum() for m in range(len(c))])
    return c, counts, np.where(valid, a, -1)


@PROP
@given(st.integers(0, 100_000))
def test_kmeans_matches_numpy_lloyd(seed):
    rng = np.random.default_rng(seed)
    centres = rng.uniform(0, 6, (4, 2))
    p = (centres[rng.integers(4, size=N)] + rng.normal(0, 0.4, (N, 2))).astype(np.float32)
    valid = rng.random(N) < 0.8
    init = p[rng.choice(np.nonzero(valid)[0], K, replace=False)]
    c, n, a = map(np.asarray, kmeans_j(p, valid, init))
    rc, rn, ra = np_lloyd(p, valid, init, 8)
    np.testing.assert_allclose(c, rc, atol=1e-4)
    np.testing.assert_array_equal(n, rn)
    np.testing.assert_array_equal(a, ra)


def test_farthest_point_init_matches_numpy_and_kmeans_edge_cases():
    rng = np.random.default_rng(3)
    p = rng.uniform(0, 5, (N, 2)).astype(np.float32)
    valid = rng.random(N) < 0.5
    got = np.asarray(fpi_j(p, valid))
    idx = [int(np.argmax(valid))]
    dmin = ((p - p[idx[0]]) ** 2).sum(-1).astype(np.float64)
    for _ in range(K - 1):
        nxt = int(np.argmax(np.where(valid, dmin, -1)))
        idx.append(nxt)
        dmin = np.minimum(dmin, ((p - p[nxt]) ** 2).sum(-1))
    np.testing.assert_allclose(got, p[idx], atol=1e-6)
    # two distinct valid points, five clusters: three stay empty
    v2 = np.zeros(N, bool)
    v2[[7, 9]] = True
    c, n, a = map(np.asarray, kmeans_j(p, v2, fpi_j(p, v2)))
    assert sorted(n.tolist()) == [0, 0, 0, 1, 1]
    assert set(a[v2].tolist()) == {0, 1} and np.all(a[~v2] == -1)
    with pytest.raises(ValueError, match="valid"):
        kmeans(p, v2[:-1], p[:K])


def ref_rings(att, res, dilate_m, max_regions):
    lab, n = ndimage.label(att, structure=np.ones((3, 3)))
    sizes = np.bincount(lab.ravel())[1:]
    # largest first, ties by first pixel index (the order used by component_boxes)
    first = ndimage.minimum(np.arange(att.size).reshape(att.shape), lab, np.arange(1, n + 1))
    order = sorted(range(n), key=lambda r: (-sizes[r], first[r]))[:max_regions]
    p = int(math.floor(dilate_m / res + 1e-6))
    o = np.arange(-p, p + 1) * res
    disc = np.hypot(o[:, None], o[None, :]) <= dilate_m + 1e-9
    cross = ndimage.generate_binary_structure(2, 1)
    edge = np.zeros_like(att)
    for r in order:
        d = ndimage.binary_dilation(lab == r + 1, structure=disc)
        edge |= d & ~ndimage.binary_erosion(d, structure=cross, border_value=0)
    return edge


@pytest.mark.slow
@pytest.mark.parametrize("max_regions", [1, 8])
def test_ring_cells_match_scipy(max_regions):
    rng = np.random.default_rng(5)
    att = np.zeros((H, W), bool)
    att[10:13, 12:16] = True
    att[40:42, 40:41] = True
    att[50:52, 2:5] = True  # near the border: the ring is cut by the grid's edge
    att |= rng.random((H, W)) < 0.002
    edge, _, _, _ = ring_cells(att, RES, 0.8, max_regions)
    np.testing.assert_array_equal(np.asarray(edge), ref_rings(att, RES, 0.8, max_regions))


def hand_map():
    """6 m x 6 m room: walls on the border, a table (solid) at x, y in [3.8, 4.2], an unknown strip
    x > 5 m, and a closed box (an unreachable pocket) with walls at x, y = 0.3 and 2.8 m."""
    occ = np.full((H, W), 0.1, np.float32)
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = 0.9
    occ[38:42, 38:42] = 0.9
    occ[:, 50:59] = 0.5
    occ[3:29, 3] = occ[3:29, 28] = occ[3, 3:29] = occ[28, 3:29] = 0.9
    layer = np.full((H, W), 0.5, np.float32)
    layer[38:42, 38:42] = 0.2  # attention on the table (object-on-plane)
    layer[15, 15] = 0.3  # attention inside the closed pocket: its whole ring is unreachable
    layer[45:47, 8:10] = 0.6  # seen empty: no attention
    return occ, layer


@pytest.mark.slow
def test_pipeline_on_hand_built_map():
    occ, layer = hand_map()
    robot = np.array([4.5, 1.5])
    free = ~inflate(occ > 0.65, RES, 0.2) & (occ < 0.4)
    dist = jax.jit(lambda f, g: wavefront(f, g, RES))(free, point_mask((H, W), RES, robot))
    vp = jax.jit(lambda l, o, d: viewpoints(l, o, d, RES, k=4, dilate_m=1.0, min_clearance=0.3))(layer, occ, dist)
    xy, cen, hd, n, ok = (np.asarray(a) for a in (vp.xy, vp.centroid, vp.heading, vp.count, vp.valid))
    assert ok.sum() == 4 and np.all(n[ok] > 3)
    d = np.asarray(dist)
    table = np.array([4.0, 4.0])
    ii, jj = np.mgrid[:H, :W]
    cells = np.stack([(jj + 0.5) * RES, (ii + 0.5) * RES], -1)
    att_xy = cells[layer < 0.5]
    solid_xy = cells[occ > 0.65]
    for m in np.nonzero(ok)[0]:
        i, j = int(xy[m, 1] / RES), int(xy[m, 0] / RES)
        assert np.isfinite(d[i, j]) and occ[i, j] < 0.4  # reachable, known free
        assert np.min(np.hypot(*(solid_xy - xy[m]).T)) >= 0.3  # clear of obstacles
        dmin = np.min(np.hypot(*(att_xy - xy[m]).T))
        assert 1.0 - RES - 1e-5 < dmin <= 1.0 + 1e-5  # on the ring ~1 m from the table's attention
        want = math.atan2(table[1] - xy[m, 1], table[0] - xy[m, 0])
        assert abs((hd[m] - want + np.pi) % (2 * np.pi) - np.pi) < 1e-4  # faces the region centroid
        assert np.hypot(*(xy[m] - cen[m])) < 0.6  # the goal cell is near its centroid
    # spread around the table: the four viewpoints see it from different sides
    ang = np.sort(np.arctan2(xy[ok, 1] - 4.0, xy[ok, 0] - 4.0))
    gaps = np.diff(np.concatenate([ang, ang[:1] + 2 * np.pi]))
    assert gaps.max() < 3.0, ang
    # no viewpoint in the unknown strip or the closed pocket
    assert np.all(xy[ok, 0] < 5.0) and not np.any((xy[ok, 0] < 2.9) & (xy[ok, 1] < 2.9))


@pytest.mark.slow
def test_no_attention_no_viewpoints_and_vmap():
    occ, layer = hand_map()
    dist = jnp.zeros((H, W))
    f = jax.jit(jax.vmap(lambda l: viewpoints(l, occ, dist, RES, k=3)))
    layers = jnp.stack([jnp.full((H, W), 0.5), jnp.asarray(layer)])
    vp = f(layers)
    assert not np.any(np.asarray(vp.valid[0]))
    assert np.asarray(vp.valid[1]).sum() == 3
    single = jax.jit(lambda l: viewpoints(l, occ, dist, RES, k=3))(jnp.asarray(layer))
    np.testing.assert_allclose(np.asarray(vp.xy[1]), np.asarray(single.xy), atol=1e-6)
    with pytest.raises(ValueError, match="k must be"):
        viewpoints(layer, occ, dist, RES, k=0)
    with pytest.raises(ValueError, match="one \\(H, W\\) shape"):
        viewpoints(layer, occ[:-1], dist, RES)
