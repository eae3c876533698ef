"""SaliencyExploration: the env's rewards against independent references (numpy
least squares for Eq. 5's LP, numpy count-based novelty, `distill_reward` on a numpy-pooled view),
the reward switch and scale, moves earning nothing and costing their displacement time, the episode
ending at the time budget, action decoding over the available slots, the view footprints by hand,
and one compile of `step` for states of one structure."""
from __future__ import annotations

import copy
import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxrobot as jr
from jaxrobot.curiosity import meta_record, distill_init, distill_reward, distill_update
from jaxrobot.envs.saliency_exploration import (SaliencyExplorationConfig, pool_view,
                                                view_footprints)
from jaxrobot.planning.regions import LEARN, NUM_ACTIONS

SMALL = dict(sim=dict(regions="rooms", num_orientations=1, frames_per_region=1, bank_poses="random", camera_width=16,
                      camera_height=12,
                      random_features=16, memory=256, samples_per_learn=64, steps_per_learn=2, batch_size=32),
             budget_s=40.0, distill_features=8, distill_hidden=16, novelty_cell=1.0, novelty_range=3.0, reward_scale=2.0)


@pytest.fixture(scope="module")
def env():
    return jr.make("SaliencyExploration", **SMALL)


def onehot(a):
    return jnp.zeros(NUM_ACTIONS).at[a].set(1.0)


def with_reward(env, kind):
    e = copy.copy(env)
    e.config = dataclasses.replace(env.config, reward=kind)
    return e


@pytest.mark.slow
def test_registered_and_sizes(env):
    assert "SaliencyExploration" in jr.registered()
    r = env.regions.max_regions
    assert env.observation_size == 3 * r + 1 and env.action_size == NUM_ACTIONS
    s = env.reset(jax.random.PRNGKey(0))
    assert s.obs.shape == (3 * r + 1,) and s.obs.dtype == jnp.float32
    with pytest.raises(ValueError, match="reward"):
        SaliencyExplorationConfig(reward="money")
    with pytest.raises(ValueError, match="distill_pool"):
        SaliencyExplorationConfig(distill_pool=5)


@pytest.mark.slow
def test_rewards_equal_independent_functions(env):
    s0 = env.reset(jax.random.PRNGKey(1))
    ps = s0.pipeline_state
    reg = int(ps.region)
    # hand-made history: region errors 0.9, 0.8, 0.75, 0.6 -> LP = -slope (numpy least squares)
    errs = [0.9, 0.8, 0.75, 0.6]
    meta = ps.meta
    for e in errs:
        meta = meta_record(meta, reg, e)
    lp_ref = -np.polyfit(np.arange(4), errs, 1)[0]
    # hand-made visit counts on the novelty map
    hn, wn = env.grid_shape
    counts = (np.arange(hn * wn).reshape(hn, wn) % 4).astype(np.int32)
    distill = distill_update(env.distill_cfg, distill_init(env.distill_cfg, jax.random.PRNGKey(5)),
                     jax.random.uniform(jax.random.PRNGKey(6), (4, env.distill_cfg.obs_size)))[0]
    ps = ps.replace(meta=meta, counts=jnp.asarray(counts), distill=distill)
    s0 = s0.replace(pipeline_state=ps)
    out = {k: with_reward(env, k).step(s0, onehot(LEARN)) for k in ("lp", "distill", "novelty")}
    s1 = out["lp"]
    assert float(s1.metrics["learned"]) == 1.0
    # LP (Eq. 5): the region's progress before the action
    assert float(s1.metrics["reward_lp"]) == pytest.approx(lp_ref, abs=1e-5)
    # novelty: beta * sum over the frame's footprint (one frame per region) of 1 / sqrt(1 + n)
    pose = np.asarray(env.bank["pose"][reg, 0])
    cells = view_footprints(pose[None], (hn, wn), 1.0, 3.0, env.config.sim.camera_hfov)[0]
    cells = np.unique(cells[cells < hn * wn])
    assert len(cells) > 0
    nov_ref = np.sum(1.0 / np.sqrt(1.0 + counts.reshape(-1)[cells]))
    assert float(s1.metrics["reward_novelty"]) == pytest.approx(nov_ref, rel=1e-5)
    # counts: +1 on exactly those cells
    exp_counts = counts.reshape(-1).copy()
    exp_counts[cells] += 1
    np.testing.assert_array_equal(np.asarray(s1.pipeline_state.counts).reshape(-1), exp_counts)
    # distillation: the error of the numpy-pooled view under the pre-step distillation state, then one update
    rgb = np.asarray(env.bank["rgb"][reg, 0], np.float64) / 255.0
    view = rgb.reshape(3, 4, 4, 4, 3).mean((1, 3)).reshape(1, -1)
    np.testing.assert_allclose(np.asarray(pool_view(env.bank["rgb"][reg, 0], 4)), view[0], rtol=1e-5)
    distill_ref = float(distill_reward(env.distill_cfg, distill, jnp.asarray(view, jnp.float32))[0])
    assert float(s1.metrics["reward_distill"]) == pytest.approx(distill_ref, rel=1e-4)
    assert float(s1.pipeline_state.distill.err_count) == float(distill.err_count) + 1
    # the PPO reward is reward_scale x the configured one
    for k, name in (("lp", "reward_lp"), ("distill", "reward_distill"), ("novelty", "reward_novelty")):
        assert float(out[k].reward) == pytest.approx(2.0 * float(out[k].metrics[name]), rel=1e-6)
    # the learn costs 1 s and records one sample in the region
    assert float(s1.pipeline_state.clock) == pytest.approx(1.0)
    assert int(s1.pipeline_state.meta.count[reg]) == 5 and int(s1.pipeline_state.region) == reg


