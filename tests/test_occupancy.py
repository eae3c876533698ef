"""Occupancy grids against an independent float64 grid traversal (sorted line crossings), the
floor plans of generator worlds, the soft -> hard limit, finite differences and properties."""
from __future__ import annotations

import numpy as np
import jax
import jax.numpy as jnp
import pytest
from hypothesis import assume, given, settings, strategies as st
from _hyp import examples

import jaxrobot as jr
from jaxrobot.mapping import occupancy as occ
from jaxrobot.sensors.lidar import lidar, uniform_angles

RMAX = 6.0
ANG = uniform_angles(120)
_JITTED = {}


def upd(grid, pose, ranges, angles, max_range, mode="soft", softness=None, method="auto"):
    """occ.update jitted with the angles closed over (so that 'auto' picks the dense form)."""
    a = np.asarray(angles, np.float32)
    key = (a.tobytes(), grid.shape, grid.resolution, float(max_range), mode, softness, method)
    if key not in _JITTED:
        ang = jnp.asarray(a)
        _JITTED[key] = jax.jit(lambda g, p, r: occ.update(g, p, r, ang, float(max_range), mode=mode,
                                                          softness=softness, method=method))
    return _JITTED[key](grid, pose, ranges)


def ref_cells(o, th, length, res):
    """Float64 reference: {(i, j): length} of the cells the segment o + t (cos th, sin th), t in
    [0, length], crosses (sorted crossings of the grid lines, cell of each interval's midpoint)."""
    d = np.array([np.cos(th), np.sin(th)])
    ts = [0.0, length]
    for ax in range(2):
        if abs(d[ax]) > 1e-12:
            lo, hi = sorted([o[ax], o[ax] + length * d[ax]])
            ks = np.arange(np.ceil(lo / res), np.floor(hi / res) + 1)
            t = (ks * res - o[ax]) / d[ax]
            ts += list(t[(t > 0) & (t < length)])
    ts = np.sort(ts)
    out = {}
    for a, b in zip(ts[:-1], ts[1:]):
        if b - a > 1e-9:
            m = o + 0.5 * (a + b) * d
            c = (int(np.floor(m[1] / res)), int(np.floor(m[0] / res)))
            out[c] = out.get(c, 0.0) + b - a
    return out


def ref_scan(pose, ranges, angles, res, shape, rmax=RMAX):
    """(crossed cells with length > 1 um, hit cells 1 mm past each hit) in float64."""
    th = np.float64(np.float32(pose[2])) + np.asarray(angles, np.float64)
    o = np.asarray(pose[:2], np.float64)
    crossed, hits = set(), set()
    for r, t in zip(np.asarray(ranges, np.float64), th):
        for c, ln in ref_cells(o, t, min(r, rmax), res).items():
            if ln > 1e-6:
                crossed.add(c)
        if r < rmax:
            p = o + (r + 1e-3) * np.array([np.cos(t), np.sin(t)])
            hits.add((int(np.floor(p[1] / res)), int(np.floor(p[0] / res))))
    h, w = shape
    keep = lambda s: {c for c in s if 0 <= c[0] < h and 0 <= c[1] < w}
    return keep(crossed), keep(hits)


@pytest.fixture(scope="module")
def office():
    world, starts = jr.worlds.make_generator("office").make(3)
    return world, np.asarray(starts[:4], np.float64)


def _build(world, poses, mode, softness=None):
    g = occ.init(world.shape, world.resolution)
    for p in poses:
        g = upd(g, jnp.asarray(p, jnp.float32), lidar(world, p, ANG, RMAX), ANG, max_range=RMAX, mode=mode,
                softness=softness)
    return g


def near_hits(hits, shape):
    """(H, W) bool: the hit cells and their 8 neighbours (where soft occupied evidence may reach)."""
    out = np.zeros(shape, bool)
    for i, j in hits:
        out[max(i - 1, 0):i + 2, max(j - 1, 0):j + 2] = True
    return out


