"""Frontier exploration behaviour (Yamauchi; Curious George IV-B) on hand-built maps with known answers."""
import heapq
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from _hyp import examples

from jaxrobot.agents.baselines import frontier as F
from jaxrobot.mapping.frontiers import frontiers

RES = 0.1


def _dijkstra(free, src, res):
    """float64 8-connected Dijkstra, no corner cutting (independent reference of the robot field)."""
    h, w = free.shape
    d = np.full((h, w), np.inf)
    pq = []
    for i, j in zip(*np.nonzero(src)):
        d[i, j] = 0.0
        pq.append((0.0, i, j))
    heapq.heapify(pq)
    while pq:
        c, i, j = heapq.heappop(pq)
        if c > d[i, j]:
            continue
        for di in (-1, 0, 1):
            for dj in (-1, 0, 1):
                if di == dj == 0:
                    continue
                a, b = i + di, j + dj
                if not (0 <= a < h and 0 <= b < w) or not free[a, b]:
                    continue
                if di and dj and not (free[i + di, j] and free[i, j + dj]):
                    continue
                nc = c + res * (math.sqrt(2) if di and dj else 1.0)
                if nc < d[a, b]:
                    d[a, b] = nc
                    heapq.heappush(pq, (nc, a, b))
    return d


def _two_frontier_map():
    """20 x 30 map: known free left part with a wall; two unknown pockets.

    Pocket A (rows 2-4, cols 26-29) is near in straight line from the robot but behind a wall that
    forces a detour; pocket B (rows 15-17, cols 0-3) is farther in straight line but reachable
    directly. The robot sits at (x, y) = (1.55, 0.95) m, i.e. cell (9, 15)."""
    p = np.zeros((20, 30), np.float32)
    p[0, :] = p[-1, :] = p[:, 0] = p[:, -1] = 1.0
    p[2:5, 26:29] = 0.5  # pocket A
    p[15:18, 1:4] = 0.5  # pocket B
    p[1:12, 20] = 1.0  # wall between the robot and pocket A, open below row 12
    return p


@pytest.mark.slow
def test_choose_frontier_shortest_path_not_straight_line():
    p = _two_frontier_map()
    pose = jnp.array([1.55, 0.95, 0.0])
    free = np.asarray(F.free_space(p, RES, 0.0))
    dist = F.robot_field(free, pose, RES, p > 0.5)
    fr = frontiers(jnp.asarray(p), RES, 8)
    slot, goal, cost = F.choose_frontier(fr, dist, min_size=1)
    # reference: Dijkstra from the robot's 3x3 block, frontier cost = min over its cells
    src = np.zeros_like(free)
    src[8:11, 14:17] = True
    ref = _dijkstra(free | src, src, RES)
    np.testing.assert_allclose(np.asarray(dist)[np.isfinite(ref)], ref[np.isfinite(ref)], rtol=1e-5, atol=1e-5)
    labels = np.asarray(fr.labels)
    ref_cost = [ref[labels == k + 1].min() if (labels == k + 1).any() else np.inf for k in range(8)]
    k = int(slot)
    assert k == int(np.argmin(ref_cost))
    # the chosen frontier is pocket B's (straight-line to A is shorter, path is longer)
    gi, gj = map(int, goal)
    assert 13 <= gi <= 18 and gj <= 5, (gi, gj)
    assert labels[gi, gj] == k + 1
    assert abs(float(cost[k]) - ref[gi, gj]) < 1e-5
    dA = math.hypot(27 - 15, 3 - 9)
    dB = math.hypot(2 - 15, 16 - 9)
    assert dA < dB  # the test's premise