@pytest.mark.slow
def test_move_earns_nothing_and_costs_its_time(env):
    s0 = env.reset(jax.random.PRNGKey(2))
    ps = s0.pipeline_state
    reg = int(ps.region)
    mask = np.asarray(env.regions.action_mask())[reg]
    move = int(np.flatnonzero(mask[1:LEARN])[0]) + 1  # first available move other than stay
    s1 = env.step(s0, onehot(move))
    assert float(s1.reward) == 0.0 and float(s1.metrics["learned"]) == 0.0
    for k in ("reward_lp", "reward_distill", "reward_novelty"):
        assert float(s1.metrics[k]) == 0.0
    assert int(s1.pipeline_state.region) == int(np.asarray(env.regions.next_region())[reg, move])
    assert float(s1.pipeline_state.clock) == pytest.approx(float(np.asarray(env.regions.action_time())[reg, move]))
    np.testing.assert_array_equal(np.asarray(s1.pipeline_state.counts), 0)
    assert int(s1.pipeline_state.learner.updates) == 0


@pytest.mark.slow
def test_decode_masks_unavailable_slots(env):
    mask = np.asarray(env.regions.action_mask())
    r = int(np.flatnonzero(~mask[:env.regions.num_regions].all(1))[0])  # a region with a missing move
    bad = int(np.flatnonzero(~mask[r])[0])
    a = np.full(NUM_ACTIONS, -0.5, np.float32)
    a[bad] = 1.0
    a[LEARN] = 0.3
    assert int(env.decode(jnp.int32(r), a)) == LEARN


@pytest.mark.slow
def test_episode_ends_at_budget_and_compiles_once(env):
    traces = [0]

    def f(s, a):
        traces[0] += 1
        return env.step(s, a)

    step = jax.jit(f)
    s = env.reset(jax.random.PRNGKey(3))
    s = s.replace(pipeline_state=s.pipeline_state.replace(clock=jnp.float32(37.0)))
    struct0 = jax.tree.map(lambda x: (x.shape, x.dtype), s)
    dones = []
    for _ in range(4):  # learns of 1 s from t = 37: done when the clock reaches 40
        s = step(s, onehot(LEARN))
        dones.append(float(s.done))
    assert dones == [0.0, 0.0, 1.0, 1.0]
    assert float(s.pipeline_state.clock) == pytest.approx(40.0)  # no time passes after the budget
    assert int(s.pipeline_state.learner.updates) == 3
    assert float(s.metrics["success"]) == 1.0
    s = step(env.reset(jax.random.PRNGKey(4)), onehot(0))
    assert traces[0] == 1
    assert jax.tree.map(lambda x: (x.shape, x.dtype), s) == struct0


