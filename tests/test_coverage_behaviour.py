"""Coverage planning (Curious George IV-C): weighted visible area per gaze, iterated greedy choice."""
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from _hyp import examples

from jaxrobot.agents.baselines import coverage as C
from jaxrobot.agents.baselines import frontier as F

RES = 0.1
HFOV = math.radians(60.0)


def _seg_hits_square(p0, p1, i, j, res):
    """float64 Liang-Barsky: does the open segment p0 -> p1 cross the interior of cell (i, j)?"""
    x0, y0 = p0
    dx, dy = p1[0] - x0, p1[1] - y0
    t0, t1 = 0.0, 1.0
    for p, q in ((-dx, x0 - j * res), (dx, (j + 1) * res - x0), (-dy, y0 - i * res), (dy, (i + 1) * res - y0)):
        if abs(p) < 1e-15:
            if q <= 0:
                return False
            continue
        r = q / p
        if p < 0:
            t0 = max(t0, r)
        else:
            t1 = min(t1, r)
    return t1 - t0 > 1e-9


def _ref_visible(blocked, pose, res, max_range):
    h, w = blocked.shape
    out = {}
    bl = list(zip(*np.nonzero(blocked)))
    for i in range(h):
        for j in range(w):
            c = ((j + 0.5) * res, (i + 0.5) * res)
            if math.hypot(c[0] - pose[0], c[1] - pose[1]) > max_range:
                continue
            out[(i, j)] = not any(_seg_hits_square(pose[:2], c, a, b, res) for a, b in bl if (a, b) != (i, j))
    return out


def _room(h=24, w=24):
    p = np.zeros((h, w), np.float32)
    p[0, :] = p[-1, :] = p[:, 0] = p[:, -1] = 1.0
    return p


def test_visible_window_wall_shadow_matches_exact_reference():
    p = _room()
    p[6:18, 15] = 1.0  # a wall east of the robot
    pose = np.array([1.05, 1.25, 0.0])
    ii, jj, vis, bearing = C.visible_window(jnp.asarray(p > 0.5), jnp.asarray(pose, jnp.float32), RES, 1.6, 64)
    ref = _ref_visible(p > 0.5, pose, RES, 1.6)
    got = {(int(a), int(b)): bool(v) for a, b, v in zip(np.asarray(ii), np.asarray(jj), np.asarray(vis))}
    agree = [got[k] == v for k, v in ref.items() if k in got]
    assert len(agree) == len(ref)
    assert np.mean(agree) >= 0.99
    # known answers: the wall face is seen, the cells right behind it are not
    assert got[(12, 15)] and not got[(12, 17)] and got[(12, 13)]
    # outside the range: never visible
    assert not any(v for (a, b), v in got.items() if (a, b) not in ref)
    # bearing is the direction to the cell centre
    k = int(np.nonzero((np.asarray(ii) == 12) & (np.asarray(jj) == 17))[0][0])
    assert abs(float(bearing[k]) - math.atan2(1.25 - 1.25, 1.75 - 1.05)) < 1e-5


def _ref_gains(counts, p, pose, headings, res, hfov, max_range):
    vis = _ref_visible(p > 0.5, pose, res, max_range)
    g = np.zeros(len(headings))
    for (i, j), v in vis.items():
        if not v:
            continue
        b = math.atan2((i + 0.5) * res - pose[1], (j + 0.5) * res - pose[0])
        for a, hd in enumerate(headings):
            e = (b - hd + math.pi) % (2 * math.pi) - math.pi
            if abs(e) <= hfov / 2:
                g[a] += res * res / (1.0 + counts[i, j])
    return g


def test_coverage_gains_prefers_unseen_side_matches_reference():
    p = _room()
    p[4:9, 5:8] = 1.0  # a piece of furniture
    counts = np.zeros_like(p)
    counts[:, 12:] = 9  # the east half has been seen nine times
    pose = np.array([1.23, 1.17, 0.3])
    hd = np.asarray(C.candidate_headings(12))
    g = np.asarray(C.coverage_gains(counts, p, jnp.asarray(pose, jnp.float32), hd, RES, HFOV, 1.5, 64))
    ref = _ref_gains(counts, p, pose, hd, RES, HFOV, 1.5)
    np.testing.assert_allclose(g, ref, rtol=0.05, atol=2e-3)
    best = hd[int(np.argmax(g))]
    assert abs(math.cos(best)) > 0.5 and math.cos(best) < 0  # looks west, to the unseen half
    assert int(np.argmax(g)) == int(np.argmax(ref))


