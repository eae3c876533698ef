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


def test_vector_env_reset_seed_is_reproducible(env):
    a = VectorEnv(env, 2).reset(seed=7)[0]
    b = VectorEnv(env, 2).reset(seed=7)[0]
    np.testing.assert_array_equal(a, b)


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
