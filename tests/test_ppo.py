"""PPO: GAE / loss / distribution / normaliser against float64 numpy references, trainer semantics
(chunked runs, compile-once, vmapped sweeps, auto-reset), learning on a tiny env, TMazeSearch."""
import dataclasses
import math
import os
import sys

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from _hyp import examples
from scipy import stats

sys.path.insert(0, os.path.dirname(__file__))
from _tiny_env import PointGoal, PointGoalConfig  # noqa: E402

import jaxrobot as jr  # noqa: E402
from jaxrobot.agents.ppo import PPOConfig, evaluate, make_train  # noqa: E402
from jaxrobot.agents.ppo import networks as nets  # noqa: E402
from jaxrobot.agents.ppo.losses import gae, next_values, ppo_loss_terms  # noqa: E402


# ------------------------------------------------------------------ numpy references (float64 loops)
def _gae_ref(r, v, last_v, final_v, done, trunc, gamma, lam):
    T, B = r.shape
    adv = np.zeros((T, B))
    for b in range(B):
        running = 0.0
        for t in reversed(range(T)):
            if done[t, b] and not trunc[t, b]:  # terminal: no future value
                delta = r[t, b] - v[t, b]
                running = delta
            elif trunc[t, b]:  # time limit: bootstrap from the final obs, do not cross the boundary
                delta = r[t, b] + gamma * final_v[t, b] - v[t, b]
                running = delta
            else:
                nxt = v[t + 1, b] if t + 1 < T else last_v[b]
                delta = r[t, b] + gamma * nxt - v[t, b]
                running = delta + gamma * lam * running
            adv[t, b] = running
    return adv, adv + v


@jax.jit
def _gae_jit(r, v, lv, fv, term, done, trunc, gamma, lam):
    return gae(r, v, next_values(v, lv, trunc, fv), term, done, gamma, lam)


@settings(max_examples=examples(25), deadline=None)
@given(st.integers(0, 10_000), st.floats(0.5, 1.0), st.floats(0.0, 1.0))
def test_gae_matches_loop_reference_with_terminations_and_truncations(seed, gamma, lam):
    rng = np.random.default_rng(seed)
    T, B = 7, 3
    r, v, fv = rng.normal(size=(T, B)), rng.normal(size=(T, B)), rng.normal(size=(T, B))
    lv = rng.normal(size=B)
    done = rng.random((T, B)) < 0.3
    trunc = done & (rng.random((T, B)) < 0.5)
    f32 = lambda x: jnp.asarray(x, jnp.float32)
    adv, tgt = _gae_jit(f32(r), f32(v), f32(lv), f32(fv), f32(done & ~trunc), f32(done), f32(trunc), gamma, lam)
    ref_adv, ref_tgt = _gae_ref(r, v, lv, fv, done, trunc, gamma, lam)
    np.testing.assert_allclose(np.asarray(adv), ref_adv, rtol=1e-4, atol=1e-4)
    np.testing.assert_allclose(np.asarray(tgt), ref_tgt, rtol=1e-4, atol=1e-4)


def test_gae_hand_computed_example():
    # T=3, one env: step 1 terminates; gamma=0.5, lam=1
    r = np.array([[1.0], [2.0], [3.0]])
    v = np.array([[0.5], [1.0], [2.0]])
    done = np.array([[0.0], [1.0], [0.0]])
    adv, _ = gae(jnp.asarray(r, jnp.float32), jnp.asarray(v, jnp.float32),
                 next_values(jnp.asarray(v, jnp.float32), jnp.array([4.0]), jnp.zeros((3, 1)), jnp.zeros((3, 1))),
                 jnp.asarray(done, jnp.float32), jnp.asarray(done, jnp.float32), 0.5, 1.0)
    a2 = 3 + 0.5 * 4 - 2  # 3
    a1 = 2 - 1  # terminal: 1
    a0 = (1 + 0.5 * 1.0 - 0.5) + 0.5 * a1  # 1.5
    np.testing.assert_allclose(np.asarray(adv)[:, 0], [a0, a1, a2], rtol=1e-6)


