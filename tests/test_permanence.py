"""Object permanence (Curious George IV-D): view-angle histograms favouring new directions."""
import math

import jax
import jax.numpy as jnp
import numpy as np
from hypothesis import given, settings, strategies as st
from _hyp import examples

from jaxrobot.agents.baselines import frontier as F
from jaxrobot.agents.baselines import permanence as P


def test_histogram_update_matches_formula_and_seen_mask():
    hist = np.zeros((3, 8), np.float32)
    obj = np.array([[1.0, 1.0], [2.0, 0.5], [0.0, 0.0]], np.float32)
    pose = np.array([1.0, 3.0, 0.7], np.float32)
    seen = np.array([True, True, False])
    out = np.asarray(P.view_histogram_update(hist, obj, pose, seen, kappa=2.0))
    c = 2 * np.pi * (np.arange(8) + 0.5) / 8
    for k in range(2):
        a = math.atan2(pose[1] - obj[k, 1], pose[0] - obj[k, 0]) % (2 * np.pi)
        np.testing.assert_allclose(out[k], np.exp(2.0 * (np.cos(c - a) - 1.0)), rtol=1e-5, atol=1e-6)
    np.testing.assert_array_equal(out[2], 0.0)


def test_best_bin_is_the_unseen_direction():
    obj = jnp.array([[2.0, 2.0]])
    hist = jnp.zeros((1, 12))
    # one view from the east (angle 0): the favoured bin is the one opposite (west, angle ~ pi)
    h1 = P.view_histogram_update(hist, obj, jnp.array([3.0, 2.0, 0.0]), jnp.array([True]))
    a1, b1 = P.best_view_angle(h1[0])
    assert int(b1) in (5, 6) and abs(float(a1) - math.pi) <= math.pi / 12 + 1e-6
    # plus a view from the west: the favoured directions are north / south
    h2 = P.view_histogram_update(h1, obj, jnp.array([1.0, 2.0 + 1e-3, 0.0]), jnp.array([True]))
    a2, _ = P.best_view_angle(h2[0])
    assert abs(math.cos(float(a2))) < 0.3


def test_iterated_greedy_covers_angles_roughly_uniformly():
    obj = jnp.array([[0.0, 0.0]])
    hist = jnp.zeros((1, 16))
    angles = [0.3]
    hist = P.view_histogram_update(hist, obj, jnp.array([math.cos(0.3), math.sin(0.3)]), jnp.array([True]))
    for _ in range(5):
        a, _ = P.best_view_angle(hist[0])
        a = float(a)
        angles.append(a)
        hist = P.view_histogram_update(hist, obj, jnp.array([math.cos(a), math.sin(a)]), jnp.array([True]))
    s = np.sort(np.mod(angles, 2 * np.pi))
    gaps = np.diff(np.concatenate([s, s[:1] + 2 * np.pi]))
    assert gaps.max() <= 2 * np.pi / 6 * 1.6  # no direction left unseen much longer than uniform
    assert len(set(np.round(s, 4))) == 6


def _ref_spread(a):
    if len(a) < 2:
        return 0.0
    s = np.sort(np.mod(a, 2 * np.pi))
    gaps = np.diff(np.concatenate([s, s[:1] + 2 * np.pi]))
    return 2 * np.pi - gaps.max()


@settings(max_examples=examples(30), deadline=None)
@given(st.lists(st.floats(-10, 10), min_size=0, max_size=6))
def test_angle_spread_matches_reference(vals):
    a = np.zeros(6, np.float32)
    v = np.zeros(6, bool)
    a[:len(vals)] = vals
    v[:len(vals)] = True
    got = float(P.angle_spread(jnp.asarray(a), jnp.asarray(v)))
    ref = _ref_spread(np.asarray(vals, np.float32).astype(np.float64))
    assert abs(got - ref) < 1e-4 or abs(abs(got - ref) - 2 * np.pi) < 1e-4


def test_choose_viewpoint_skips_blocked_side():
    res = 0.1
    free = np.ones((40, 40), bool)
    free[:, :5] = False
    obj = jnp.array([1.05, 2.05])
    hist = jnp.zeros(8).at[0].set(0.5).at[1].set(0.6)  # seen from the east / north-east
    # west candidates (bins 3..4 at 1.0 m -> x ~ 0.1 m) lie on blocked cells
    dist = F.robot_field(free, jnp.array([3.05, 2.05, 0.0]), res)
    xy, cell, b, ok = P.choose_viewpoint(hist, obj, 1.0, free, dist, res)
    assert bool(ok)
    assert int(b) not in (3, 4) and float(hist[int(b)]) == 0.0
    assert free[int(cell[0]), int(cell[1])]
    # the tie among the free unseen bins is broken by the shorter path from the robot (east side)
    pts = np.asarray(P.viewpoint_candidates(obj, 8, 1.0))
    d = np.asarray(dist)
    cand = [k for k in range(8) if float(hist[k]) == 0.0 and free[int(pts[k, 1] / res), int(pts[k, 0] / res)]]
    best = min(cand, key=lambda k: d[int(pts[k, 1] / res), int(pts[k, 0] / res)])
    assert int(b) == best
    np.testing.assert_allclose(np.asarray(xy), pts[best], atol=1e-6)


def test_vmap_over_objects_and_robots():
    hist = jnp.zeros((4, 5, 8))
    obj = jnp.zeros((4, 5, 2))
    poses = jnp.stack([jnp.array([math.cos(t), math.sin(t), 0.0]) for t in (0.0, 1.0, 2.0, 3.0)])
    seen = jnp.ones((4, 5), bool)
    out = jax.jit(jax.vmap(P.view_histogram_update))(hist, obj, poses, seen)
    a, b = jax.vmap(P.best_view_angle)(out)
    assert out.shape == (4, 5, 8) and a.shape == (4, 5)
    # the favoured bin is opposite each robot's direction
    for r, t in enumerate((0.0, 1.0, 2.0, 3.0)):
        assert abs(math.cos(float(a[r, 0]) - t) + 1.0) < 0.1
