"""The Stable-Baselines3-equivalent PPO options against references written out from torch's and SB3's
formulas: torch.optim.RMSprop's defaults (`optimizer="rmsprop_torch"`), SB3's loss conventions and
torch's `clip_grad_norm_` (`loss_convention="sb3"`), SB3's MlpPolicy initialisation, and a whole
trainer iteration whose first RMSprop step has the size torch's formula predicts."""
import math
import os
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from _hyp import examples

sys.path.insert(0, os.path.dirname(__file__))
from _tiny_env import PointGoal  # noqa: E402

from jaxrobot.agents.ppo import PPOConfig, make_train  # noqa: E402
from jaxrobot.agents.ppo import networks as nets  # noqa: E402
from jaxrobot.agents.ppo.losses import ppo_loss_terms  # noqa: E402
from jaxrobot.agents.ppo.train import clip_coefficient, optimizer_transform  # noqa: E402


# ------------------------------------------------------------------ references (float64 numpy)
def _torch_rmsprop_ref(params, grads_seq, lr, alpha=0.99, eps=1e-8):
    """torch.optim.RMSprop (momentum 0, centered False, weight_decay 0), as its docs write it:
    v <- alpha v + (1 - alpha) g^2;  p <- p - lr g / (sqrt(v) + eps); v starts at 0."""
    p = params.astype(np.float64).copy()
    v = np.zeros_like(p)
    for g in grads_seq:
        v = alpha * v + (1 - alpha) * g * g
        p = p - lr * g / (np.sqrt(v) + eps)
    return p


def _sb3_loss_ref(logp, logp_old, adv, v, tgt, eps, vf):
    """SB3 PPO.train for one minibatch (ent_coef 0, no value clipping): advantages normalised with
    torch's unbiased std when the batch has more than one sample; value loss F.mse_loss."""
    a = adv.copy()
    if len(a) > 1:
        a = (a - a.mean()) / (a.std(ddof=1) + 1e-8)
    ratio = np.exp(logp - logp_old)
    pl = -np.mean(np.minimum(ratio * a, np.clip(ratio, 1 - eps, 1 + eps) * a))
    vl = np.mean((tgt - v) ** 2)
    return pl + vf * vl, pl, vl


def _torch_clip_ref(norm, max_norm):
    """torch.nn.utils.clip_grad_norm_: clip_coef = max_norm / (total_norm + 1e-6), clamped at 1."""
    return min(max_norm / (norm + 1e-6), 1.0)


# ------------------------------------------------------------------ RMSprop
@settings(max_examples=examples(12), deadline=None)
@given(st.integers(0, 10_000), st.sampled_from([1e-4, 3e-4, 1e-2]))
def test_rmsprop_torch_matches_torch_formula(seed, lr):
    rng = np.random.default_rng(seed)
    p0 = {"a": rng.normal(size=(3, 4)), "b": rng.normal(size=(5,))}
    # gradients spanning many scales, including exact zeros (where eps outside the sqrt matters)
    grads = [{k: rng.normal(size=v.shape) * 10.0 ** rng.integers(-9, 2, size=v.shape)
              * (rng.random(v.shape) > 0.2) for k, v in p0.items()} for _ in range(6)]
    opt = optimizer_transform(PPOConfig(optimizer="rmsprop_torch"))
    p = jax.tree_util.tree_map(lambda x: jnp.asarray(x, jnp.float32), p0)
    s = opt.init(p)
    for g in grads:
        u, s = opt.update(jax.tree_util.tree_map(lambda x: jnp.asarray(x, jnp.float32), g), s, p)
        p = jax.tree_util.tree_map(lambda x, d: x - lr * d, p, u)  # the trainer's step: p - lr * direction
    for k in p0:
        ref = _torch_rmsprop_ref(p0[k], [g[k] for g in grads], lr)
        np.testing.assert_allclose(np.asarray(p[k]), ref, rtol=1e-5, atol=1e-6)


def test_rmsprop_torch_first_step_hand_computed():
    # one step from v = 0: v = 0.01 g^2, update g / (0.1 |g| + 1e-8)
    opt = optimizer_transform(PPOConfig(optimizer="rmsprop_torch"))
    g = jnp.array([2.0, -0.5, 0.0, 1e-7], jnp.float32)
    u, _ = opt.update(g, opt.init(jnp.zeros(4)))
    want = [2.0 / (0.2 + 1e-8), -0.5 / (0.05 + 1e-8), 0.0, 1e-7 / (1e-8 + 1e-8)]  # last: 5.0 (eps outside)
    np.testing.assert_allclose(np.asarray(u), want, rtol=1e-5)
    # the existing "rmsprop" (eps 1e-5 inside the sqrt) differs exactly where torch's eps matters
    u_in, _ = optimizer_transform(PPOConfig(optimizer="rmsprop")).update(g, optimizer_transform(
        PPOConfig(optimizer="rmsprop")).init(jnp.zeros(4)))
    np.testing.assert_allclose(float(u_in[3]), 1e-7 / math.sqrt(1e-16 + 1e-5), rtol=1e-4)