def _ppo_ref(logp, logp_old, adv, v, v_old, tgt, ent, eps, vf, ec, clip_value, norm_adv):
    n = len(logp)
    a = adv.copy()
    if norm_adv:
        a = (a - a.mean()) / (a.std() + 1e-8)
    pl = vl = kl = cf = 0.0
    for i in range(n):
        ratio = math.exp(logp[i] - logp_old[i])
        pl += -min(ratio * a[i], min(max(ratio, 1 - eps), 1 + eps) * a[i])
        e = (v[i] - tgt[i]) ** 2
        if clip_value:
            vc = v_old[i] + min(max(v[i] - v_old[i], -eps), eps)
            e = max(e, (vc - tgt[i]) ** 2)
        vl += 0.5 * e
        kl += (ratio - 1) - (logp[i] - logp_old[i])
        cf += abs(ratio - 1) > eps
    pl, vl, kl, cf = pl / n, vl / n, kl / n, cf / n
    return pl + vf * vl - ec * ent.mean(), pl, vl, kl, cf


@settings(max_examples=examples(20), deadline=None)
@given(st.integers(0, 10_000), st.booleans(), st.booleans())
def test_ppo_loss_matches_loop_reference(seed, clip_value, norm_adv):
    rng = np.random.default_rng(seed)
    n = 17
    logp_old = rng.normal(size=n)
    logp = logp_old + rng.normal(scale=0.3, size=n)
    adv, v, v_old, tgt, ent = (rng.normal(size=n) for _ in range(5))
    f = lambda x: jnp.asarray(x, jnp.float32)
    total, aux = ppo_loss_terms(f(logp), f(logp_old), f(adv), f(v), f(v_old), f(tgt), f(ent), 0.2, 0.5, 0.01,
                                clip_value, norm_adv)
    ref = _ppo_ref(logp, logp_old, adv, v, v_old, tgt, ent, 0.2, 0.5, 0.01, clip_value, norm_adv)
    got = (total, aux["policy_loss"], aux["value_loss"], aux["approx_kl"], aux["clip_fraction"])
    np.testing.assert_allclose([float(x) for x in got], ref, rtol=1e-4, atol=1e-5)
    assert float(aux["approx_kl"]) >= 0


def test_log_probs_and_entropy_match_scipy():
    rng = np.random.default_rng(0)
    mean, log_std = rng.normal(size=(5, 3)), rng.normal(scale=0.5, size=(5, 3))
    u = rng.normal(size=(5, 3)) * 1.5
    f = lambda x: jnp.asarray(x, jnp.float32)
    ref_u = stats.norm.logpdf(u, mean, np.exp(log_std)).sum(-1)
    np.testing.assert_allclose(np.asarray(nets.gaussian_log_prob(f(u), f(mean), f(log_std))), ref_u, rtol=1e-5)
    ent = stats.norm(mean, np.exp(log_std)).entropy().sum(-1)
    np.testing.assert_allclose(np.asarray(nets.gaussian_entropy(f(log_std))), ent, rtol=1e-5)
    # tanh: density of a = tanh(u) by change of variables
    a = np.tanh(u)
    ref_a = ref_u - np.log(1 - a ** 2).sum(-1)
    np.testing.assert_allclose(np.asarray(nets.log_prob(f(a), f(mean), f(log_std), "tanh")), ref_a, rtol=1e-3,
                               atol=1e-3)
    # and it is a density on (-1, 1): a 1-D numerical integral is 1
    grid = np.linspace(-1 + 1e-6, 1 - 1e-6, 200_001)
    dens = np.exp(np.asarray(nets.log_prob(jnp.asarray(grid[:, None]), jnp.array([[0.3]]), jnp.array([[-0.2]]),
                                           "tanh"), np.float64))
    assert abs(np.trapezoid(dens, grid) - 1.0) < 1e-3
    np.testing.assert_array_equal(np.asarray(nets.squash(jnp.array([-2.0, 0.5, 3.0]), "clip")), [-1, 0.5, 1])
    with pytest.raises(ValueError, match="distribution"):
        nets.squash(jnp.zeros(2), "beta")


