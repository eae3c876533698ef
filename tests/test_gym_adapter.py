"""Gymnasium adapters: spaces, reset/step shapes, truncation and termination flags, final_obs, and
Gymnasium's own env checker."""
import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")

import jaxrobot as jr  # noqa: E402
from jaxrobot.envs.gym_adapter import GymEnv, VectorEnv  # noqa: E402


@pytest.fixture(scope="module")
def env():
    return jr.make("TMazeSearch", episode_length=5)


@pytest.mark.slow
def test_vector_env_truncates_and_autoresets(env):
    v = VectorEnv(env, 3, seed=1)
    obs, info = v.reset(seed=2)
    assert obs.shape == (3, env.observation_size) and obs.dtype == np.float32
    assert v.action_space.shape == (3, env.action_size)
    assert v.single_observation_space.contains(obs[0])
    for t in range(1, 6):
        obs2, r, term, trunc, info = v.step(np.zeros((3, 2), np.float32))
        assert r.shape == (3,) and term.dtype == bool
        if t < 5:
            assert not trunc.any() and not term.any()
    assert trunc.all() and not term.any()  # standing still never reaches the target: time limit
    assert info["_final_obs"].all()
    final = np.stack([np.asarray(x, np.float32) for x in info["final_obs"]])
    assert final.shape == obs2.shape and np.all(np.isfinite(final))
    with pytest.raises(ValueError, match="actions must have shape"):
        v.step(np.zeros((2, 2)))


@pytest.mark.slow
def test_vector_env_reset_seed_is_reproducible(env):
    a = VectorEnv(env, 2).reset(seed=7)[0]
    b = VectorEnv(env, 2).reset(seed=7)[0]
    np.testing.assert_array_equal(a, b)


@pytest.mark.slow
def test_gym_env_passes_gymnasium_checker(env):
    from gymnasium.utils.env_checker import check_env

    g = GymEnv(env)
    check_env(g, skip_render_check=True)
    obs, _ = g.reset(seed=0)
    total = 0
    for _ in range(5):
        obs, r, term, trunc, info = g.step(g.action_space.sample())
        total += 1
        if term or trunc:
            break
    assert trunc or term
    assert "success" in info and obs.shape == (env.observation_size,)
    img = g.render()
    assert img.ndim == 3 and img.shape[2] == 3


@pytest.mark.parametrize("bad", [0, -3, 2.5, True])
def test_episode_length_must_be_a_positive_integer(env, bad):
    for make in (lambda: GymEnv(env, episode_length=bad), lambda: VectorEnv(env, 2, episode_length=bad)):
        with pytest.raises(ValueError, match=r"episode_length must be an integer >= 1 \(steps\).*got"):
            make()
    assert GymEnv(env, episode_length=None)._ep.episode_length == env.config.episode_length == 5
    assert GymEnv(env, episode_length=3)._ep.episode_length == 3


def test_observation_space_carries_the_spec_bounds(env):
    g = GymEnv(env)
    lo, hi = env.observation_spec.bounds()
    np.testing.assert_array_equal(g.observation_space.low, lo.astype(np.float32))
    np.testing.assert_array_equal(g.observation_space.high, hi.astype(np.float32))
    # by hand: the detector box and the 13 scaled ranges in [0, 1], theta in [-pi, pi], odometry x, y open
    assert np.all(g.observation_space.low[:4] == 0) and np.all(g.observation_space.high[:4] == 1)
    assert np.all(g.observation_space.low[7:20] == 0) and np.all(g.observation_space.high[7:20] == 1)
    assert g.observation_space.high[6] == np.float32(np.pi) and np.isinf(g.observation_space.high[4:6]).all()
    assert g.observation_space.high[20] == pytest.approx(env.config.max_speed, rel=2e-4)
    v = VectorEnv(env, 2)
    assert v.single_observation_space == g.observation_space
    assert v.single_action_space == g.action_space
    assert np.all(g.action_space.low == -1) and np.all(g.action_space.high == 1)


@pytest.mark.slow
def test_vector_env_final_obs_comes_from_the_one_jitted_step(env):
    """The finished episodes' last observation equals an independent EpisodeWrapper step from the same
    state, and episode-ending steps reuse the single compiled step (no second, unjitted path)."""
    import jax

    from jaxrobot.envs.wrappers import EpisodeWrapper

    v = VectorEnv(env, 2, episode_length=2, seed=3)
    v.reset(seed=4)
    a = np.array([[0.3, -0.2], [-0.5, 0.9]], np.float32)
    v.step(a)
    prev = v._state
    obs, r, term, trunc, info = v.step(a)
    assert trunc.all() and info["_final_obs"].all()
    ref = jax.jit(jax.vmap(EpisodeWrapper(env, 2).step))(prev, a)
    np.testing.assert_array_equal(np.stack(info["final_obs"]).astype(np.float32), np.asarray(ref.obs))
    assert not np.array_equal(np.asarray(ref.obs), obs)  # the returned obs is the new episode's
    assert v._step._cache_size() == 1