# ------------------------------------------------------------------ loss and clipping conventions
@settings(max_examples=examples(20), deadline=None)
@given(st.integers(0, 10_000), st.integers(2, 40))
def test_sb3_loss_convention_matches_sb3_formulas(seed, n):
    rng = np.random.default_rng(seed)
    logp_old = rng.normal(size=n)
    logp = logp_old + rng.normal(scale=0.3, size=n)
    adv, v, tgt = (rng.normal(size=n) * 3 for _ in range(3))
    f = lambda x: jnp.asarray(x, jnp.float32)  # noqa: E731
    total, aux = ppo_loss_terms(f(logp), f(logp_old), f(adv), f(v), f(v), f(tgt), f(np.zeros(n)), 0.2, 0.5, 0.0,
                                False, True, sb3=True)
    ref = _sb3_loss_ref(logp, logp_old, adv, v, tgt, 0.2, 0.5)
    np.testing.assert_allclose([float(total), float(aux["policy_loss"]), float(aux["value_loss"])], ref,
                               rtol=2e-4, atol=1e-5)
    # the default convention halves the value loss (and uses the population std)
    _, aux0 = ppo_loss_terms(f(logp), f(logp_old), f(adv), f(v), f(v), f(tgt), f(np.zeros(n)), 0.2, 0.5, 0.0)
    np.testing.assert_allclose(float(aux0["value_loss"]), 0.5 * ref[2], rtol=1e-5)


def test_sb3_loss_single_sample_is_not_normalised():
    f = lambda x: jnp.asarray([x], jnp.float32)  # noqa: E731
    # logp = logp_old: ratio 1, policy loss = -A (raw, 2.5) ; value loss (3 - 1)^2 = 4
    total, aux = ppo_loss_terms(f(0.0), f(0.0), f(2.5), f(1.0), f(1.0), f(3.0), f(0.0), 0.2, 0.5, 0.0, sb3=True)
    assert float(aux["policy_loss"]) == pytest.approx(-2.5)
    assert float(aux["value_loss"]) == pytest.approx(4.0)
    assert float(total) == pytest.approx(-2.5 + 0.5 * 4.0)


@pytest.mark.parametrize("norm", [0.0, 1e-7, 0.3, 0.5, 0.5000001, 2.0, 1e4])
def test_sb3_clip_coefficient_is_torch_clip_grad_norm(norm):
    got = float(clip_coefficient(jnp.float32(norm), jnp.float32(0.5), "sb3"))
    assert got == pytest.approx(_torch_clip_ref(norm, 0.5), rel=1e-6)
    default = float(clip_coefficient(jnp.float32(norm), jnp.float32(0.5)))
    assert default == pytest.approx(min(1.0, 0.5 / max(norm, 1e-12)), rel=1e-6)
    assert float(clip_coefficient(jnp.float32(norm), jnp.float32(0.0), "sb3")) == 1.0  # <= 0: no clip


def test_config_rejects_unknown_optimizer_and_convention():
    with pytest.raises(ValueError, match="optimizer"):
        PPOConfig(optimizer="sgd")
    with pytest.raises(ValueError, match="loss_convention"):
        PPOConfig(loss_convention="torch")


# ------------------------------------------------------------------ SB3 MlpPolicy initialisation
def test_actor_critic_init_is_sb3_mlp_policy():
    """SB3 ActorCriticPolicy (ortho_init): orthogonal weights with gain sqrt(2) in the 64-64 tanh
    layers, 0.01 for the action net, 1 for the value net, zero biases, log_std 0, separate pi / vf."""
    obs = jnp.zeros((22,))
    actor = nets.Actor(2, (64, 64), "tanh", 0.0)
    critic = nets.Critic((64, 64), "tanh")
    pa = actor.init(jax.random.PRNGKey(0), obs)["params"]
    pc = critic.init(jax.random.PRNGKey(1), obs)["params"]
    np.testing.assert_array_equal(np.asarray(pa["log_std"]), [0.0, 0.0])

    def dense(p):
        mlp = p["_Trunk_0"]["MLP_0"]
        return [mlp[f"Dense_{i}"] for i in range(3)]

    for layers, head_gain in ((dense(pa), 0.01), (dense(pc), 1.0)):
        for layer, gain in zip(layers, (math.sqrt(2), math.sqrt(2), head_gain)):
            w = np.asarray(layer["kernel"], np.float64)  # (in, out)
            np.testing.assert_array_equal(np.asarray(layer["bias"]), 0.0)
            small = w.T @ w if w.shape[0] >= w.shape[1] else w @ w.T  # the orthonormal side
            np.testing.assert_allclose(small, gain ** 2 * np.eye(small.shape[0]), atol=1e-5 * max(1, gain ** 2))
        assert [np.asarray(x["kernel"]).shape[1] for x in layers[:2]] == [64, 64]


# ------------------------------------------------------------------ a whole trainer iteration
@pytest.mark.slow
def test_trainer_first_rmsprop_torch_step_has_torch_size():
    """One iteration, one epoch, one minibatch: every parameter moves by lr * g / (0.1 |g| + 1e-8),
    i.e. 10 lr for |g| >> 1e-7 and never more (torch RMSprop's first step), whatever the clip did."""
    lr = 3e-4
    cfg = PPOConfig(num_envs=8, rollout_length=16, num_minibatches=1, update_epochs=1, learning_rate=lr,
                    optimizer="rmsprop_torch", loss_convention="sb3", normalize_obs=False, distribution="clip",
                    num_iterations=1, episode_length=20)
    tr = make_train(cfg, PointGoal())
    s0 = tr.init(jax.random.PRNGKey(0))
    p0 = jax.tree_util.tree_map(np.asarray, s0.params)
    s1, m = tr.run(s0, 1)
    d = np.concatenate([np.abs(np.asarray(a) - b).ravel()
                        for a, b in zip(jax.tree_util.tree_leaves(s1.params), jax.tree_util.tree_leaves(p0))])
    moved = d[d > 1e-9]
    assert moved.size > 0.9 * d.size
    np.testing.assert_allclose(np.median(moved), 10 * lr, rtol=1e-2)  # small |g| move slightly less
    assert np.mean(np.abs(moved / (10 * lr) - 1) < 1e-2) > 0.5
    assert np.all(moved <= 10 * lr * (1 + 1e-4))
    assert float(m["grad_norm"][0]) > 0