@settings(max_examples=examples(15), deadline=None)
@given(st.integers(0, 10_000), st.lists(st.sampled_from([1, 5, 40]), min_size=1, max_size=5))
def test_normalizer_merge_equals_moments_of_all_samples(seed, sizes):
    rng = np.random.default_rng(seed)
    batches = [rng.normal(loc=3.0, scale=2.0, size=(n, 3)) for n in sizes]
    s = nets.normalizer_init(3)
    for b in batches:
        s = nets.normalizer_update(s, jnp.asarray(b, jnp.float32))
    allx = np.concatenate(batches)
    np.testing.assert_allclose(np.asarray(s.mean), allx.mean(0), rtol=1e-4, atol=1e-4)
    np.testing.assert_allclose(np.asarray(s.var), allx.var(0), rtol=1e-3, atol=1e-4)
    assert float(s.count) == len(allx)
    z = np.asarray(nets.normalize(s, jnp.asarray(allx, jnp.float32)))
    np.testing.assert_allclose(z.mean(0), 0, atol=1e-3)


def test_config_validation_names_the_problem():
    with pytest.raises(ValueError, match="num_envs"):
        PPOConfig(num_envs=0)
    with pytest.raises(ValueError, match="lr_schedule"):
        PPOConfig(lr_schedule="cosine")
    with pytest.raises(ValueError, match="optimizer"):
        PPOConfig(optimizer="sgd")
    with pytest.raises(ValueError, match="divisible"):
        make_train(PPOConfig(num_envs=6, rollout_length=1, num_minibatches=4), PointGoal())
    assert PPOConfig(hidden_sizes=[8, 8]).hidden_sizes == (8, 8)
    with pytest.raises(ValueError, match="unknown hparams"):
        make_train(PPOConfig(num_envs=4, rollout_length=4, num_minibatches=2), PointGoal())._hparams({"lr": 1.0})


# ------------------------------------------------------------------ trainer semantics
SMALL = PPOConfig(num_envs=8, rollout_length=8, num_minibatches=2, update_epochs=2, hidden_sizes=(16,),
                  num_iterations=4, episode_length=6, lr_schedule="linear", learning_rate=3e-3)


@pytest.fixture(scope="module")
def TR():
    """The small trainer on the tiny env, shared by this module's trainer tests (built on first use)."""
    tr = make_train(SMALL, PointGoal())
    # count traces of the trainer's run loop from the start (chex): one per distinct length
    tr._run_jit = jax.jit(chex.assert_max_traces(tr._run, n=1), static_argnums=1, donate_argnums=0)
    return tr


HP0 = {"learning_rate": jnp.float32(3e-3), "env_params": {"goal_bonus": jnp.float32(1), "progress_scale": jnp.float32(1)}}


def _leaves(tree):
    return [np.asarray(x) for x in jax.tree_util.tree_leaves(tree)]


@pytest.mark.slow
def test_autoreset_matches_lead_wrapper_and_keeps_final_obs(TR):
    from jaxrobot.envs.wrappers import AutoResetWrapper, EpisodeWrapper, VmapWrapper

    env = TR.env
    w = VmapWrapper(AutoResetWrapper(EpisodeWrapper(env, SMALL.episode_length)))  # the dense reference
    s = w.reset(jax.random.split(jax.random.PRNGKey(3), 8))
    step = jax.jit(TR.step_batch)
    wstep = jax.jit(w.step)
    inner = jax.jit(jax.vmap(TR.episode_env.step))
    a = jnp.full((8, 2), 0.3)
    saw_trunc = False
    for _ in range(8):
        mine, final_obs = step(s, a)
        ref = wstep(s, a)
        for x, y in zip(_leaves(mine), _leaves(ref)):
            np.testing.assert_array_equal(x, y)
        np.testing.assert_array_equal(np.asarray(final_obs), np.asarray(inner(s, a).obs))
        done = np.asarray(mine.done) > 0
        saw_trunc |= bool(np.asarray(mine.info["truncated"]).any())
        if done.any():  # the new episode's obs replaced the final one
            assert not np.allclose(np.asarray(final_obs)[done], np.asarray(mine.obs)[done])
        s = ref
    assert saw_trunc


