"""Episodes out of step (`EpisodeWrapper(out_of_step=True)`): the first episodes' step counters start
uniformly in [0, episode_length), later episodes start at 0, the env's own reset is unchanged, and a
batch's ended-episode count per rollout is stationary from the first rollout on (it comes in waves
without the option). The PPO trainer uses it at init (`PPOConfig.out_of_step`), evaluation does not."""
from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy import stats

from _hyp import examples
from _tiny_env import PointGoal, PointGoalConfig
from jaxrobot.envs import wrappers as W


_TINY = PointGoal(PointGoalConfig(episode_length=40))


@settings(max_examples=examples(12), deadline=None)
@given(st.integers(0, 2**31 - 1), st.sampled_from([1, 2, 7, 40]))
def test_first_reset_starts_uniformly_and_keeps_the_env_reset(seed, length):
    """t_start ~ U{0, ..., L-1} (chi-square against the uniform law at B = 4,000); the env part of
    the state (world, start, obs) equals a plain reset of the same key; `reset` starts at 0.
    (Eager: cheaper than compiling per length.)"""
    keys = jax.random.split(jax.random.PRNGKey(seed), 4000)
    ep = W.EpisodeWrapper(_TINY, length, out_of_step=True)
    s, r = jax.vmap(ep.first_reset)(keys), jax.vmap(ep.reset)(keys)
    t0 = np.asarray(s.info["t_start"])
    assert t0.dtype == np.int32 and t0.min() >= 0 and t0.max() <= length - 1
    np.testing.assert_array_equal(np.asarray(r.info["t_start"]), 0)
    for x, y in zip(jax.tree_util.tree_leaves((s.pipeline_state, s.obs)),
                    jax.tree_util.tree_leaves((r.pipeline_state, r.obs))):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    if length > 1:
        counts = np.bincount(t0, minlength=length)
        assert stats.chisquare(counts).pvalue > 1e-4, counts
    # the option off: the first reset is the plain one
    off = W.EpisodeWrapper(_TINY, length, out_of_step=False)
    np.testing.assert_array_equal(np.asarray(jax.vmap(off.first_reset)(keys[:8]).info["t_start"]), 0)
    with pytest.raises(ValueError, match="episode_length"):
        W.EpisodeWrapper(_TINY, 0, out_of_step=True)


B, ROLLOUT, ROLLOUTS, LIMIT = 4096, 8, 20, 40


@functools.lru_cache(maxsize=None)
def _rollout(out_of_step: bool):
    """A uniform random policy on the tiny env (40-step limit) through `wrap(out_of_step=True)`,
    B envs, ROLLOUTS x ROLLOUT steps; without the option the first t_start are set to 0 (the same
    compiled program serves both). Returns numpy (t_start (B,), done (T, B), truncated (T, B))."""
    w, fn = _rollout_jit()
    k0, k1 = jax.random.split(jax.random.PRNGKey(1))
    s = w.reset(jax.random.split(k0, B))
    if not out_of_step:
        s = s.replace(info={**s.info, "t_start": jnp.zeros_like(s.info["t_start"])})
    done, trunc = fn(s, k1)
    return np.asarray(s.info["t_start"]), np.asarray(done) > 0, np.asarray(trunc) > 0


@functools.lru_cache(maxsize=None)
def _rollout_jit():
    """(the wrapped env, its jitted rollout), built and compiled once for both uses."""
    w = W.wrap(_TINY, out_of_step=True, reset_slots=B)  # whole-batch resets: the smallest program

    @jax.jit
    def run(s, key):
        def one(s, k):
            s = w.step(s, jax.random.uniform(k, (B, 2), minval=-1, maxval=1))
            return s, (s.done, s.info["truncated"])

        return jax.lax.scan(one, s, jax.random.split(key, ROLLOUT * ROLLOUTS))[1]

    return w, run


def test_time_outs_come_at_limit_minus_t_start_then_every_limit_steps():
    """Per env (B = 4,096): its first episode ends at step <= 40 - t_start, and exactly there when it
    is a time-out (a success on that very step is not one); every later episode lasts <= 40 steps,
    exactly 40 when a time-out (a count of the episode boundaries)."""
    t0, done, trunc = _rollout(True)
    assert len(np.unique(t0)) == LIMIT
    n_checked = 0
    for b in range(0, B, 7):
        ends = np.nonzero(done[:, b])[0] + 1  # steps (from 1) at which an episode ended
        assert len(ends) >= 1
        lengths = np.diff(np.concatenate([[0], ends]))
        limits = np.array([LIMIT - t0[b]] + [LIMIT] * (len(ends) - 1))
        assert np.all(lengths <= limits), (b, t0[b], ends)
        cut = trunc[ends - 1, b]
        assert np.all(lengths[cut] == limits[cut]) and not np.any(cut[lengths < limits]), (b, t0[b], ends)
        n_checked += int(trunc[ends[0] - 1, b])
    assert n_checked > 100  # many first episodes really were cut at 40 - t_start


def test_ended_episodes_per_rollout_are_stationary_out_of_step_and_in_waves_without():
    """B = 4,096, rollouts 1 to 20 of 8 steps (a 40-step limit): out of step, every rollout's ended
    count is within a factor 2 of the first's (the mean rate B * 8 / E[length]); in step, the first
    rollout sees only the few early successes and the fifth the whole first cohort's time-outs."""
    on = _rollout(True)[1].reshape(ROLLOUTS, ROLLOUT, B).sum((1, 2))
    assert on.min() > 0 and on.max() <= 2 * on[0] and on.min() >= on[0] / 2, on
    off = _rollout(False)[1].reshape(ROLLOUTS, ROLLOUT, B).sum((1, 2))
    assert off[4] > 4 * max(off[0], 1), off  # the lockstep wave the option removes
    assert off.max() > 2 * off.min()
