"""PPO large-batch options against hand-computed references: minibatch_size, lr_scale, reward_scale
and value_norm (on the tiny point-goal env, float32 runs compared leaf by leaf); the CNN's patch
convolution against a float64 loop."""
import os
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

sys.path.insert(0, os.path.dirname(__file__))
from _tiny_env import PointGoal  # noqa: E402

from jaxrobot.agents.ppo import PPOConfig, make_train  # noqa: E402
from jaxrobot.agents.ppo.losses import gae, next_values  # noqa: E402

BASE = dict(num_envs=8, rollout_length=8, num_minibatches=2, update_epochs=2, hidden_sizes=(16,),
            num_iterations=4, episode_length=6, learning_rate=3e-3)
ENV = PointGoal()


def _leaves(tree):
    return [np.asarray(x) for x in jax.tree_util.tree_leaves(tree)]


def _one_iteration(cfg, hparams=None, seed=0):
    tr = make_train(cfg, ENV)
    st, m = tr.run(tr.init(jax.random.PRNGKey(seed), hparams), 1)
    return tr, st, m


def test_minibatch_size_sets_the_minibatch_count_and_lr_factor_by_hand():
    c = PPOConfig(num_envs=64, rollout_length=8, minibatch_size=128)
    assert c.num_minibatches == 4 and c.samples_per_minibatch == 128
    # a batch 4x larger keeps 128 samples per minibatch: 4x the gradient steps
    import dataclasses
    assert dataclasses.replace(c, num_envs=256).num_minibatches == 16
    assert PPOConfig(num_envs=64, rollout_length=8, num_minibatches=2, lr_scale="sqrt",
                     lr_ref_minibatch=64).lr_factor == pytest.approx(2.0)  # sqrt(256 / 64)
    assert PPOConfig(num_envs=64, rollout_length=8, num_minibatches=2, lr_scale="linear",
                     lr_ref_minibatch=64).lr_factor == pytest.approx(4.0)
    assert PPOConfig(num_envs=64, rollout_length=8, num_minibatches=2).lr_factor == 1.0
    # fewer samples than one minibatch: one minibatch of all of them
    assert PPOConfig(num_envs=8, rollout_length=8, minibatch_size=128).num_minibatches == 1
    with pytest.raises(ValueError, match="minibatch_size=100 does not split"):  # 512 // 100 = 5 parts
        PPOConfig(num_envs=64, rollout_length=8, minibatch_size=100)
    with pytest.raises(ValueError, match="lr_scale"):
        PPOConfig(lr_scale="cubic")
    with pytest.raises(ValueError, match="reward_scale"):
        PPOConfig(reward_scale=0.0)
    with pytest.raises(ValueError, match="lr_ref_minibatch"):
        PPOConfig(lr_ref_minibatch=0)


@pytest.mark.slow
def test_lr_scale_equals_the_hand_scaled_learning_rate():
    # 32 samples per minibatch, reference 8: sqrt -> x2; the run equals one at lr 2 * 3e-3
    _, a, ma = _one_iteration(PPOConfig(**BASE, lr_scale="sqrt", lr_ref_minibatch=8))
    _, b, _ = _one_iteration(PPOConfig(**{**BASE, "learning_rate": 6e-3}))
    np.testing.assert_allclose(float(ma["learning_rate"][0]), 6e-3, rtol=1e-6)
    for x, y in zip(_leaves(a.params), _leaves(b.params)):  # (at lr 3e-3 they would differ)
        np.testing.assert_allclose(x, y, rtol=1e-5, atol=1e-7)


@pytest.mark.slow
def test_reward_scale_equals_rewards_scaled_in_the_env():
    # rollouts do not depend on rewards: scaling them in the trainer or in the env's own params
    # gives the same update; the logged episode return stays in the env's units
    env_params = {"goal_bonus": jnp.float32(1.0), "progress_scale": jnp.float32(1.0)}
    scaled = {k: v * 4.0 for k, v in env_params.items()}
    _, a, ma = _one_iteration(PPOConfig(**BASE, reward_scale=4.0), {"env_params": env_params})
    _, b, mb = _one_iteration(PPOConfig(**BASE), {"env_params": scaled})
    for x, y in zip(_leaves(a.params), _leaves(b.params)):
        np.testing.assert_allclose(x, y, rtol=2e-4, atol=1e-6)
    np.testing.assert_allclose(float(ma["mean_reward"][0]) * 4.0, float(mb["mean_reward"][0]), rtol=1e-5)