@pytest.mark.slow
@pytest.mark.parametrize("mode", ["soft", "hard"])
def test_contract_single_scan_office(office, mode):
    """One scan: every crossed cell without a hit < 0.5 (soft: those within one cell of a hit
    > 99.5 %); hard: every hit cell > 0.5 and the rest
    exactly 0.5; soft: >= 90 % of the hit cells > 0.5 (the occupied segment starts 0.1 cell past
    the point 1 mm beyond the hit, so a hit whose line leaves its cell within that puts all of its
    occupied evidence in the next cell; measured 91.7 %, 95.4 %), and the rest farther than one
    cell from a hit cell exactly 0.5."""
    world, starts = office
    for p in starts[:2]:
        g = _build(world, [p], mode)
        prob = np.asarray(occ.occupancy_probability(g))
        crossed, hits = ref_scan(p, np.asarray(lidar(world, p, ANG, RMAX)), ANG, world.resolution, world.shape)
        if mode == "soft":
            assert hits and np.mean([prob[c] > 0.5 for c in hits]) >= 0.90
        else:
            assert hits and all(prob[c] > 0.5 for c in hits)
        free = crossed - hits
        assert len(free) > 500
        if mode == "soft":  # free evidence fades out within 0.1 cell before a hit: near hits, a
            near = near_hits(hits, world.shape)  # cell crossed only there stays 0.5 (measured 2, 4)
            assert all(prob[c] < 0.5 for c in free if not near[c])
            assert np.mean([prob[c] < 0.5 for c in free]) > 0.995
        else:
            assert all(prob[c] < 0.5 for c in free)
        unseen = np.ones(world.shape, bool)
        for c in crossed | hits:
            unseen[c] = False
        if mode == "soft":
            unseen &= ~near_hits(hits, world.shape)
        assert np.all(prob[unseen] == 0.5)


@pytest.mark.slow
def test_multi_scan_matches_floor_plan(office):
    """Maps from 4 poses: observed cells agree with the floor plan (walls and objects rasterised);
    wall hits read occupied (hard: > 99.5 %; soft: > 95 %, measured 96.5 %: see the single-scan
    test), crossed free cells free, unobserved cells 0.5."""
    world, starts = office
    res = world.resolution
    for mode in ("soft", "hard"):
        prob = np.asarray(occ.occupancy_probability(_build(world, starts, mode)))
        crossed, hits = set(), set()
        for p in starts:
            c, hh = ref_scan(p, np.asarray(lidar(world, p, ANG, RMAX)), ANG, res, world.shape)
            crossed |= c
            hits |= hh
        solid = np.asarray(world.occupancy).copy()
        yy, xx = np.meshgrid((np.arange(world.shape[0]) + 0.5) * res, (np.arange(world.shape[1]) + 0.5) * res,
                             indexing="ij")
        for (cx, cy), r, v in zip(np.asarray(world.obj_xy), np.asarray(world.obj_radius), np.asarray(world.obj_valid)):
            if v:  # cells touched by an object's disc
                solid |= (np.abs(xx - cx) <= r + res / 2) & (np.abs(yy - cy) <= r + res / 2)
        known = prob != 0.5
        assert known.sum() > 5000
        if mode == "soft":  # the weak tails of occupied evidence one cell from a hit are not counted
            known = np.abs(prob - 0.5) > 0.05
        assert np.mean((prob[known] > 0.5) == solid[known]) > 0.995
        wall_hits = [c for c in hits if np.asarray(world.occupancy)[c]]
        assert np.mean([prob[c] > 0.5 for c in wall_hits]) > (0.95 if mode == "soft" else 0.995)
        free = [c for c in crossed - hits]
        if mode == "soft":
            # soft occupied evidence reaches one cell past a hit: a cell of an object that one scan
            # crosses and another reaches past its hit may read occupied; it is solid in the plan
            near = near_hits(hits, world.shape)
            assert all(prob[c] < 0.5 for c in free if not near[c])
            assert np.mean([prob[c] < 0.5 for c in free]) > 0.998
        else:
            assert all(prob[c] < 0.5 for c in free)
        seen = np.zeros(world.shape, bool)
        for c in crossed | hits:
            seen[c] = True
        if mode == "soft":
            seen |= near_hits(hits, world.shape)
        assert np.all(prob[~seen] == 0.5)


