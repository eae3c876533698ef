"""Wavefront planning: distances against scipy's Dijkstra / BFS on the same graph, inflation against a
numpy brute force, Bellman-equation property, path length, jit/vmap, and the path follower driving
the robot through the office world without collisions."""
from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import HealthCheck, given, settings, strategies as st
from _hyp import examples
from scipy.sparse.csgraph import dijkstra

import jaxrobot as jr
from jaxrobot.planning.wavefront import (cell_mask, follow, inflate, obstacle_grid, path_length,
                                         point_mask, wavefront)
from jaxrobot.robot import RobotParams, init_robot, step_robot

RES = 0.1
H, W = 24, 32
PROP = settings(max_examples=examples(15), deadline=None, suppress_health_check=[HealthCheck.too_slow])

wave8 = jax.jit(lambda f, g: wavefront(f, g, RES))
wave4 = jax.jit(lambda f, g: wavefront(f, g, RES, connectivity=4))
follow_j = jax.jit(lambda d, pose: follow(d, pose, RES))
length_j = jax.jit(lambda d, xy: path_length(d, xy, RES))


def random_grid(seed, p=0.3):
    rng = np.random.default_rng(seed)
    occ = rng.random((H, W)) < p
    free = ~occ
    goal = np.zeros((H, W), bool)
    fi, fj = np.nonzero(free)
    k = rng.integers(len(fi), size=int(rng.integers(1, 4)))
    goal[fi[k], fj[k]] = True
    return free, goal


def ref_dist(free, goal, res, connectivity=8, corner_cutting=False):
    """Independent float64 reference: scipy Dijkstra on the explicit directed cell graph whose edge
    u -> v exists when v is free (not a goal) and u is free or a goal (diagonals need both side cells
    free unless corner cutting)."""
    h, w = free.shape
    idx = np.arange(h * w).reshape(h, w)
    rows, cols, vals = [], [], []
    moves = [(-1, 0, 1.0), (1, 0, 1.0), (0, -1, 1.0), (0, 1, 1.0)]
    if connectivity == 8:
        moves += [(-1, -1, math.sqrt(2)), (-1, 1, math.sqrt(2)), (1, -1, math.sqrt(2)), (1, 1, math.sqrt(2))]
    for i in range(h):
        for j in range(w):
            if not free[i, j] or goal[i, j]:
                continue
            for di, dj, c in moves:
                a, b = i + di, j + dj
                if not (0 <= a < h and 0 <= b < w) or not (free[a, b] or goal[a, b]):
                    continue
                if di and dj and not corner_cutting and not (free[i + di, j] and free[i, j + dj]):
                    continue
                rows.append(idx[a, b])
                cols.append(idx[i, j])
                vals.append(c * res)
    g = sp.csr_matrix((vals, (rows, cols)), shape=(h * w, h * w))
    src = idx[goal]
    d = dijkstra(g, directed=True, indices=src, min_only=True)
    return d.reshape(h, w)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_wavefront_8_matches_scipy_dijkstra(seed):
    free, goal = random_grid(seed, p=0.25 + 0.05 * seed)
    d = np.asarray(wave8(free, goal))
    r = ref_dist(free, goal, RES)
    assert np.array_equal(np.isinf(d), np.isinf(r))
    fin = np.isfinite(r)
    assert fin.sum() > 50
    np.testing.assert_allclose(d[fin], r[fin], rtol=2e-6, atol=1e-6)


@pytest.mark.parametrize("seed", [3, 4])
def test_wavefront_4_matches_scipy_bfs(seed):
    free, goal = random_grid(seed, p=0.3)
    d = np.asarray(wave4(free, goal))
    # breadth-first distance: scipy unweighted shortest paths on the 4-connected graph, times res
    r = ref_dist(free, goal, 1.0, connectivity=4) * RES
    assert np.array_equal(np.isinf(d), np.isinf(r))
    fin = np.isfinite(r)
    np.testing.assert_allclose(d[fin], r[fin], rtol=2e-6, atol=1e-6)
    # the hop counts are integers
    np.testing.assert_allclose(d[fin] / RES, np.round(r[fin] / RES), atol=1e-3)


def test_corner_cutting_and_blocked_goal():
    free, goal = random_grid(7, p=0.35)
    d = np.asarray(jax.jit(lambda f, g: wavefront(f, g, RES, corner_cutting=True))(free, goal))
    r = ref_dist(free, goal, RES, corner_cutting=True)
    fin = np.isfinite(r)
    assert np.array_equal(np.isinf(d), ~fin)
    np.testing.assert_allclose(d[fin], r[fin], rtol=2e-6, atol=1e-6)
    # a goal inside an obstacle is still a source for its free neighbours
    f = np.ones((H, W), bool)
    f[10, 10] = False
    g = np.zeros((H, W), bool)
    g[10, 10] = True
    d = np.asarray(wave8(f, g))
    assert d[10, 10] == 0 and d[10, 11] == pytest.approx(RES) and d[11, 11] == pytest.approx(RES * math.sqrt(2))
    # max_iters caps the sweeps: with 0 only the goal is reached
    d0 = np.asarray(wavefront(f, g, RES, max_iters=0))
    assert np.isfinite(d0).sum() == 1


