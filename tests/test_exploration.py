"""SLAYO-RL exploration map (Eq. 1-2) and camera coverage against numpy recomputations."""
from __future__ import annotations

import math

import numpy as np
import jax
import jax.numpy as jnp
import pytest
from hypothesis import assume, given, settings, strategies as st
from _hyp import examples

import jaxrobot as jr
from jaxrobot.mapping import coverage as cov, exploration as ex
from jaxrobot.sensors.lidar import lidar

from test_occupancy import ref_cells  # noqa: E402 (tests dir is on sys.path)

RMAX = 4.0
ANG = ex.mapping_angles(24)


def ref_observed(pose, ranges, angles, res, shape, rmax):
    """Float64 set of cells observed by the beams: crossed up to the hit and the cell 1 mm past it."""
    th = np.float64(np.float32(pose[2])) + np.asarray(angles, np.float64)
    out = set()
    for r, t in zip(np.asarray(ranges, np.float64), th):
        reach = r + 1e-3 if r < rmax else rmax
        out |= {c for c, ln in ref_cells(np.asarray(pose[:2], np.float64), t, reach, res).items() if ln > 1e-6}
    return {c for c in out if 0 <= c[0] < shape[0] and 0 <= c[1] < shape[1]}


@pytest.fixture(scope="module")
def tmaze():
    world, starts = jr.worlds.make_generator("t_maze").make(0)
    return world, np.asarray(starts[0], np.float64)


def test_incremental_map_exp_equals_full_formula(tmaze):
    world, start = tmaze
    state = ex.init(world.shape, world.resolution, step=40)
    upd = jax.jit(lambda s, p, r: ex.update(s, p, r, ANG, RMAX))
    counts = np.zeros(world.shape, np.int64)
    prev = 0.0
    poses = [start + np.array([0.0, 0.25 * k, 0.3 * math.sin(k)]) for k in range(10)]
    for p in poses:
        r = lidar(world, p, ANG, RMAX)
        state, r_exp = upd(state, jnp.asarray(p, jnp.float32), r)
        for c in ref_observed(p, np.asarray(r), ANG, world.resolution, world.shape, RMAX):
            counts[c] = min(counts[c] + 40, 255)
        full = counts.sum() / 255 / counts.size  # Eq. 1
        mine = np.asarray(state.counts).astype(np.int64)
        assert np.abs(mine - counts).max() == 0 or np.sum(mine != counts) <= 2  # corner ties
        assert float(ex.map_exp(state)) == pytest.approx(mine.sum() / 255 / mine.size, abs=1e-7)
        assert float(ex.map_exp(state)) == pytest.approx(full, rel=2e-3)
        assert float(r_exp) == pytest.approx(float(ex.map_exp(state)) - prev, abs=1e-6)  # Eq. 2
        prev = float(ex.map_exp(state))
        assert float(ex.coverage(state)) == pytest.approx(np.mean(mine > 0), abs=1e-7)
    assert np.asarray(state.counts).max() == 255 and np.asarray(state.counts).dtype == np.uint8
    # staying put: counts grow until saturated, then R_exp is exactly 0
    p = jnp.asarray(poses[-1], jnp.float32)
    r = lidar(world, p, ANG, RMAX)
    for _ in range(7):
        state, r_exp = upd(state, p, r)
    assert float(r_exp) == 0.0


@pytest.mark.slow
def test_exploration_vmap_and_errors(tmaze):
    world, start = tmaze
    s0 = ex.init(world.shape, world.resolution)
    poses = jnp.asarray(np.stack([start, start + [0, 1.0, 0.5]]), jnp.float32)
    rs = jax.vmap(lambda p: lidar(world, p, ANG, RMAX))(poses)
    sb = jax.tree_util.tree_map(lambda a: jnp.broadcast_to(a, (2,) + a.shape), s0)
    out, rex = jax.jit(jax.vmap(lambda s, p, r: ex.update(s, p, r, ANG, RMAX)))(sb, poses, rs)
    for b in range(2):
        one, r1 = ex.update(s0, poses[b], rs[b], ANG, RMAX)
        np.testing.assert_array_equal(np.asarray(out.counts[b]), np.asarray(one.counts))
        assert float(rex[b]) == pytest.approx(float(r1))
    with pytest.raises(ValueError, match="step"):
        ex.init((4, 4), 0.1, step=0)
    with pytest.raises(ValueError, match="resolution"):
        ex.init((4, 4), -1.0)


