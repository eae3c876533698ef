"""Brax's own PPO trainer through the scoped jax compatibility shim: it runs on TMazeSearch and on
every registered env at small configs (shapes, jax restored), and it learns the tiny point-goal env
(return up on fresh evaluation episodes)."""
import os
import sys
import threading

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxrobot as jr
from jaxrobot.agents import brax_ppo

sys.path.insert(0, os.path.dirname(__file__))
from _tiny_env import PointGoal  # noqa: E402


@pytest.mark.slow
def test_brax_ppo_runs_on_tmaze_and_restores_jax():
    """A short Brax PPO run on TMazeSearch (too short to learn): the shim is gone afterwards, the
    trainer took gradient steps (its training losses are reported), the policy maps observations to
    actions in [-1, 1] and depends on the observation."""
    assert not hasattr(jax, "device_put_replicated")
    env = jr.make("TMazeSearch")
    make_policy, params, metrics = brax_ppo.train(
        environment=env, num_timesteps=4096, episode_length=64, num_envs=32, batch_size=32, num_minibatches=4,
        unroll_length=8, num_updates_per_batch=1, num_evals=2, num_eval_envs=8, normalize_observations=True,
        seed=0)
    assert not hasattr(jax, "device_put_replicated")
    assert "eval/episode_reward" in metrics and np.isfinite(metrics["eval/episode_reward"])
    assert np.isfinite(metrics["training/policy_loss"]) and metrics["training/total_loss"] != 0
    policy = make_policy(params, deterministic=True)
    obs = env.reset(jax.random.PRNGKey(0)).obs
    action, _ = policy(obs, jax.random.PRNGKey(1))
    assert action.shape == (env.action_size,)
    assert np.all(np.abs(np.asarray(action)) <= 1) and np.all(np.isfinite(np.asarray(action)))
    # a batch of observations works too, and the policy depends on the observation
    obs_b = jnp.stack([obs, obs.at[3:16].set(0.1)])
    act_b, _ = policy(obs_b, jax.random.PRNGKey(1))
    assert act_b.shape == (2, env.action_size)
    assert not np.allclose(np.asarray(act_b[0]), np.asarray(act_b[1]))


@pytest.mark.slow
def test_brax_ppo_learns_the_tiny_env():
    """Brax's PPO on the point-goal env (dense progress reward): the mean return of Brax's own
    evaluation episodes (deterministic policy, fresh episodes) rises from about 0 (the untrained
    policy at step 0) by more than 3 (a learned policy earns about 10 x the start-goal distance)."""
    seen = []
    brax_ppo.train(environment=PointGoal(), num_timesteps=30_000, episode_length=40, num_envs=64, batch_size=64,
                   num_minibatches=4, unroll_length=10, num_updates_per_batch=4, learning_rate=3e-3,
                   num_evals=3, num_eval_envs=64, normalize_observations=True, seed=0,
                   progress_fn=lambda step, m: seen.append((step, float(m["eval/episode_reward"]))))
    (s0, r0), (s1, r1) = seen[0], seen[-1]
    assert s0 == 0 and s1 >= 30_000
    assert r1 > r0 + 3.0, seen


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
def test_brax_ppo_runs_on_every_env(name, contract_env):
    """128 env steps of Brax PPO on every env (too few to learn): it runs through the shim, reports
    its training losses and gives a policy of the env's action shape in [-1, 1]."""
    env = contract_env(name)
    make_policy, params, metrics = brax_ppo.train(
        environment=env, num_timesteps=128, episode_length=8, num_envs=8, batch_size=8, num_minibatches=2,
        unroll_length=4, num_updates_per_batch=1, num_evals=2, num_eval_envs=4, normalize_observations=True,
        seed=0)
    assert np.isfinite(metrics["eval/episode_reward"]) and np.isfinite(metrics["training/total_loss"])
    policy = make_policy(params, deterministic=True)
    action, _ = policy(env.reset(jax.random.PRNGKey(0)).obs, jax.random.PRNGKey(1))
    assert action.shape == (env.action_size,) and np.all(np.abs(np.asarray(action)) <= 1)