@pytest.mark.slow
def test_choose_frontier_hysteresis_keeps_current():
    p = _two_frontier_map()
    pose = jnp.array([1.55, 0.95, 0.0])
    free = F.free_space(p, RES, 0.0)
    dist = F.robot_field(free, pose, RES, p > 0.5)
    fr = frontiers(jnp.asarray(p), RES, 8)
    slot_b, goal_b, cost = F.choose_frontier(fr, dist, 1)
    labels = np.asarray(fr.labels)
    # a cell of the other (pocket A) frontier as the current goal
    a_cells = np.argwhere((labels > 0) & (labels != int(slot_b) + 1) & (np.arange(30)[None, :] > 20))
    cur = jnp.asarray(a_cells[0], jnp.int32)
    slot_a = labels[tuple(a_cells[0])] - 1
    gap = float(cost[slot_a] - cost[slot_b])
    assert gap > 0
    s1, g1, _ = F.choose_frontier(fr, dist, 1, cur, hysteresis=gap + 0.01)
    assert int(s1) == slot_a and tuple(map(int, g1)) == tuple(a_cells[0])
    s2, g2, _ = F.choose_frontier(fr, dist, 1, cur, hysteresis=gap - 0.01)
    assert int(s2) == int(slot_b)


@pytest.mark.slow
def test_choose_frontier_none_left():
    p = np.zeros((10, 10), np.float32)
    p[0, :] = p[-1, :] = p[:, 0] = p[:, -1] = 1.0
    fr = frontiers(jnp.asarray(p), RES, 4)
    dist = F.robot_field(F.free_space(p, RES, 0.0), jnp.array([0.5, 0.5, 0.0]), RES)
    slot, goal, cost = F.choose_frontier(fr, dist, 1)
    assert int(slot) == -1 and tuple(map(int, goal)) == (-1, -1) and np.all(np.isinf(np.asarray(cost)))


@pytest.mark.slow
def test_min_size_skips_small_frontiers():
    p = np.zeros((12, 20), np.float32)
    p[0, :] = p[-1, :] = p[:, 0] = p[:, -1] = 1.0
    p[5, 3] = 0.5  # a one-cell hole near the robot: 4 frontier cells
    p[2:10, 16:19] = 0.5  # a big unknown pocket far away
    fr = frontiers(jnp.asarray(p), RES, 4)
    dist = F.robot_field(F.free_space(p, RES, 0.0), jnp.array([0.45, 0.95, 0.0]), RES)
    s_small, g_small, _ = F.choose_frontier(fr, dist, 1)
    s_big, g_big, _ = F.choose_frontier(fr, dist, 6)
    assert int(g_small[1]) <= 4
    assert int(g_big[1]) >= 14


@settings(max_examples=examples(10), deadline=None)
@given(f=st.sampled_from([1, 2, 3]), seed=st.integers(0, 1000))
def test_planning_grid_matches_numpy(f, seed):
    rng = np.random.default_rng(seed)
    p = rng.choice([0.0, 0.2, 0.5, 0.9], size=(13, 17)).astype(np.float32)
    g, r = F.planning_grid(p, 0.05, f)
    h, w = 13 // f, 17 // f
    ref = np.zeros((h, w))
    for i in range(h):
        for j in range(w):
            b = p[i * f:(i + 1) * f, j * f:(j + 1) * f]
            ref[i, j] = 1.0 if (b > 0.5).any() else (0.5 if (b == 0.5).mean() > 0.5 else 0.0)
    np.testing.assert_array_equal(np.asarray(g), ref)
    assert r == pytest.approx(0.05 * f)


def test_make_action_pan_and_trigger():
    a = F.make_action(jnp.array([0.5, -0.2]), 1.0, 0.8, True, pan_gain=2.0)
    np.testing.assert_allclose(np.asarray(a), [0.5, -0.2, 0.4, 1.0], atol=1e-6)
    b = F.make_action(jnp.array([0.0, 0.0]), -3.0, 3.0, False)  # wraps the short way round
    assert float(b[2]) > 0 and float(b[3]) == -1.0


def _percept(p, pose, t=0.0):
    h, w = p.shape
    return F.Percept(pose=jnp.asarray(pose, jnp.float32), prob=jnp.asarray(p), counts=jnp.zeros((h, w), jnp.int32),
                     pan=jnp.float32(0.0), t=jnp.float32(t), depth=jnp.zeros((1, 1)), rgb=jnp.zeros((1, 1, 3), jnp.uint8),
                     res=RES)


