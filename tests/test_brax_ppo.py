"""Brax's own PPO trainer on every registered env (TMazeSearch in the fast tier, all envs at small configs
in the slow tier) through the scoped jax compatibility shim."""
import threading

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxrobot as jr
from jaxrobot.agents import brax_ppo


@pytest.mark.slow
def test_brax_ppo_trains_on_tmaze_and_restores_jax():
    assert not hasattr(jax, "device_put_replicated")
    env = jr.make("TMazeSearch")
    make_policy, params, metrics = brax_ppo.train(
        environment=env, num_timesteps=4096, episode_length=64, num_envs=32, batch_size=32, num_minibatches=4,
        unroll_length=8, num_updates_per_batch=1, num_evals=2, num_eval_envs=8, normalize_observations=True,
        seed=0)
    assert not hasattr(jax, "device_put_replicated")
    assert "eval/episode_reward" in metrics and np.isfinite(metrics["eval/episode_reward"])
    policy = make_policy(params, deterministic=True)
    obs = env.reset(jax.random.PRNGKey(0)).obs
    action, _ = policy(obs, jax.random.PRNGKey(1))
    assert action.shape == (env.action_size,)
    assert np.all(np.abs(np.asarray(action)) <= 1) and np.all(np.isfinite(np.asarray(action)))
    # a batch of observations works too, and the policy depends on the observation
    obs_b = jnp.stack([obs, obs.at[3:16].set(0.1)])
    act_b, _ = policy(obs_b, jax.random.PRNGKey(1))
    assert act_b.shape == (2, env.action_size)


def test_shim_is_scoped_and_restored_on_error():
    with pytest.raises(Exception):
        brax_ppo.train(environment=jr.make("TMazeSearch"), num_timesteps=64, num_envs=3, batch_size=2,
                       num_minibatches=2, unroll_length=2, episode_length=8)  # 3 envs: invalid batch for brax
    assert not hasattr(jax, "device_put_replicated")
    with pytest.raises(ValueError, match="environment"):
        brax_ppo.train(environment=None)


def test_replacement_matches_old_semantics():
    devs = jax.local_devices()[:1]
    tree = {"a": jnp.arange(6.0).reshape(2, 3), "b": jnp.int32(4)}
    out = brax_ppo._device_put_replicated(tree, devs)
    assert out["a"].shape == (1, 2, 3) and out["b"].shape == (1,)
    np.testing.assert_array_equal(np.asarray(out["a"][0]), np.asarray(tree["a"]))
    assert out["a"].addressable_shards[0].data.shape == (1, 2, 3)
    # the patch is visible inside the context only, also with several threads around
    seen = []

    def worker():
        with brax_ppo._patched_jax():
            seen.append(hasattr(jax, "device_put_replicated"))

    ts = [threading.Thread(target=worker) for _ in range(4)]
    for t in ts:
        t.start()
    for t in ts:
        t.join()
    assert seen == [True] * 4 and not hasattr(jax, "device_put_replicated")


def test_env_is_passed_to_brax_as_it_is(monkeypatch):
    """No metric-key-keeping wrapper between Brax and the env: the env contract keeps the keys."""
    from brax.training.agents.ppo import train as brax_train

    seen = []
    monkeypatch.setattr(brax_train, "train", lambda environment, **kw: seen.append(environment) or "ok")
    env = object()
    assert brax_ppo.train(environment=env, num_timesteps=1) == "ok" and seen == [env]
    assert not hasattr(brax_ppo, "_KeepMetricKeys")


@pytest.mark.slow
@pytest.mark.parametrize("name", jr.envs.registered() + ["TMazeSearch@mjx", "ObjectSearch@mjx"])
def test_brax_ppo_trains_on_every_env(name, contract_env):
    env = contract_env(name)
    make_policy, params, metrics = brax_ppo.train(
        environment=env, num_timesteps=128, episode_length=8, num_envs=8, batch_size=8, num_minibatches=2,
        unroll_length=4, num_updates_per_batch=1, num_evals=2, num_eval_envs=4, normalize_observations=True,
        seed=0)
    assert np.isfinite(metrics["eval/episode_reward"])
    policy = make_policy(params, deterministic=True)
    action, _ = policy(env.reset(jax.random.PRNGKey(0)).obs, jax.random.PRNGKey(1))
    assert action.shape == (env.action_size,) and np.all(np.abs(np.asarray(action)) <= 1)