def test_greedy_gazes_iterates_with_updated_counts():
    p = _room(30, 30)
    pose = jnp.array([1.55, 1.55, 0.0])
    counts = np.zeros_like(p)
    counts[:, :15] = 3  # west half seen three times already
    hd = C.candidate_headings(12)
    order, gains = C.greedy_gazes(counts, p, pose, hd, 3, RES, HFOV, 1.2, 48)
    order = np.asarray(order)
    g0 = np.asarray(C.coverage_gains(counts, p, pose, hd, RES, HFOV, 1.2, 48))
    assert order[0] == int(np.argmax(g0)) and abs(float(gains[0]) - g0.max()) < 1e-5
    # the first pick looks east (unseen half)
    assert math.cos(float(hd[order[0]])) > 0.4
    # second pick: recompute by hand with the first wedge counted once more
    ii, jj, vis, bearing = (np.asarray(a) for a in C.visible_window(jnp.asarray(p > 0.5), pose, RES, 1.2, 48))
    e = (bearing - float(hd[order[0]]) + math.pi) % (2 * math.pi) - math.pi
    c2 = counts.copy()
    for a, b, v, ee in zip(ii, jj, vis, e):
        if v and abs(ee) <= HFOV / 2:
            c2[a, b] += 1
    g1 = np.asarray(C.coverage_gains(c2, p, pose, hd, RES, HFOV, 1.2, 48))
    assert order[1] == int(np.argmax(g1)) and abs(float(gains[1]) - g1.max()) < 1e-5
    assert order[1] != order[0]
    assert float(gains[1]) <= float(gains[0]) + 1e-6


@settings(max_examples=examples(8), deadline=None)
@given(x=st.floats(0.5, 2.0), y=st.floats(0.5, 2.0), th=st.floats(-3.0, 3.0), seen=st.integers(0, 5))
def test_gains_scale_with_uniform_counts(x, y, th, seen):
    """Invariant: with uniform counts c, the gains are the unseen gains divided by (1 + c)."""
    p = _room(26, 26)
    p[10:13, 10:13] = 1.0
    pose = jnp.array([x, y, th], jnp.float32)
    hd = C.candidate_headings(8)
    g0 = np.asarray(C.coverage_gains(np.zeros_like(p), p, pose, hd, RES, HFOV, 1.0, 16))
    gc = np.asarray(C.coverage_gains(np.full_like(p, seen), p, pose, hd, RES, HFOV, 1.0, 16))
    np.testing.assert_allclose(gc, g0 / (1 + seen), rtol=1e-5, atol=1e-7)
    assert np.all(g0 >= 0) and np.all(g0 <= math.pi * 1.0 ** 2 * HFOV / (2 * math.pi) + 4 * RES)


@pytest.mark.slow
def test_policy_pans_to_unseen_side_compiles_once_vmaps():
    p = _room(24, 24)
    counts = np.zeros((24, 24), np.int32)
    counts[:, :12] = 20  # west seen a lot
    counts[:, 12:] = 1  # east seen once (so no never-seen cell is left to drive to)
    cfg = C.CoverageConfig(nav=F.FrontierConfig(factor=1, radius=0.0), headings=8, max_range=1.2, samples=16,
                           max_pan=math.pi)
    traces = []

    @jax.jit
    def run(per, mem):
        traces.append(1)
        return jax.vmap(lambda q, m: C.policy(q, m, None, cfg))(per, mem)

    def per(pose):
        return F.Percept(pose=pose, prob=jnp.asarray(p), counts=jnp.asarray(counts), pan=jnp.float32(0.0),
                         t=jnp.float32(0.0), depth=jnp.zeros((1, 1)), rgb=jnp.zeros((1, 1, 3), jnp.uint8), res=RES)

    poses = jnp.array([[1.25, 1.25, math.pi], [1.25, 1.25, math.pi / 2]])
    ps = jax.vmap(per)(poses)
    mem = jax.vmap(lambda q: C.init(q, None, cfg))(ps)
    act, mem2 = run(ps, mem)
    act2, mem3 = run(ps, mem2)
    assert len(traces) == 1
    # the chosen gaze points east (cos > 0) for both; facing west the pan is near +-pi
    assert np.all(np.cos(np.asarray(mem2.gaze)) > 0.7)
    # pan rate saturates towards the target: facing north, east is to the right (negative pan)
    assert float(act[1, 2]) < 0
    # the room is fully known (no frontier, every free cell seen) -> the robot spins in place
    np.testing.assert_allclose(np.asarray(act2[:, 0]), 0.0)
    # memory keeps the gaze (gain unchanged -> kept)
    np.testing.assert_allclose(np.asarray(mem3.gaze), np.asarray(mem2.gaze))