@pytest.mark.slow
def test_soft_tends_to_hard(office):
    world, starts = office
    hard = np.asarray(_build(world, starts[:2], "hard").log_odds)
    diffs, fracs = [], []
    for s in (0.025, 0.005, 1e-4, 1e-6):
        soft = np.asarray(_build(world, starts[:2], "soft", softness=s).log_odds)
        diffs.append(np.abs(soft - hard).mean())
        fracs.append(np.mean(np.abs(soft - hard) > 0.05))
    assert all(a >= b for a, b in zip(diffs, diffs[1:])) and diffs[0] > 5 * diffs[-1]
    assert fracs[-1] < 2e-4 and diffs[-1] < 1e-4
    # and the sign pattern (occupied / free / unknown) is the same almost everywhere
    assert np.mean(np.sign(soft) == np.sign(hard)) > 0.9999


@pytest.mark.slow
def test_gradient_nonzero_on_world_scan(office):
    world, starts = office
    p0 = jnp.asarray(starts[0], jnp.float32)
    r = lidar(world, p0, ANG, RMAX)
    g0 = occ.init(world.shape, world.resolution)
    grad = jax.jit(jax.grad(lambda p: jnp.sum(occ.occupancy_probability(occ.update(g0, p, r, ANG, RMAX)))))(p0)
    assert np.all(np.isfinite(np.asarray(grad))) and np.abs(np.asarray(grad)).max() > 1.0


@pytest.mark.slow
def test_gradient_matches_finite_differences():
    """Where the map is smooth in the pose, the central difference over [p - h, p + h] equals the
    integral of the analytic gradient (Simpson's rule on 5 points) to 3 %."""
    ang = jnp.asarray(np.deg2rad([20.0, 65.0, 110.0, 200.0, 290.0]), jnp.float32)
    rng = jnp.asarray([0.63, 0.81, 0.47, 0.72, 0.55], jnp.float32)
    g0 = occ.init((24, 24), 0.1)
    wts = jnp.asarray(np.random.default_rng(1).uniform(0.2, 1.0, (24, 24)), jnp.float32)

    def f(p):
        return jnp.sum(wts * occ.occupancy_probability(occ.update(g0, p, rng, ang, 2.0)))

    fj, gj = jax.jit(f), jax.jit(jax.grad(f))
    poses = np.random.default_rng(2).uniform([0.9, 0.9, -np.pi], [1.5, 1.5, np.pi], (12, 3))
    checked = total = 0
    for p in poses:
        p = jnp.asarray(p, jnp.float32)
        g = np.asarray(gj(p))
        assert np.all(np.isfinite(g)) and np.abs(g).max() > 0.05
        for k, h in ((0, 5e-4), (1, 5e-4), (2, 5e-4)):
            e = jnp.zeros(3).at[k].set(h)
            # Simpson's rule on the analytic gradient over [p - h, p + h] vs the secant slope
            gm, g2, gp = (np.asarray(gj(p + t * e))[k] for t in (-1.0, 0.0, 1.0))
            q1, q3 = np.asarray(gj(p - 0.5 * e))[k], np.asarray(gj(p + 0.5 * e))[k]
            simpson = (gm + 4 * q1 + 2 * g2 + 4 * q3 + gp) / 12
            fd = (float(fj(p + e)) - float(fj(p - e))) / (2 * h)
            total += 1
            checked += abs(fd - simpson) <= 0.03 * abs(simpson) + 0.05
    # intervals holding a jump (a hit cell or the start cell switching) disagree; the rest agree
    assert checked >= 0.7 * total, (checked, total)