@pytest.mark.slow
def test_value_norm_tracks_the_moments_of_the_value_targets():
    cfg = PPOConfig(**BASE, value_norm=True)
    tr = make_train(cfg, ENV)
    s0 = tr.init(jax.random.PRNGKey(3))
    assert s0.value_normalizer is not None and float(s0.value_normalizer.count) == 0
    # the iteration's targets, recomputed from its rollout (same key split as the trainer)
    _, k_roll, _ = jax.random.split(s0.key, 3)
    _, _, _, traj, last_v = tr.rollout(s0, k_roll)
    nv = next_values(traj["value"], last_v, traj["truncated"], traj["final_value"])
    term = traj["done"] * (1.0 - traj["truncated"])
    _, target = gae(traj["reward"], traj["value"], nv, term, traj["done"], cfg.gamma, cfg.gae_lambda)
    t = np.asarray(target, np.float64).ravel()
    s1, _ = tr.run(s0, 1)
    vn = s1.value_normalizer
    assert float(vn.count) == t.size
    np.testing.assert_allclose(float(vn.mean[0]), t.mean(), rtol=1e-4, atol=1e-6)
    np.testing.assert_allclose(float(vn.var[0]), t.var(), rtol=1e-3, atol=1e-7)
    # the critic's output is mapped back to return units: value = out * std + mean
    obs = s1.env_state.obs
    nobs = jnp.clip((obs - s1.normalizer.mean) / jnp.sqrt(s1.normalizer.var + 1e-8), -cfg.obs_clip, cfg.obs_clip)
    out = np.asarray(tr.critic.apply(s1.params["critic"], nobs))
    np.testing.assert_allclose(np.asarray(tr.value(s1.params["critic"], nobs, vn)),
                               out * np.sqrt(float(vn.var[0]) + 1e-8) + float(vn.mean[0]), rtol=1e-5, atol=1e-6)


@pytest.mark.slow
def test_value_norm_off_keeps_the_train_state_layout():
    tr = make_train(PPOConfig(**BASE), ENV)
    s = tr.init(jax.random.PRNGKey(0))
    assert s.value_normalizer is None
    on = make_train(PPOConfig(**BASE, value_norm=True), ENV).init(jax.random.PRNGKey(0))
    assert len(jax.tree_util.tree_leaves(on)) == len(jax.tree_util.tree_leaves(s)) + 3


def _conv_ref(x, k, b, stride):
    """float64 loops: NHWC 'SAME' convolution (TensorFlow's padding rule) of x (N, H, W, C) with
    kernel k (kh, kw, C, O), bias b (O,)."""
    n, h, w, _ = x.shape
    kh, kw, _, o = k.shape
    oh, ow = -(-h // stride), -(-w // stride)
    ph = max((oh - 1) * stride + kh - h, 0) // 2
    pw = max((ow - 1) * stride + kw - w, 0) // 2
    out = np.zeros((n, oh, ow, o))
    for i in range(oh):
        for j in range(ow):
            for a in range(kh):
                for c in range(kw):
                    y, xx = i * stride + a - ph, j * stride + c - pw
                    if 0 <= y < h and 0 <= xx < w:
                        out[:, i, j] += x[:, y, xx] @ k[a, c]
    return out + b


def test_patch_conv_equals_the_convolution_and_the_cnn_impls_agree():
    from jaxrobot.agents.ppo.networks import CNNEncoder, PatchConv, conv_impl
    x = np.asarray(jax.random.uniform(jax.random.PRNGKey(1), (3, 7, 10, 2)), np.float64)
    m = PatchConv(5, (3, 3), (2, 2), kernel_init=jax.nn.initializers.normal(1.0))
    p = m.init(jax.random.PRNGKey(0), jnp.asarray(x, jnp.float32))
    p = jax.tree_util.tree_map(lambda v: v + 0.1, p)  # a non-zero bias too
    k, b = np.asarray(p["params"]["kernel"], np.float64), np.asarray(p["params"]["bias"], np.float64)
    np.testing.assert_allclose(np.asarray(m.apply(p, jnp.asarray(x, jnp.float32))), _conv_ref(x, k, b, 2),
                               rtol=1e-5, atol=1e-5)
    img = jax.random.uniform(jax.random.PRNGKey(2), (2, 3, 8, 8, 1))  # extra leading axes
    a, c = CNNEncoder(impl="xla"), CNNEncoder(impl="patches")
    pa = jax.jit(a.init)(jax.random.PRNGKey(0), img)
    assert jax.tree_util.tree_structure(pa) == jax.tree_util.tree_structure(jax.eval_shape(c.init, jax.random.PRNGKey(0), img))
    np.testing.assert_allclose(np.asarray(jax.jit(a.apply)(pa, img)), np.asarray(jax.jit(c.apply)(pa, img)),
                               rtol=1e-5, atol=1e-5)
    assert conv_impl("auto") == ("patches" if jax.default_backend() == "cpu" else "xla")
    with pytest.raises(ValueError, match="conv impl"):
        conv_impl("fft")