def test_trainer_starts_out_of_step_and_evaluates_whole_episodes():
    """PPOConfig.out_of_step (default on): the trainer's first resets draw every env's step counter
    start in [0, episode_length); `reset_env` (what `evaluate` runs) starts whole episodes at 0; off:
    always 0. (The init itself is checked in the slow `test_chunked_runs_...`.)"""
    cfg = PPOConfig(num_envs=64, rollout_length=2, num_minibatches=1, update_epochs=1, hidden_sizes=(4,),
                    episode_length=6)
    assert cfg.out_of_step
    keys = jax.random.split(jax.random.PRNGKey(0), 64)
    tr = make_train(cfg, PointGoal())
    t0 = np.asarray(jax.vmap(tr.episode_env.first_reset)(keys).info["t_start"])  # eager: no compile
    assert t0.min() >= 0 and t0.max() <= 5 and len(np.unique(t0)) == 6
    assert int(tr.reset_env(keys[0]).info["t_start"]) == 0
    off = make_train(dataclasses.replace(cfg, out_of_step=False), PointGoal())
    np.testing.assert_array_equal(np.asarray(jax.vmap(off.episode_env.first_reset)(keys).info["t_start"]), 0)


@pytest.mark.slow
def test_evaluation_program_is_compiled_once_for_any_episode_count():
    """evaluate runs one compiled program per batch size: 8, 20 and 3 episodes in batches of 4
    reuse it (one trace), and the per-episode results equal the traced `episodes` (lax.map over the
    same batch keys) cut to the count."""
    from jaxrobot.agents.ppo import evaluate_episodes
    from jaxrobot.agents.ppo.evaluate import episodes

    cfg = PPOConfig(num_envs=4, rollout_length=2, num_minibatches=1, update_epochs=1, hidden_sizes=(4,),
                    episode_length=5)
    tr = make_train(cfg, PointGoal())
    st_ = tr.traced_init(jax.random.PRNGKey(0))
    key = jax.random.PRNGKey(7)
    for n in (8, 20, 3):
        evaluate_episodes(tr, st_, key, num_episodes=n, batch_size=4)
    assert list(tr.eval_cache) == [(4, True)] and tr.eval_cache[(4, True)]._cache_size() == 1
    got = evaluate_episodes(tr, st_, key, num_episodes=10, batch_size=4)
    ref = jax.jit(lambda s, k: episodes(tr, s, k, 10, 4, True))(st_, key)
    for a, b in zip(jax.tree_util.tree_leaves(got), jax.tree_util.tree_leaves(ref)):
        assert a.shape == (10,)
        np.testing.assert_allclose(a, np.asarray(b), rtol=1e-6, atol=1e-6)


