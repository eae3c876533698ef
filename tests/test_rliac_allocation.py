"""RL-IAC's allocation analysis and paper-graph options: the navigation graph of a few equally spaced
bases per area, the frame bank size, the evaluation set with empty frames, both readings of the
epsilon step, and the share / progress correlation against scipy and a hand numpy reference."""
from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import stats

from jaxrobot._errors import ConfigError
from jaxrobot.experiments import rliac as X
from jaxrobot.planning import rliac as P
from jaxrobot.planning.regions import LEARN, NUM_ACTIONS, grid_regions, office_regions
from jaxrobot.tasks import rliac as T
from jaxrobot.worlds.generators import Office
from jaxrobot.worlds.grid import from_grid


@functools.lru_cache(maxsize=None)
def _office():
    world, _ = Office().make(0)
    return world


@functools.lru_cache(maxsize=None)
def _graph(per_area=4, n_o=2):
    return office_regions(_office(), kind="graph", bases_per_area=per_area, num_orientations=n_o)


def test_graph_regions_a_few_equally_spaced_bases_per_area():
    reg = _graph()
    n = reg.num_regions
    area = np.asarray(reg.area)[:n]
    assert n == 4 * 4 * 2 and np.bincount(area).tolist() == [8, 8, 8, 8]  # 4 areas x 4 bases x 2 headings
    assert list(reg.area_names) == ["lab", "office", "corridor", "hall"]
    cen = np.asarray(reg.centroid)[:n:2]  # one row per base (orientation bins share the base)
    barea = area[::2]
    cm = np.asarray(reg.cell_map)
    for a in range(4):
        c = cen[barea == a]
        d = np.sqrt(((c[:, None] - c[None]) ** 2).sum(-1)) + np.eye(len(c)) * 1e9
        nn = d.min(1)
        # roughly equally spaced: nearest-neighbour spacing within a factor 2.5 inside every area,
        # 1.5-5 m apart (areas of 25-47 m^2 cut in 4)
        assert nn.max() / nn.min() < 2.5 and 1.5 < nn.min() and nn.max() < 5.0, (a, nn)
    # every base owns floor, bases are disjoint ids 0..15
    assert sorted(np.unique(cm[cm >= 0]).tolist()) == list(range(16))


def test_graph_region_options_and_bad_values():
    assert T.RliacSimConfig().regions == "graph" and T.RliacSimConfig().bases_per_area == 4
    assert T.RliacSimConfig().frames_per_region == 50
    with pytest.raises(ConfigError, match="'graph', 'grid' or 'rooms'"):
        T.RliacSimConfig(regions="voronoi").validate()
    with pytest.raises(ConfigError, match="bases_per_area"):
        T.RliacSimConfig(bases_per_area=0).validate()
    with pytest.raises(ValueError, match="'grid', 'rooms' or 'graph'"):
        office_regions(_office(), kind="voronoi")
    with pytest.raises(ConfigError, match="'region', 'action' or 'adjacent'"):
        X.RliacConfig(epsilon_move="teleport").validate()
    with pytest.raises(ConfigError, match="'paper' or 'objects'"):
        X.RliacConfig(eval_set="labelled").validate()
    c = X.RliacConfig()
    assert c.eval_frames == 100 and c.eval_set == "paper" and c.epsilon_move == "region"


def _small(**kw):
    sim = T.RliacSimConfig(camera_width=32, camera_height=24, frames_per_region=2)
    return X.RliacConfig(sim=sim, **kw)


def test_frame_bank_holds_frames_per_region():
    cfg = _small()
    world, reg = _office(), _graph()
    bank = T.build_bank(cfg.sim, world, reg)
    assert bank["rgb"].shape[:2] == (reg.num_regions, 2) and bank["pose"].shape == (reg.num_regions, 2, 3)
    # every frame's pose lies in its region's base
    cm = np.asarray(reg.cell_map)
    res = world.resolution
    pose = np.asarray(bank["pose"])
    for r in range(reg.num_regions):
        for f in range(2):
            i, j = int(pose[r, f, 1] / res), int(pose[r, f, 0] / res)
            assert cm[i, j] == int(reg.base[r])


@pytest.mark.slow
def test_eval_set_paper_includes_empty_frames_objects_does_not():
    world, reg = _office(), _graph()
    ev = X.build_eval(_small(eval_frames=16, eval_set="paper"), world, reg)
    gt = (np.asarray(ev["interest"]) >= 2).reshape(16, -1).sum(1)
    assert len(ev["rgb"]) == 16 and np.array_equal(ev["empty"], gt == 0)
    assert ev["empty"].any()  # the bare corridor gives frames with no object of interest
    assert np.bincount(ev["area"], minlength=4).tolist() == [4, 4, 4, 4]  # round-robin over areas
    ev2 = X.build_eval(_small(eval_frames=16, eval_set="objects"), world, reg)
    gt2 = (np.asarray(ev2["interest"]) >= 2).reshape(16, -1).sum(1)
    assert not ev2["empty"].any() and (gt2 >= 30).all()


def _chain(n=8):
    occ = np.zeros((10, 10 * n), bool)
    return grid_regions(from_grid(occ, 0.1), cell_size=1.0, num_orientations=1, robot_radius=0.0)


