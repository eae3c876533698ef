"""The occupancy model of one scan against an independent float64 numpy evaluation (every cell with
every beam, the model's equations written out again: no traversal, no candidate search, nothing
shared with `occupancy`), its continuity in the ranges and the pose, the soft -> hard limit, and the
narrow log-odds storage dtypes."""
from __future__ import annotations

import numpy as np
import jax
import jax.numpy as jnp
import pytest

from jaxrobot.mapping import occupancy as occ
from jaxrobot.sensors.lidar import uniform_angles

RES = 0.1
SHAPE = (24, 24)
RMAX = 1.6
L_FREE, L_OCC = -0.4, 0.85


def np_increment(pose, ranges, angles, mode, softness=None, rmax=RMAX, res=RES, shape=SHAPE):
    """Float64 per-cell log-odds increment (H, W) of one scan, by brute force over (cell, beam).

    Per pair, with [t_in, t_out] the chord of the beam's line through the cell (cells from the
    origin), R the range in cells and S(x) = x^2 (3 - 2 x) on [0, 1]: hard: hit cell =
    the chord holds R + 1 mm, crossed = the chord before R is longer than 1e-4 cells; soft, with
    c = softness / res, f = S(pen / (0.5 c)) (pen: the line's penetration of the cell), gap 0.1 c,
    occupied segment of 0.85 c from R + 1 mm + gap: o = f (S((t_out - r0) / k) - S((t_in - r0) / k)),
    free s = f S((R - gap - t_in) / c) S(t_out / c) (no gap without a hit). Cells combine as
    W = 1 - prod(1 - o), F = 1 - prod(1 - s); increment W l_occ + (1 - W) F l_free."""
    h, w = shape
    ii, jj = np.meshgrid(np.arange(h, dtype=np.float64), np.arange(w, dtype=np.float64), indexing="ij")
    u, v = float(pose[0]) / res, float(pose[1]) / res
    sc = max(res if softness is None else softness, 1e-6) / res
    kappa, gap = 0.85 * min(sc, 1.0), 0.1 * min(sc, 1.0)

    def step(x):
        x = np.clip(x, 0.0, 1.0)
        return x * x * (3 - 2 * x)

    keep_o, keep_s = np.ones((h, w)), np.ones((h, w))
    any_hit, any_cross = np.zeros((h, w), bool), np.zeros((h, w), bool)
    for r, a in zip(np.asarray(ranges, np.float64), np.asarray(angles, np.float64)):
        th = float(np.float32(np.float32(pose[2]) + np.float32(a)))
        dx, dy = np.cos(th), np.sin(th)
        r = rmax if not np.isfinite(r) else min(max(r, 0.0), rmax)
        hit = r < rmax
        big = 1e300
        lo, hi = [], []
        for d, c, o in ((dx, jj, u), (dy, ii, v)):
            if abs(d) < 1e-12:
                inside = (o > c) & (o < c + 1)
                lo.append(np.where(inside, -big, big))
                hi.append(np.where(inside, big, -big))
            else:
                t1, t2 = (c - o) / d, (c + 1 - o) / d
                lo.append(np.minimum(t1, t2))
                hi.append(np.maximum(t1, t2))
        t_in, t_out = np.maximum(*lo), np.minimum(*hi)
        rc = r / res
        if mode == "hard":
            any_cross |= np.minimum(t_out, rc) - np.maximum(t_in, 0.0) > 1e-4
            if hit:
                p = rc + 1e-3 / res
                any_hit |= (t_in <= p) & (p < t_out)
            continue
        perp = np.abs((jj + 0.5 - u) * dy - (ii + 0.5 - v) * dx)
        fade = step((0.5 * (abs(dx) + abs(dy)) - perp) / (0.5 * sc))
        end = rc - gap if hit else rc
        keep_s *= 1.0 - fade * step((end - t_in) / sc) * step(t_out / sc)
        if hit:
            r0 = rc + 1e-3 / res + gap
            keep_o *= 1.0 - fade * np.maximum(step((t_out - r0) / kappa) - step((t_in - r0) / kappa), 0.0)
    if mode == "hard":
        return np.where(any_hit, L_OCC, np.where(any_cross, L_FREE, 0.0))
    wo = 1.0 - keep_o
    return wo * L_OCC + (1.0 - wo) * (1.0 - keep_s) * L_FREE


def random_scans(seed, n_pose, n_beams):
    rng = np.random.default_rng(seed)
    poses = np.concatenate([rng.uniform(0.3, 2.1, (n_pose, 2)), rng.uniform(-np.pi, np.pi, (n_pose, 1))], -1)
    poses[0, :2] = [0.02, 0.03]  # at the grid's corner
    ranges = rng.uniform(0.05, 1.3 * RMAX, (n_pose, n_beams))
    return jnp.asarray(poses, jnp.float32), jnp.asarray(ranges, jnp.float32)