def test_open_grid_octile_distance():
    f = np.ones((H, W), bool)
    g = np.asarray(cell_mask((H, W), [5, 7]))
    d = np.asarray(wave8(f, g))
    ii, jj = np.mgrid[:H, :W]
    a, b = np.abs(ii - 5), np.abs(jj - 7)
    octile = (np.maximum(a, b) - np.minimum(a, b) + math.sqrt(2) * np.minimum(a, b)) * RES
    np.testing.assert_allclose(d, octile, rtol=2e-6, atol=1e-6)


@PROP
@given(st.integers(0, 10_000), st.floats(0.1, 0.45))
def test_bellman_equation_property(seed, p):
    """At the fixed point every reachable non-goal free cell equals min over its allowed neighbours
    of (neighbour + move cost), and no distance is shorter than the straight line to a goal centre."""
    free, goal = random_grid(seed, p)
    d = np.asarray(wave8(free, goal)).astype(np.float64)
    pad = np.pad(d, 1, constant_values=np.inf)
    fpad = np.pad(free, 1)
    best = np.full((H, W), np.inf)
    for di in (-1, 0, 1):
        for dj in (-1, 0, 1):
            if di == dj == 0:
                continue
            c = pad[1 + di:1 + di + H, 1 + dj:1 + dj + W] + RES * math.hypot(di, dj)
            if di and dj:
                ok = fpad[1 + di:1 + di + H, 1:1 + W] & fpad[1:1 + H, 1 + dj:1 + dj + W]
                c = np.where(ok, c, np.inf)
            best = np.minimum(best, c)
    m = free & ~goal & np.isfinite(d)
    np.testing.assert_allclose(d[m], best[m], rtol=1e-5)
    assert np.all(np.isinf(d[~free & ~goal]))
    gi, gj = np.nonzero(goal)
    ii, jj = np.mgrid[:H, :W]
    eu = np.min(np.hypot(ii[..., None] - gi, jj[..., None] - gj), -1) * RES
    assert np.all(d[m] >= eu[m] - 1e-5)


def ref_inflate(occ, res, radius, border=True):
    h, w = occ.shape
    out = occ.copy()
    cy, cx = (np.mgrid[:h, :w] + 0.5) * res
    oi, oj = np.nonzero(occ)
    for i in range(h):
        for j in range(w):
            ex = np.maximum(np.maximum(oj * res - cx[i, j], cx[i, j] - (oj + 1) * res), 0)
            ey = np.maximum(np.maximum(oi * res - cy[i, j], cy[i, j] - (oi + 1) * res), 0)
            if len(oi) and np.min(np.hypot(ex, ey)) < radius:
                out[i, j] = True
            if border and min(cx[i, j], w * res - cx[i, j], cy[i, j], h * res - cy[i, j]) < radius:
                out[i, j] = True
    return out


@pytest.mark.parametrize("radius,border", [(0.0, True), (0.17, True), (0.27, False)])
def test_inflate_matches_brute_force(radius, border):
    rng = np.random.default_rng(11)
    occ = rng.random((20, 18)) < 0.06
    got = np.asarray(inflate(occ, RES, radius, border=border))
    np.testing.assert_array_equal(got, ref_inflate(occ, RES, radius, border))


def test_obstacle_grid_rasterises_objects():
    occ = np.zeros((20, 20), bool)
    world = jr.worlds.from_grid(occ, resolution=RES, max_boxes=2)
    world = jr.worlds.add_objects(world, [[1.0, 1.0]], [0.22], [0.5], [[255, 0, 0]])
    world = jr.worlds.pad_world(world, max_objects=3)
    g = np.asarray(obstacle_grid(world))
    cy, cx = np.mgrid[:20, :20] * RES
    ex = np.maximum(np.maximum(cx - 1.0, 1.0 - (cx + RES)), 0)
    ey = np.maximum(np.maximum(cy - 1.0, 1.0 - (cy + RES)), 0)
    np.testing.assert_array_equal(g, np.hypot(ex, ey) < 0.22)