@pytest.mark.slow
def test_vmap_matches_loop_and_prob_range(office):
    world, starts = office
    poses = jnp.asarray(starts[:3], jnp.float32)
    rs = jax.vmap(lambda p: lidar(world, p, ANG, RMAX))(poses)
    g0 = occ.init(world.shape, world.resolution)
    gb = jax.tree_util.tree_map(lambda a: jnp.broadcast_to(a, (3,) + a.shape), g0)
    out = jax.jit(jax.vmap(lambda g, p, r: occ.update(g, p, r, ANG, RMAX)))(gb, poses, rs)
    for b in range(3):
        one = upd(g0, poses[b], rs[b], ANG, max_range=RMAX)
        np.testing.assert_allclose(np.asarray(out.log_odds[b]), np.asarray(one.log_odds), atol=1e-6)
    p = np.asarray(occ.occupancy_probability(out))
    assert p.min() >= 0 and p.max() <= 1


@pytest.mark.slow
def test_clamp_and_max_range_beam():
    g = occ.init((20, 20), 0.1, l_min=-1.0, l_max=1.0)
    ang = jnp.array([0.0], jnp.float32)
    pose = jnp.array([0.05, 1.05, 0.0], jnp.float32)
    for _ in range(5):
        g = occ.update(g, pose, jnp.array([0.55]), ang, 1.5, mode="hard")
    lo = np.asarray(g.log_odds)
    np.testing.assert_allclose(lo[10, :6], -1.0)  # crossed cells x in [0.05, 0.6): columns 0 ... 5, clamped
    np.testing.assert_allclose(lo[10, 6], 1.0)  # hit at x = 0.6; 0.601 lies in column 6, clamped
    assert np.all(lo[10, 7:] == 0) and np.all(lo[:10] == 0) and np.all(lo[11:] == 0)


def test_errors():
    g = occ.init((8, 8), 0.1)
    with pytest.raises(ValueError, match="shape"):
        occ.init((8,), 0.1)
    with pytest.raises(ValueError, match="resolution"):
        occ.init((8, 8), 0.0)
    with pytest.raises(ValueError, match="mode"):
        occ.update(g, jnp.zeros(3), jnp.ones(4), jnp.zeros(4), 2.0, mode="fuzzy")
    with pytest.raises(ValueError, match="ranges and angles"):
        occ.update(g, jnp.zeros(3), jnp.ones(4), jnp.zeros(5), 2.0)
    with pytest.raises(ValueError, match="max_range"):
        occ.update(g, jnp.zeros(3), jnp.ones(4), jnp.zeros(4), -1.0)


@pytest.mark.slow
def test_plain_jit_with_traced_max_range(office):
    """jax.jit(update) traces max_range: same map as the static form."""
    world, starts = office
    p = jnp.asarray(starts[1], jnp.float32)
    r = lidar(world, p, ANG, RMAX)
    g0 = occ.init(world.shape, world.resolution)
    a = jax.jit(occ.update)(g0, p, r, ANG, RMAX)  # traced angles too: the exact traversal
    b = upd(g0, p, r, ANG, max_range=RMAX)
    np.testing.assert_allclose(np.asarray(a.log_odds), np.asarray(b.log_odds), atol=1e-4)
    c = jax.jit(lambda g, p, r, m: occ.update(g, p, r, ANG, m, method="dense"))(g0, p, r, RMAX)  # traced max_range
    d = upd(g0, p, r, ANG, max_range=RMAX, method="dense")
    np.testing.assert_allclose(np.asarray(c.log_odds), np.asarray(d.log_odds), atol=1e-6)
    from jaxrobot.mapping import slam
    ph = jax.jit(slam.match_scan)(b, r, ANG, p + jnp.array([0.03, -0.02, 0.02]), RMAX)
    assert np.hypot(*(np.asarray(ph[:2]) - np.asarray(p[:2]))) < 0.01