@pytest.mark.parametrize("name", ["uniform", pytest.param("sorted", marks=pytest.mark.slow)])
def test_dense_and_exact_equal_float64_reference(name):
    """One scan from random poses with random ranges (hits and max-range beams), uniform and
    non-uniform partial layouts: dense and exact increments equal the float64 evaluation (soft:
    to 1e-4 in log-odds; hard: identical but for cells within float32 rounding of a decision)."""
    g0 = occ.init(SHAPE, RES)
    layouts = {"uniform": uniform_angles(24),
               "sorted": jnp.asarray(np.sort(np.random.default_rng(3).uniform(-2.0, 2.0, 15)), jnp.float32)}
    for ang in (layouts[name],):
        poses, ranges = random_scans(11, 4, ang.shape[0])

        def both(p, r, ang=ang):
            return jnp.stack([occ.update(g0, p, r, ang, RMAX, mode=mode, method=m).log_odds
                              for mode in ("soft", "hard") for m in ("dense", "exact")])

        out = np.asarray(jax.jit(jax.vmap(both))(poses, ranges), np.float64)
        touched = 0
        for k in range(poses.shape[0]):
            soft = np.clip(np_increment(np.asarray(poses[k]), ranges[k], ang, "soft"), -4, 4)
            hard = np.clip(np_increment(np.asarray(poses[k]), ranges[k], ang, "hard"), -4, 4)
            np.testing.assert_allclose(out[k, 0], soft, atol=1e-4)
            np.testing.assert_allclose(out[k, 1], soft, atol=1e-4)
            for m in (0, 1):  # untouched cells stay exactly 0.5; touched ones move (float32 may flush
                # evidence below 1e-30 to zero)
                assert np.all(out[k, m][soft == 0] == 0) and np.all(out[k, m][np.abs(soft) > 1e-6] != 0)
            for m in (2, 3):
                assert np.sum(np.abs(out[k, m] - hard) > 1e-6) <= 1, (name, k, m)
            touched += int(np.sum(hard != 0))
        assert touched > {"uniform": 300, "sorted": 250}[name]  # enough cells compared (15 beams touch fewer)


@pytest.mark.parametrize("method,full", [("dense", False), pytest.param("dense", True, marks=pytest.mark.slow),
                                         pytest.param("exact", True, marks=pytest.mark.slow)])
def test_soft_map_is_continuous_in_range_and_pose(method, full):
    """A range swept over 30 cm (several cell boundaries) in 0.1 mm steps, the pose over 3 cm and
    0.03 rad in the same steps: no cell of the soft map moves by more than 0.01 log-odds per step,
    in both methods (the hard map jumps by a full increment at the same events); as softness -> 0
    the soft map equals the hard one but for the cells within a softness of an event."""
    ang = jnp.asarray([0.3, 1.9, 3.4, 5.0], jnp.float32)
    g0 = occ.init(SHAPE, RES)
    base = jnp.asarray([0.62, 0.55, 0.44, 0.93], jnp.float32)
    pose0 = jnp.asarray([1.213, 1.157, 0.35], jnp.float32)
    sweep = jnp.arange(3000, dtype=jnp.float32) * 1e-4
    if True:
        def lo(mode, p, r, softness=None, method=method):
            return occ.update(g0, p, r, ang, RMAX, mode=mode, method=method, softness=softness).log_odds

        def steps(fn, xs):
            return np.abs(np.diff(np.asarray(jax.jit(jax.vmap(fn))(xs)), axis=0)).max()

        assert steps(lambda d: lo("soft", pose0, base.at[0].set(0.45 + d)), sweep) <= 0.01
        assert steps(lambda d: lo("hard", pose0, base.at[0].set(0.45 + d)), sweep) >= 0.3
        if not full:  # the fast tier: the range sweep only
            return
        assert steps(lambda d: lo("soft", pose0.at[0].add(d), base), sweep[:300]) <= 0.01
        assert steps(lambda d: lo("soft", pose0.at[2].add(d), base), sweep[:300]) <= 0.01
        assert steps(lambda d: lo("hard", pose0.at[0].add(d), base), sweep[:300]) >= 0.3
        lim = jax.jit(jax.vmap(lambda d: lo("soft", pose0, base.at[0].set(0.45 + d), 1e-6)
                               - lo("hard", pose0, base.at[0].set(0.45 + d))))
        diff = np.abs(np.asarray(lim(sweep[::30])))
        assert np.mean(diff > 0.05) < 2e-3 and diff.mean() < 1e-3


@pytest.mark.parametrize("dtype,bar", [("bfloat16", 0.995), ("int8", 0.98)])
def test_narrow_storage_agrees_with_float32(dtype, bar):
    """40 hard scans fused into bfloat16 / int8 maps: the occupied / free / unknown class of the
    touched cells agrees with the float32 map at >= 99.5 % / 98 % of cells, and the log-odds to
    within the storage's rounding (bfloat16: 2^-8 relative per update; int8: 4/127 per unit)."""
    poses, ranges = random_scans(5, 40, 24)
    ang = uniform_angles(24)
    maps = {}
    for dt in ("float32", dtype):
        f = jax.jit(lambda g, p, r: occ.update(g, p, r, ang, RMAX, mode="hard", method="dense"))
        g = occ.init(SHAPE, RES, dtype=dt)
        for p, r in zip(poses, ranges):
            g = f(g, p, r)
        maps[dt] = np.asarray(occ.log_odds_value(g))
        assert g.log_odds.dtype == jnp.dtype(dt)
    a, b = maps["float32"], maps[dtype]
    touched = (a != 0) | (b != 0)
    assert touched.sum() > 300
    assert np.mean(np.sign(a[touched]) == np.sign(b[touched])) >= bar
    assert np.abs(a - b).max() <= 0.5
    p = np.asarray(occ.occupancy_probability(occ.init(SHAPE, RES, dtype=dtype)))
    assert np.all(p == 0.5)
    with pytest.raises(ValueError, match="dtype"):
        occ.init(SHAPE, RES, dtype="float16")
