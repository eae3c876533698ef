"""Frontier extraction against scipy.ndimage (labelling, sizes, centroids)."""
from __future__ import annotations

import numpy as np
import jax
import jax.numpy as jnp
import pytest
from hypothesis import given, settings, strategies as st
from _hyp import examples
from scipy import ndimage

import jaxrobot as jr
from jaxrobot.mapping import frontiers as fr, occupancy as occ
from jaxrobot.sensors.lidar import lidar, uniform_angles

K = 12


def ref_frontiers(prob, res, connectivity=8):
    unk = prob == 0.5
    pad = np.pad(unk, 1)
    near = pad[:-2, 1:-1] | pad[2:, 1:-1] | pad[1:-1, :-2] | pad[1:-1, 2:]
    mask = (prob < 0.5) & near
    lab, n = ndimage.label(mask, structure=np.ones((3, 3)) if connectivity == 8 else None)
    comps = []
    for k in range(1, n + 1):
        ii, jj = np.nonzero(lab == k)
        comps.append((len(ii), ((jj + 0.5) * res).mean(), ((ii + 0.5) * res).mean()))
    comps.sort(key=lambda c: -c[0])
    return mask, comps


def _check(prob, res):
    f = jax.jit(lambda p: fr.frontiers(p, res, K))(jnp.asarray(prob))
    mask, comps = ref_frontiers(prob, res)
    np.testing.assert_array_equal(np.asarray(f.mask), mask)
    n = min(K, len(comps))
    assert int(np.sum(f.valid)) == n
    sizes = np.asarray(f.size)[:n]
    np.testing.assert_array_equal(sizes, [c[0] for c in comps[:n]])
    # centroids: match each slot to a reference component of the same size
    for s, (cx, cy) in zip(sizes, np.asarray(f.centroid)[:n]):
        cands = [c for c in comps if c[0] == s]
        assert min(abs(c[1] - cx) + abs(c[2] - cy) for c in cands) < 1e-4
    assert np.all(np.asarray(f.size)[n:] == 0) and not np.any(np.asarray(f.valid)[n:])
    lab = np.asarray(f.labels)
    for k in range(n):  # slot k's cells are one connected component of the reference of that size
        cells = lab == k + 1
        assert cells.sum() == sizes[k] and ndimage.label(cells, structure=np.ones((3, 3)))[1] == 1
    return f


@pytest.mark.slow
def test_frontiers_of_a_lidar_map():
    world, starts = jr.worlds.make_generator("apartment").make(2)
    ang = uniform_angles(90)
    g = occ.init(world.shape, world.resolution)
    scan_update = jax.jit(lambda g, p: occ.update(g, p, lidar(world, p, ang, 3.0), ang, 3.0, mode="hard"))
    for p in starts[:2]:
        g = scan_update(g, p)
    prob = np.asarray(occ.occupancy_probability(g))
    f = _check(prob, world.resolution)
    assert int(np.sum(f.valid)) >= 3


@settings(max_examples=examples(10), deadline=None)
@given(st.integers(0, 10_000))
def test_random_maps_match_scipy(seed):
    rng = np.random.default_rng(seed)
    # blobs of free / occupied / unknown
    base = ndimage.zoom(rng.uniform(0, 1, (6, 6)), 5, order=1)[:30, :30]
    prob = np.where(base < 0.4, 0.2, np.where(base < 0.6, 0.5, 0.9)).astype(np.float32)
    _check(prob, 0.1)


def test_errors():
    with pytest.raises(ValueError, match="max_frontiers"):
        fr.frontiers(jnp.full((4, 4), 0.5), 0.1, 0)
    with pytest.raises(ValueError, match="prob"):
        fr.frontier_mask(jnp.zeros((4,)))
