"""Connected components (`jaxrobot.perception.components`) against scipy.ndimage.label / find_objects."""
import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from _hyp import examples
from scipy import ndimage

from jaxrobot.perception.components import component_boxes, component_reduce, label_components

H, W = 24, 32
K = 8
STRUCT = {4: ndimage.generate_binary_structure(2, 1), 8: np.ones((3, 3), bool)}


@functools.partial(jax.jit, static_argnames=("connectivity",))
def _label_and_boxes(mask, connectivity):
    lab = label_components(mask, connectivity=connectivity)
    return (lab,) + component_boxes(lab, K, return_ids=True)


def _ref_min_index_labels(mask, connectivity):
    """scipy labels mapped to 1 + min linear index of each component (independent of our scheme)."""
    lab, n = ndimage.label(mask, structure=STRUCT[connectivity])
    out = np.zeros(mask.shape, np.int64)
    flat = lab.ravel()
    for k in range(1, n + 1):
        idx = np.flatnonzero(flat == k)
        out.ravel()[idx] = idx.min() + 1
    return out, lab, n


def _ref_boxes(mask, connectivity):
    _, lab, n = _ref_min_index_labels(mask, connectivity)
    rows = []
    for k, sl in enumerate(ndimage.find_objects(lab), start=1):
        size = int((lab == k).sum())
        first = int(np.flatnonzero(lab.ravel() == k).min()) + 1
        rows.append((-size, first, (sl[0].start, sl[1].start, sl[0].stop, sl[1].stop), size))
    rows.sort()
    return rows[:K]


def _random_mask(seed, density):
    rng = np.random.default_rng(seed)
    m = rng.random((H, W)) < density
    return ndimage.binary_opening(m) if seed % 2 else m


@settings(max_examples=examples(25), deadline=None)
@given(seed=st.integers(0, 10_000), density=st.floats(0.2, 0.8), conn=st.sampled_from([4, 8]))
def test_labels_match_scipy_exactly(seed, density, conn):
    mask = _random_mask(seed, density)
    lab, boxes, sizes, valid, ids = _label_and_boxes(jnp.asarray(mask), conn)
    ref, _, n = _ref_min_index_labels(mask, conn)
    np.testing.assert_array_equal(np.asarray(lab), ref)
    rows = _ref_boxes(mask, conn)
    assert int(valid.sum()) == min(n, K)
    for i, (_, first, box, size) in enumerate(rows):
        assert int(ids[i]) == first
        assert int(sizes[i]) == size
        assert tuple(int(v) for v in boxes[i]) == box
    assert not np.any(np.asarray(boxes)[~np.asarray(valid)])


def _snake():
    """A one-pixel-wide serpentine: the worst case for plain min-propagation (path length ~ H*W/2)."""
    m = np.zeros((H, W), bool)
    m[::2, :] = True
    for r in range(1, H, 2):
        m[r, W - 1 if (r // 2) % 2 == 0 else 0] = True
    return m


@pytest.mark.parametrize("conn", [4, 8])
def test_snake_and_spiral_single_component(conn):
    m = _snake()
    lab, boxes, sizes, valid, ids = _label_and_boxes(jnp.asarray(m), conn)
    ref, _, n = _ref_min_index_labels(m, conn)
    assert n == 1
    np.testing.assert_array_equal(np.asarray(lab), ref)
    assert tuple(np.asarray(boxes[0])) == (0, 0, H, W) and int(sizes[0]) == m.sum()
    assert int(valid.sum()) == 1


def test_fixed_iterations_exact_when_enough_and_vmap():
    masks = np.stack([_random_mask(s, 0.55) for s in range(4)] + [_snake()])
    f = jax.jit(jax.vmap(lambda m: label_components(m, num_iters=40)))
    out = np.asarray(f(jnp.asarray(masks)))
    for m, o in zip(masks, out):
        np.testing.assert_array_equal(o, _ref_min_index_labels(m, 4)[0])
    # a single iteration cannot join the snake's far end: too few iterations leave it split
    one = np.asarray(label_components(jnp.asarray(_snake()), num_iters=1))
    assert len(np.unique(one[one > 0])) > 1


def test_8_connectivity_joins_diagonals_only_with_8():
    m = np.eye(6, dtype=bool)
    assert len(np.unique(np.asarray(label_components(m, connectivity=4)))) == 7
    l8 = np.asarray(label_components(m, connectivity=8))
    assert set(np.unique(l8)) == {0, 1}


def test_component_reduce_against_numpy():
    rng = np.random.default_rng(3)
    mask = _random_mask(5, 0.5)
    vals = rng.random((H, W)).astype(np.float32)
    lab = label_components(mask)
    _, _, valid, ids = component_boxes(lab, K, return_ids=True)
    labn = np.asarray(lab)
    for op, fn in [("min", np.min), ("max", np.max), ("sum", np.sum), ("mean", np.mean)]:
        got = np.asarray(component_reduce(lab, vals, ids, op))
        for i in range(K):
            if valid[i]:
                np.testing.assert_allclose(got[i], fn(vals[labn == int(ids[i])]), rtol=1e-5)


def test_bad_input():
    with pytest.raises(ValueError, match="mask must be"):
        label_components(np.zeros((2, 3, 4), bool))
    with pytest.raises(ValueError, match="connectivity"):
        label_components(np.zeros((3, 4), bool), connectivity=6)
    with pytest.raises(ValueError, match="max_components"):
        component_boxes(np.zeros((3, 4), np.int32), 0)
    with pytest.raises(ValueError, match="op must be"):
        component_reduce(np.zeros((3, 4), np.int32), np.zeros((3, 4)), jnp.zeros(2, jnp.int32), "median")