@settings(max_examples=examples(20), deadline=None)
@given(st.floats(0.05, 1.95), st.floats(0.05, 1.95), st.floats(-np.pi, np.pi), st.floats(0.0, 3.0))
def test_single_beam_property(x, y, th, r):
    """A single beam in an empty 2 m x 2 m grid: exactly the reference's crossed cells are free, the
    1 mm-past cell occupied (when r < max range), everything else unknown (soft: the same for the
    cells farther than one cell from the hit cell)."""
    # an origin on a cell boundary (x or y a multiple of 0.1 m) has two valid start cells: float32
    # rounding of x / res picks one, the float64 reference the other; such measure-zero cases are skipped
    assume(min(abs(v / 0.1 - round(v / 0.1)) for v in (x, y)) > 1e-3)
    pose = np.array([x, y, th], np.float32)
    rng = np.array([r], np.float32)
    for mode, method in (("hard", "dense"), ("soft", "dense"), ("hard", "exact"), ("soft", "exact")):
        g = upd(occ.init((20, 20), 0.1), jnp.asarray(pose), jnp.asarray(rng), jnp.zeros(1, jnp.float32),
                max_range=2.5, mode=mode, method=method)
        prob = np.asarray(occ.occupancy_probability(g))
        crossed, hits = ref_scan(pose.astype(np.float64), rng, np.zeros(1), 0.1, (20, 20), rmax=2.5)
        # soft: within one cell of the hit cell the evidence is a smooth blend (a hit near its cell's
        # far side, a crossed cell whose entry is within 0.1 softness of the hit); elsewhere as hard
        near = near_hits(hits, (20, 20)) if mode == "soft" else np.zeros((20, 20), bool)
        for c in hits:
            assert near[c] or prob[c] > 0.5
        for c in crossed - hits:
            assert near[c] or prob[c] < 0.5
        near = set()
        th64 = np.float64(np.float32(th))
        near |= set(ref_cells(pose[:2].astype(np.float64), th64, min(float(r), 2.5) + 2e-3, 0.1))
        mask = np.ones((20, 20), bool)
        for c in near | hits:
            if 0 <= c[0] < 20 and 0 <= c[1] < 20:
                mask[c] = False
        if mode == "soft":
            mask &= ~near_hits(hits, (20, 20))
        assert np.all(prob[mask] == 0.5)


@pytest.mark.slow
@pytest.mark.parametrize("mode", ["soft", "hard"])
def test_sort_and_scatter_updates_agree(office, mode):
    """The CPU ('sort') and GPU ('scatter') combinations of a scan's evidence give the same map and
    the same pose gradient."""
    world, starts = office
    maps = {}
    for m in ("sort", "scatter"):
        f = jax.jit(lambda g, p, r, m=m: occ.update(g, p, r, ANG, RMAX, mode=mode, method="exact", dedup=m))
        g = occ.init(world.shape, world.resolution)
        for p in starts:
            for d in (0.0, 0.07, 0.15):
                q = jnp.asarray(p + np.array([d, -d, 3 * d]), jnp.float32)
                g = f(g, q, lidar(world, q, ANG, RMAX))
        maps[m] = g
    np.testing.assert_allclose(np.asarray(maps["sort"].log_odds), np.asarray(maps["scatter"].log_odds), atol=1e-6)
    assert np.sum(np.asarray(maps["sort"].log_odds) > 0) > 20 and np.sum(np.asarray(maps["sort"].log_odds) < 0) > 200
    if mode == "soft":
        p0 = jnp.asarray(starts[0], jnp.float32)
        r = lidar(world, p0, ANG, RMAX)
        g0 = occ.init(world.shape, world.resolution)
        grads = [np.asarray(jax.jit(jax.grad(lambda p, m=m: jnp.sum(occ.occupancy_probability(
            occ.update(g0, p, r, ANG, RMAX, method="exact", dedup=m)))))(p0)) for m in ("sort", "scatter")]
        # the scatter form takes the per-cell product as exp(sum(log(1 - x))): float32 rounding differs
        np.testing.assert_allclose(grads[0], grads[1], rtol=1e-2, atol=1e-3)
        assert np.abs(grads[0]).max() > 1.0