@pytest.mark.slow
def test_chunked_runs_equal_one_program_and_run_compiles_once(TR):
    key = jax.random.PRNGKey(0)
    s4, m4 = TR.train(key, HP0)  # init + 4 iterations in one program
    s0 = TR.init(key, HP0)
    t_start = np.asarray(s0.env_state.info["t_start"])  # out of step (the default): not all 0
    assert t_start.max() > 0 and t_start.max() < SMALL.episode_length
    s_a, m_a = TR.run(s0, 2)
    s_b, m_b = TR.run(s_a, 2)  # same length: no new trace (chex would raise)
    for x, y in zip(_leaves(s4.params) + _leaves(s4.env_state) + _leaves(s4.opt_state),
                    _leaves(s_b.params) + _leaves(s_b.env_state) + _leaves(s_b.opt_state)):
        np.testing.assert_allclose(x, y, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(m4["policy_loss"], np.concatenate([m_a["policy_loss"], m_b["policy_loss"]]),
                               rtol=1e-5, atol=1e-6)
    assert int(s_b.iteration) == 4 and float(m4["env_steps"][-1]) == 4 * 64
    # linear schedule: the learning rate decreases over the updates of the 4 iterations
    lr = np.asarray(m4["learning_rate"])
    assert np.all(np.diff(lr) < 0) and lr[0] < 3e-3
    st_ = s_b
    for _ in range(2):
        st_, _ = TR.run(st_, 2)
    assert TR._run_jit._cache_size() == 1
    assert st_.key.dtype == jnp.uint32 and int(st_.iteration) == 8


@pytest.mark.slow
def test_vmapped_sweep_equals_individual_runs_including_env_params(TR):
    seeds = jnp.array([0, 0, 1, 1])
    lrs = jnp.array([1e-3, 3e-3, 1e-3, 3e-3], jnp.float32)
    bonus = jnp.array([1.0, 2.0, 1.0, 2.0], jnp.float32)
    keys = jax.vmap(jax.random.PRNGKey)(seeds)
    hp = {"learning_rate": lrs, "env_params": {"goal_bonus": bonus, "progress_scale": jnp.ones(4)}}
    vs, vm = jax.jit(jax.vmap(TR.train))(keys, hp)
    for i in range(4):
        hpi = {"learning_rate": lrs[i], "env_params": {"goal_bonus": bonus[i], "progress_scale": jnp.float32(1)}}
        s, m = TR.train(keys[i], hpi)
        for x, y in zip(_leaves(s.params), _leaves(jax.tree_util.tree_map(lambda z: z[i], vs.params))):
            np.testing.assert_allclose(x, y, rtol=2e-4, atol=2e-5)
        np.testing.assert_allclose(np.asarray(m["mean_reward"]), np.asarray(vm["mean_reward"][i]), rtol=1e-4,
                                   atol=1e-5)
        assert float(s.env_state.pipeline_state.params["goal_bonus"][0]) == float(bonus[i])
    # different settings really give different runs
    assert not np.allclose(_leaves(vs.params)[0][0], _leaves(vs.params)[0][1])


@pytest.mark.slow
def test_training_improves_return_on_tiny_env():
    cfg = PPOConfig(num_envs=32, rollout_length=32, num_minibatches=4, update_epochs=4, learning_rate=2e-3,
                    num_iterations=20, episode_length=40, hidden_sizes=(32, 32))
    tr = make_train(cfg, PointGoal())
    s0 = tr.init(jax.random.PRNGKey(0))
    before = evaluate(tr, s0, jax.random.PRNGKey(5), num_episodes=128)
    s, m = tr.run(s0, 20)
    after = evaluate(tr, s, jax.random.PRNGKey(5), num_episodes=128)
    ret = np.asarray(m["mean_return"])
    assert np.nanmean(ret[-5:]) > np.nanmean(ret[1:4]) + 2.0, ret
    # deterministic policy on fresh episodes: mean progress ~ initial distance / step once learned
    assert after["mean_return"] > before["mean_return"] + 3.0, (before, after)
    assert after["final_distance"] < 0.5 * before["final_distance"]
    assert after["mean_episode_length"] <= cfg.episode_length
    for k in ("policy_loss", "value_loss", "entropy", "approx_kl", "clip_fraction", "grad_norm", "env_steps",
              "success_rate", "env/success", "env/distance", "mean_episode_length"):
        assert m[k].shape == (20,), k
    assert np.all(np.asarray(m["approx_kl"]) >= 0)
    # the policy: (A,) in [-1, 1], deterministic equals squashed mean
    obs = s.env_state.obs[0]
    act = tr.policy(s.policy_params, obs, jax.random.PRNGKey(0), deterministic=True)
    assert act.shape == (2,) and np.all(np.abs(np.asarray(act)) <= 1)
    sampled = tr.policy(s.policy_params, obs, jax.random.PRNGKey(0), deterministic=False)
    assert not np.allclose(np.asarray(act), np.asarray(sampled))


@pytest.mark.slow
def test_image_observations_train_one_iteration():
    cfg = PPOConfig(num_envs=2, rollout_length=2, num_minibatches=1, update_epochs=1, hidden_sizes=(8,),
                    num_iterations=1, episode_length=8)
    tr = make_train(cfg, PointGoal(PointGoalConfig(image=True)))
    s, m = tr.train(jax.random.PRNGKey(0))
    for net in ("actor", "critic"):  # each network has its own 3-layer CNN (16/32/32, 3x3) on the image
        kernels = [x.shape for p, x in jax.tree_util.tree_leaves_with_path(s.params[net])
                   if "Conv" in jax.tree_util.keystr(p) and "kernel" in jax.tree_util.keystr(p)]
        assert kernels == [(3, 3, 1, 16), (3, 3, 16, 32), (3, 3, 32, 32)], kernels
    obs = jax.tree_util.tree_map(lambda x: x[:2], s.env_state.obs)
    v = tr.critic.apply(s.params["critic"], obs)
    act = tr.policy(s.policy_params, obs)
    assert v.shape == (2,) and act.shape == (2, 2) and np.all(np.abs(np.asarray(act)) <= 1)
    assert np.isfinite(float(m["policy_loss"][0])) and float(m["grad_norm"][0]) > 0
    assert s.normalizer.mean.shape == (4,)
    # the iteration trained: both networks' parameters moved from their initial values
    s0 = tr.init(jax.random.PRNGKey(0))
    for net in ("actor", "critic"):
        moved = [not np.allclose(a, b) for a, b in zip(_leaves(s.params[net]), _leaves(s0.params[net]))]
        assert any(moved), net


@pytest.mark.slow
def test_integration_tmaze_search_few_iterations():
    env = jr.make("TMazeSearch")
    cfg = PPOConfig(num_envs=8, rollout_length=8, num_minibatches=2, update_epochs=1, hidden_sizes=(32,),
                    num_iterations=2, episode_length=16)
    tr = make_train(cfg, env)
    s, m = tr.train(jax.random.PRNGKey(0))
    assert int(s.iteration) == 2 and float(m["env_steps"][-1]) == 2 * 64
    for k in ("env/r_step", "env/r_hit", "env/target_distance", "policy_loss"):
        assert np.all(np.isfinite(np.asarray(m[k]))), k
    np.testing.assert_allclose(np.asarray(m["env/r_step"]), -env.config.step_penalty, rtol=1e-6)
    assert float(m["episodes"].sum()) >= 8  # episodes of 16 steps end within 2 * 8 steps
    # the success rate is a rate over the ended episodes where there are some, and null where none
    sr, n_ep = np.asarray(m["success_rate"]), np.asarray(m["episodes"])
    np.testing.assert_array_equal(np.isnan(sr), n_ep == 0)
    assert np.all((sr[n_ep > 0] >= 0) & (sr[n_ep > 0] <= 1))


# ------------------------------------------------------------------ value normalisation and obs scaling
from jaxrobot.agents.ppo.losses import (OBS_VAR_MIN, obs_var_for_scaling, popart_rescale,  # noqa: E402
                                        value_moments_update)


@settings(max_examples=examples(12), deadline=None)
@given(st.integers(0, 10_000), st.sampled_from([0.0, 0.1, 0.5, 1.0]))
def test_value_moments_all_history_and_ema_match_hand_loops(seed, decay):
    """decay 0: exact moments of every target seen; decay d: the EMA loop of mean and second moment
    (numpy float64 reference), the first batch taken as it is."""
    rng = np.random.default_rng(seed)
    batches = [rng.normal(loc=rng.uniform(-5, 5), scale=rng.uniform(0.1, 3), size=(4, 3)) for _ in range(4)]
    s = nets.normalizer_init(1)
    for b in batches:
        s = value_moments_update(s, jnp.asarray(b, jnp.float32), decay)
    if decay == 0.0:
        allx = np.concatenate([b.ravel() for b in batches])
        ref_m, ref_v = allx.mean(), allx.var()
    else:
        ref_m, ref_sq = batches[0].mean(), (batches[0] ** 2).mean()
        for b in batches[1:]:
            ref_m, ref_sq = (1 - decay) * ref_m + decay * b.mean(), (1 - decay) * ref_sq + decay * (b ** 2).mean()
        ref_v = ref_sq - ref_m ** 2
    np.testing.assert_allclose(float(s.mean[0]), ref_m, rtol=1e-4, atol=1e-4)
    np.testing.assert_allclose(float(s.var[0]), ref_v, rtol=1e-3, atol=1e-4)
    assert float(s.count) == 48


def test_popart_rescale_preserves_the_return_unit_output():
    # hand example: v = 2 h + 1 under (mean 0, std 1) is the return 2 h + 1; under (mean 1, std 2)
    # the layer must give (2 h + 1 - 1) / 2 = h: kernel 1, bias 0
    k, b = popart_rescale(jnp.array([[2.0]]), jnp.array([1.0]), 0.0, 1.0, 1.0, 2.0)
    np.testing.assert_allclose(np.asarray(k), [[1.0]])
    np.testing.assert_allclose(np.asarray(b), [0.0])


@pytest.mark.slow
def test_trainer_popart_keeps_the_critic_value_when_moments_move():
    """V(obs) in return units is unchanged by a moment change with the rescale, and moves without it."""
    cfg = PPOConfig(num_envs=4, rollout_length=2, num_minibatches=1, update_epochs=1, hidden_sizes=(8, 8),
                    episode_length=5, value_norm=True)
    tr = make_train(cfg, PointGoal())
    nobs = jnp.asarray(np.random.default_rng(0).normal(size=(6, 4)), jnp.float32)
    params = {"critic": tr.critic.init(jax.random.PRNGKey(1), nobs[0])}
    old = nets.normalizer_init(1).replace(mean=jnp.array([0.5]), var=jnp.array([4.0]), count=jnp.float32(10))
    new = value_moments_update(old, jnp.array([10.0, 20.0, 30.0]))
    v_old = tr.value(params["critic"], nobs, old)
    v_new = tr.value(tr._popart(params, old, new)["critic"], nobs, new)
    np.testing.assert_allclose(np.asarray(v_new), np.asarray(v_old), rtol=1e-5, atol=1e-5)
    assert not np.allclose(np.asarray(tr.value(params["critic"], nobs, new)), np.asarray(v_old), atol=1e-2)


def test_observation_dims_without_spread_are_not_blown_up():
    """A dim constant over the priming (reset) observations is divided by 1, not sqrt(1e-8): obs 0.5
    there normalises to 0.5 - mean (hand-computed), not the clip 10; spread dims are normalised."""
    np.testing.assert_allclose(np.asarray(obs_var_for_scaling(jnp.array([0.0, 1e-7, OBS_VAR_MIN, 4.0]))),
                               [1.0, 1.0, OBS_VAR_MIN, 4.0])
    tr = make_train(PPOConfig(num_envs=4, rollout_length=2, num_minibatches=1, update_epochs=1, hidden_sizes=(4,),
                              episode_length=5), PointGoal())
    reset_obs = jnp.array([[0.0, 1.0, 3.0, 0.2], [0.0, 3.0, 3.0, 0.2]])  # dims 0, 2, 3 constant
    norm = nets.normalizer_update(nets.normalizer_init(4), reset_obs)
    z = np.asarray(tr.normalize_obs(norm, jnp.array([0.5, 2.0, 3.5, 0.2])))
    np.testing.assert_allclose(z, [0.5, 0.0, 0.5, 0.0], atol=1e-6)  # dim 1: (2 - 2) / 1
    z = np.asarray(tr.normalize_obs(norm, jnp.array([0.0, 4.0, 3.0, 0.2])))
    np.testing.assert_allclose(z, [0.0, 2.0, 0.0, 0.0], atol=1e-5)  # dim 1: (4 - 2) / sqrt(1)