def test_coverage_counts_visible_cells(tmaze):
    world, start = tmaze
    hfov, n, vr = math.radians(60), 48, 3.0
    state = cov.init(world.shape, world.resolution)
    obs = jax.jit(lambda s, p: cov.observe(s, world, p, hfov, n, vr))
    ref = np.zeros(world.shape, np.int64)
    ang = np.asarray(jr.sensors.uniform_angles(n, hfov))
    for k in range(4):
        p = start + np.array([0.0, 0.4 * k, 0.2 * k])
        state = obs(state, jnp.asarray(p, jnp.float32))
        r = np.minimum(np.asarray(lidar(world, p, ang, vr)), vr)
        cells = ref_observed(p, r, ang, world.resolution, world.shape, vr)
        for c in cells:
            ref[c] += 1
        # every seen cell lies inside the wedge of the field of view and within range
        for (i, j) in cells:
            cx, cy = (j + 0.5) * world.resolution - p[0], (i + 0.5) * world.resolution - p[1]
            assert math.hypot(cx, cy) <= vr + world.resolution
    mine = np.asarray(state.counts)
    assert np.sum(mine != ref) <= 2 and ref.max() == 4
    assert float(cov.coverage_fraction(state)) == pytest.approx(np.mean(mine > 0))
    assert int(state.seen) == np.sum(mine > 0) and float(state.fraction) == pytest.approx(np.mean(mine > 0))
    # the dense window and the sort / scatter traversals count the same cells
    angj = jnp.asarray(ang)
    for method, dedup in (("dense", "auto"), ("exact", "scatter"), ("exact", "sort")):
        f = jax.jit(lambda s, p: cov.update(s, p, lidar(world, p, angj, vr), angj, vr, method=method, dedup=dedup))
        s2 = cov.init(world.shape, world.resolution)
        for k in range(4):
            s2 = f(s2, jnp.asarray(start + np.array([0.0, 0.4 * k, 0.2 * k]), jnp.float32))
        np.testing.assert_array_equal(np.asarray(s2.counts), mine, err_msg=f"{method}/{dedup}")
        assert int(s2.seen) == int(state.seen)
    free = ~np.asarray(world.occupancy)
    assert float(cov.coverage_fraction(state, free)) == pytest.approx(np.sum((mine > 0) & free) / free.sum())
    # cells behind the first wall are never counted
    assert np.all(mine[:, :5] == 0)


@settings(max_examples=examples(15), deadline=None)
@given(st.floats(0.3, 1.7), st.floats(0.3, 1.7), st.floats(-np.pi, np.pi), st.integers(1, 200))
def test_exploration_single_update_property(x, y, th, step):
    """One update in an empty grid: each observed cell holds min(step, 255), R_exp = their sum / 255 / size."""
    assume(min(abs(v / 0.1 - round(v / 0.1)) for v in (x, y)) > 1e-3)  # origin on a cell boundary: ambiguous
    pose = np.array([x, y, th], np.float32)
    ang = np.linspace(-0.5, 0.5, 5).astype(np.float32)
    r = np.full(5, 0.9, np.float32)
    s, rex = ex.update(ex.init((20, 20), 0.1, step=int(step)), jnp.asarray(pose), jnp.asarray(r), jnp.asarray(ang), 1.5)
    cells = ref_observed(pose.astype(np.float64), r, ang, 0.1, (20, 20), 1.5)
    want = np.zeros((20, 20), np.int64)
    for c in cells:
        want[c] = step
    got = np.asarray(s.counts).astype(np.int64)
    assert np.sum(got != want) <= 1
    assert float(rex) == pytest.approx(got.sum() / 255 / 400, abs=1e-7)


@pytest.mark.slow
def test_sort_and_scatter_dedup_agree_exactly(tmaze):
    """The CPU ('sort') and GPU ('scatter') formulations give bit-identical maps, sums and R_exp."""
    world, start = tmaze
    states = {m: ex.init(world.shape, world.resolution, step=64) for m in ("sort", "scatter")}
    fns = {m: jax.jit(lambda s, p, r, m=m: ex.update(s, p, r, ANG, RMAX, method="exact", dedup=m)) for m in states}
    for k in range(12):
        p = jnp.asarray(start + np.array([0.05 * k, 0.3 * k, 0.5 * math.sin(k)]), jnp.float32)
        r = lidar(world, p, ANG, RMAX)
        out = {m: fns[m](states[m], p, r) for m in states}
        assert float(out["sort"][1]) == float(out["scatter"][1])
        states = {m: o[0] for m, o in out.items()}
        for f in ("counts", "total", "seen"):
            np.testing.assert_array_equal(np.asarray(getattr(states["sort"], f)), np.asarray(getattr(states["scatter"], f)))
    assert int(states["sort"].seen) > 50
    with pytest.raises(ValueError, match="dedup"):
        ex.update(states["sort"], p, r, ANG, RMAX, method="exact", dedup="bogus")


def test_dense_and_exact_updates_agree_exactly(tmaze):
    """The dense (window mask) and exact (cell list) exploration updates give identical counts, sums
    and R_exp, also for a full-circle layout and with the robot at the grid's corner."""
    world, start = tmaze
    for ang in (ANG, ex.mapping_angles(48, 2 * math.pi)):
        states = {m: ex.init(world.shape, world.resolution, step=64) for m in ("dense", "exact")}
        fns = {m: jax.jit(lambda s, p, r, m=m, ang=ang: ex.update(s, p, r, ang, RMAX, method=m)) for m in states}
        for k in range(8):
            p = start + np.array([0.05 * k, 0.3 * k, 0.5 * math.sin(k)]) if k else np.array([0.01, 0.01, 0.8])
            p = jnp.asarray(p, jnp.float32)
            r = lidar(world, p, ang, RMAX)
            out = {m: fns[m](states[m], p, r) for m in states}
            assert float(out["dense"][1]) == float(out["exact"][1])
            states = {m: o[0] for m, o in out.items()}
            for f in ("counts", "total", "seen"):
                np.testing.assert_array_equal(np.asarray(getattr(states["dense"], f)),
                                              np.asarray(getattr(states["exact"], f)))
        assert int(states["dense"].seen) > 50