def test_policy_compiles_once_and_vmaps():
    p = _two_frontier_map()
    traces = []
    cfg = F.FrontierConfig(factor=1, radius=0.0, min_size=1, view_period=2.0)

    @jax.jit
    def run(per, mem):
        traces.append(1)
        return jax.vmap(lambda q, m: F.policy(q, m, None, cfg))(per, mem)

    poses = jnp.array([[1.55, 0.95, 0.0], [1.55, 0.95, math.pi / 2], [1.55, 0.95, math.pi]])
    per = jax.vmap(lambda q: _percept(p, q))(poses)
    mem = jax.vmap(lambda q: F.init(q, None, cfg))(per)
    act, mem2 = run(per, mem)
    act2, mem3 = run(per.replace(t=per.t + 0.5), mem2)
    assert len(traces) == 1
    assert act.shape == (3, 4)
    # all three head for pocket B (rows 15-17, cols 1-3); the goal is kept in memory
    g = np.asarray(mem2.goal)
    assert np.all(g[:, 0] >= 13) and np.all(g[:, 1] <= 5)
    np.testing.assert_array_equal(np.asarray(mem3.goal), g)
    # the view trigger fires on the first call (t = 0), not again 0.5 s later
    assert np.all(np.asarray(act[:, 3]) == 1.0) and np.all(np.asarray(act2[:, 3]) == -1.0)
    # the drive follows the goal field (a wavefront from the chosen goal cell) with `follow`
    from jaxrobot.planning.wavefront import follow
    free = np.asarray(F.free_space(p, RES, 0.0))
    gm = np.zeros_like(free)
    gm[g[0, 0], g[0, 1]] = True
    ref_field = _dijkstra(free | gm, gm, RES)
    np.testing.assert_allclose(np.asarray(mem2.field[0])[np.isfinite(ref_field)], ref_field[np.isfinite(ref_field)],
                               rtol=1e-5, atol=1e-5)
    for k in range(3):
        ref = follow(jnp.asarray(ref_field, jnp.float32), poses[k], RES, lookahead=cfg.lookahead, goal_tol=cfg.goal_tol)
        np.testing.assert_allclose(np.asarray(act[k, :2]), np.asarray(ref), atol=1e-5)
    # facing +x with the path going up-left: turns left (positive angular)
    assert float(act[0, 1]) > 0


@pytest.mark.parametrize("dtype", ["float32", "bfloat16", "int8"])
def test_percept_reads_the_probability_in_every_storage_dtype(dtype):
    """percept's prob is sigmoid of the decoded log-odds (int8 stores fixed point: 4/127 per unit)."""
    import types
    from jaxrobot.mapping import occupancy as occ

    lo = np.array([[-4.0, -0.4, 0.0], [0.85, 2.0, 4.0]], np.float32)
    g = occ.init(lo.shape, RES, dtype=dtype)
    scale = 4.0 / 127.0
    stored = np.round(lo / scale).astype(np.int8) if dtype == "int8" else lo
    g = g.replace(log_odds=jnp.asarray(stored).astype(g.log_odds.dtype))
    z = jnp.zeros(())
    st_ = types.SimpleNamespace(robot=types.SimpleNamespace(pose=jnp.zeros(3)), occupancy=g,
                                coverage=types.SimpleNamespace(counts=jnp.zeros(lo.shape)), pan=z, t=z,
                                depth=z, rgb=z, busy=jnp.zeros((), jnp.int32))
    prob = np.asarray(F.percept(st_).prob)
    want = 1.0 / (1.0 + np.exp(-(stored.astype(np.float64) * (scale if dtype == "int8" else 1.0))))
    np.testing.assert_allclose(prob, want, atol=2e-3 if dtype == "bfloat16" else 1e-6)
    assert prob[0, 2] == 0.5