def test_masks_and_path_length():
    m = np.asarray(point_mask((H, W), RES, [[0.25, 1.05], [100.0, 0.0], [-0.01, 0.5]]))
    assert m.sum() == 1 and m[10, 2]
    m = np.asarray(cell_mask((H, W), [[1, 2], [H, 0], [-1, 3]]))
    assert m.sum() == 1 and m[1, 2]
    free, goal = random_grid(5, p=0.2)
    d = np.asarray(wave8(free, goal))
    rng = np.random.default_rng(0)
    for xy in rng.uniform([0, 0], [W * RES, H * RES], size=(20, 2)):
        i, j = int(xy[1] / RES), int(xy[0] / RES)
        best = np.inf
        for a in range(i - 1, i + 2):
            for b in range(j - 1, j + 2):
                if 0 <= a < H and 0 <= b < W:
                    best = min(best, d[a, b] + math.hypot((b + 0.5) * RES - xy[0], (a + 0.5) * RES - xy[1]))
        got = float(length_j(d, jnp.asarray(xy, jnp.float32)))
        assert (np.isinf(best) and np.isinf(got)) or got == pytest.approx(best, rel=1e-5)


def test_vmap_over_goals_and_errors():
    free, _ = random_grid(9, p=0.2)
    fi, fj = np.nonzero(free)
    goals = jnp.stack([cell_mask((H, W), [fi[k], fj[k]]) for k in (0, 40, 80)])
    batched = jax.jit(jax.vmap(lambda g: wavefront(free, g, RES)))(goals)
    for k in range(3):
        np.testing.assert_array_equal(np.asarray(batched[k]), np.asarray(wave8(free, goals[k])))
    with pytest.raises(ValueError, match="connectivity"):
        wavefront(free, goals[0], RES, connectivity=6)
    with pytest.raises(ValueError, match="one shape"):
        wavefront(free, goals[0][:-1], RES)
    with pytest.raises(ValueError, match="res must be > 0"):
        wavefront(free, goals[0], 0.0)
    with pytest.raises(ValueError, match="radius"):
        inflate(~free, RES, -1.0)
    with pytest.raises(ValueError, match="lookahead"):
        follow(batched[0], jnp.zeros(3), RES, lookahead=0.0)


def test_follow_stops_at_goal_and_turns_first():
    f = np.ones((H, W), bool)
    g = np.asarray(point_mask((H, W), RES, [1.55, 1.25]))
    d = wave8(f, g)
    a = np.asarray(follow_j(d, jnp.array([1.55, 1.25, 0.3])))
    np.testing.assert_array_equal(a, 0.0)
    # goal straight behind: turn in place, no forward motion
    a = np.asarray(follow_j(d, jnp.array([0.55, 1.25, math.pi])))
    assert a[0] == 0.0 and abs(a[1]) == 1.0
    # goal straight ahead: full speed, no turn
    a = np.asarray(follow_j(d, jnp.array([0.55, 1.25, 0.0])))
    assert a[0] == pytest.approx(1.0) and abs(a[1]) < 1e-5


def test_follow_drives_robot_through_office():
    """Closed loop with the real robot: from start poses to goals in other rooms of the office, on the
    true grid (objects rasterised) inflated by radius 0.15 m + 0.1 m margin. Each run must reach the
    goal (within 0.15 m of the goal cell centre) within 1.25 x (path length / top speed) + 8 s of
    turning, and never collide."""
    world, starts = jr.worlds.make_generator("office").make(0)
    res = world.resolution
    params = RobotParams()
    free = ~inflate(obstacle_grid(world), res, params.radius + 0.1)
    goals = jnp.asarray([[14.0, 8.5], [3.0, 2.8]], jnp.float32)  # hall (east), lab (south-west)
    pick = jnp.asarray(starts[[0, 2]], jnp.float32)
    steps = 700

    def run(goal_xy, start):
        d = wavefront(free, point_mask(world.shape, res, goal_xy), res)
        length = path_length(d, start[:2], res)

        def body(s, _):
            a = follow(d, s.pose, res)
            s2 = step_robot(world, s, a, params)
            return s2, (s2.pose, s2.collided, jnp.all(a == 0))

        _, (poses, collided, stopped) = jax.lax.scan(body, init_robot(start), None, length=steps)
        return length, poses, collided, stopped

    length, poses, collided, stopped = jax.jit(jax.vmap(run))(goals, pick)
    for k in range(2):
        L = float(length[k])
        assert 3.0 < L < 25.0, L
        assert not bool(np.any(collided[k])), "the follower collided"
        arrived = np.nonzero(np.asarray(stopped[k]))[0]
        assert arrived.size, "never reached the goal"
        t = int(arrived[0]) + 1
        budget = 1.25 * L / (params.max_speed * params.dt) + 80
        print('follow run', k, 'length', L, 'steps', t, 'budget', budget)
        assert t <= budget, (t, budget)
        cell_centre = (np.floor(np.asarray(goals[k]) / res) + 0.5) * res
        assert np.hypot(*(np.asarray(poses[k, t - 1, :2]) - cell_centre)) <= 0.15
        # once stopped it stays stopped
        assert np.all(np.asarray(stopped[k, t - 1:]))