@pytest.mark.slow
def test_epsilon_action_is_a_uniform_random_action_learn_included():
    """epsilon_move="action" with epsilon = 1: the action is uniform over the region's available
    actions of M u {learn} (middle of a chain: stay, left, right, learn); "adjacent" never learns."""
    reg = _chain()
    lp = jnp.zeros(8, jnp.float32)
    b = 2000
    keys = jax.random.split(jax.random.PRNGKey(3), b)
    mask = np.asarray(reg.action_mask())[3]
    avail = np.flatnonzero(mask)
    assert LEARN in avail and len(avail) == 4
    out = {}
    for mode in ("action", "adjacent"):
        cfg = P.PlannerConfig(planner="vi", epsilon=1.0, epsilon_move=mode, vi_iters=5)
        f = jax.jit(jax.vmap(lambda k, c=cfg: P.rliac_action(reg, lp, jnp.int32(3), k, c)))
        out[mode] = np.bincount(np.asarray(f(keys)), minlength=NUM_ACTIONS)
    cnt = out["action"]
    assert cnt[~mask].sum() == 0
    exp = b / 4
    assert (((cnt[avail] - exp) ** 2) / exp).sum() < 16.27  # chi-square, 3 dof, p = 0.001
    assert out["adjacent"][LEARN] == 0 and out["adjacent"][avail[avail != LEARN]].min() > 0


def test_area_progress_against_hand_numpy():
    p = np.array([[[0.1, np.nan, 0.3, 0.5], [0.3, 0.2, np.nan, np.nan]],
                  [[np.nan, np.nan, 1.0, 2.0], [np.nan, np.nan, 3.0, np.nan]]])  # (runs 2, T 2, R 4)
    area = np.array([0, 0, 1, 1])
    got = X.area_progress(p, area, 3)
    want = np.array([[(0.1 + 0.3 + 0.2) / 3, (0.3 + 0.5) / 2, np.nan], [np.nan, (1 + 2 + 3) / 3, np.nan]])
    np.testing.assert_allclose(got, want, equal_nan=True)


def _boot_ref(share, x, fn, resamples, seed):
    """Independent reference: scipy's correlation on the pooled pairs of each resample of runs."""
    rng = np.random.default_rng(seed)
    n = share.shape[0]
    xb = np.broadcast_to(x, share.shape)
    vals = []
    for _ in range(resamples):
        rows = rng.integers(0, n, n)
        vals.append(fn(share[rows].ravel(), xb[rows].ravel()))
    vals = np.asarray(vals)
    vals = vals[np.isfinite(vals)]
    return np.percentile(vals, [2.5, 97.5])


def test_share_correlation_against_scipy():
    rng = np.random.default_rng(0)
    share = rng.dirichlet(np.ones(4), size=12)  # (runs 12, areas 4)
    lp = share * 0.5 + rng.normal(0, 0.05, share.shape)  # related to the shares
    lp[0, 1] = np.nan  # an area with no measurement in run 0
    ok = np.isfinite(lp)
    sp = X.share_correlation(share, lp, method="spearman", resamples=200, seed=5)
    assert sp["pairs"] == 47 and sp["runs"] == 12
    np.testing.assert_allclose(sp["r"], stats.spearmanr(share[ok], lp[ok]).statistic, rtol=1e-12)
    pe = X.share_correlation(share, lp, method="pearson", resamples=200, seed=5)
    np.testing.assert_allclose(pe["r"], np.corrcoef(share[ok], lp[ok])[0, 1], rtol=1e-12)

    def ref_sp(a, b):
        m = np.isfinite(a) & np.isfinite(b)
        return stats.spearmanr(a[m], b[m]).statistic

    np.testing.assert_allclose(sp["ci95"], _boot_ref(share, lp, ref_sp, 200, 5), rtol=1e-10)
    assert sp["ci95"][0] <= sp["r"] <= sp["ci95"][1]
    # a per-area constant (share of regions) with ties: Spearman with average ranks
    rs = np.array([0.25, 0.25, 0.2, 0.3])
    c = X.share_correlation(share, rs, resamples=50, seed=1)
    np.testing.assert_allclose(c["r"], stats.spearmanr(share.ravel(), np.tile(rs, 12)).statistic, rtol=1e-12)
    # equal region counts per area: constant x, no correlation defined
    assert np.isnan(X.share_correlation(share, np.full(4, 0.25), resamples=20)["r"])
    with pytest.raises(ValueError, match="'pearson' or 'spearman'"):
        X.share_correlation(share, lp, method="kendall")


def test_allocation_summary_shares_against_hand_numpy():
    counts = np.zeros((2, 3, 2), np.int32)  # (runs 2, bins 3, areas 2)
    counts[0, 1] = [3, 1]
    counts[0, 2] = [1, 3]
    counts[1, 2] = [0, 5]
    prog = np.full((2, 2, 3), np.nan)
    prog[:, 1] = [[0.1, 0.2, 0.3], [0.0, 0.4, np.nan]]
    area = np.array([0, 1, 1])
    s = X.allocation_summary(counts, prog, area, 2)
    np.testing.assert_allclose(s["share_runs"], [[0.5, 0.5], [0.0, 1.0]])
    np.testing.assert_allclose(s["region_share"], [1 / 3, 2 / 3])
    np.testing.assert_allclose(s["progress_runs"], [[0.1, 0.25], [0.0, 0.4]])
    np.testing.assert_allclose([d["mean"] for d in s["share_minus_regions"]], [0.25 - 1 / 3, 0.75 - 2 / 3])