def test_view_footprints_by_hand():
    # 3 x 4 grid of 1 m cells (flat index 4 i + j). Pose at the centre of cell (1, 0) looking +x,
    # range 2.1 m, hfov 1 rad: cells (1, 1) and (1, 2) (its own cell is excluded; (0, 1) is at 45 deg;
    # (0, 2) at 26.6 deg but 2.24 m away)
    np.testing.assert_array_equal(view_footprints(np.array([[0.5, 1.5, 0.0]]), (3, 4), 1.0, 2.1, 1.0), [[5, 6]])
    # the centre of cell (2, 3) looking -x: (2, 2) at 1 m, (2, 1) at 2 m ((1, 2) is at 45 deg)
    np.testing.assert_array_equal(view_footprints(np.array([[3.5, 2.5, np.pi]]), (3, 4), 1.0, 2.1, 1.0), [[9, 10]])
    # looking +x from there sees nothing: padded with H * W = 12; leading dims kept
    fp = view_footprints(np.array([[[0.5, 1.5, 0.0], [3.5, 2.5, 0.0]]]), (3, 4), 1.0, 2.1, 1.0)
    np.testing.assert_array_equal(fp, [[[5, 6], [12, 12]]])


class _FixedPolicy:
    """A stand-in for the PPO trainer: always the same action vector (one-hot of a slot)."""

    def __init__(self, slot):
        self.slot = slot

    def policy(self, params, obs, key=None, deterministic=True):
        return jnp.broadcast_to(onehot(self.slot), obs.shape[:-1] + (NUM_ACTIONS,))


@pytest.mark.slow
def test_policy_simulation_bookkeeping(env):
    """rliac-ppo's evaluation loop with fixed policies: a learn-only policy learns once per simulated
    second until the budget (40 s); a stay-only policy never learns, so its error stays at the
    untrained value, which is (nothing predicted) the share of evaluation frames showing objects."""
    from jaxrobot.experiments import rliac as X
    from jaxrobot.experiments.rliac_ppo import make_policy_simulation

    rcfg = X.RliacConfig(sim=env.config.sim, duration_s=40.0, eval_every=10.0)
    lab = np.asarray(env.bank["label"][:, 0])  # the bank frames as evaluation set (16 x 12 frames)
    ev = {"rgb": np.asarray(env.bank["rgb"][:, 0]), "label": lab, "interest": np.asarray(env.bank["interest"][:, 0])}
    untrained = float(np.mean((lab >= 2).reshape(len(lab), -1).any(1)))
    both = X.make_overall_error(rcfg, ev)  # (B, 2) against GROUND_TRUTHS; this test scores the objects
    verr = lambda ls: both(ls)[:, X.GROUND_TRUTHS.index("objects")]  # noqa: E731
    errs, learns, moves = make_policy_simulation(env, _FixedPolicy(LEARN), None, verr, 3, 10.0, True)(
        jax.random.PRNGKey(0))
    errs = np.asarray(errs)
    assert errs.shape == (5, 3)
    np.testing.assert_allclose(errs[0], untrained, atol=1e-6)
    np.testing.assert_array_equal(np.asarray(learns), 40)
    np.testing.assert_array_equal(np.asarray(moves), 0)
    errs, learns, moves = make_policy_simulation(env, _FixedPolicy(0), None, verr, 2, 10.0, True)(
        jax.random.PRNGKey(1))
    np.testing.assert_allclose(np.asarray(errs), untrained, atol=1e-6)
    np.testing.assert_array_equal(np.asarray(learns), 0)
    assert (np.asarray(moves) >= 1).all()
