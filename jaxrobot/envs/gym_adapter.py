"""Gymnasium adapters (optional extra `gym`: `pip install -e ".[gym]"`), so that Stable-Baselines3
and other Gymnasium users can drive jaxrobot envs.

- `VectorEnv(env, num_envs)`: a `gymnasium.vector.VectorEnv` of `num_envs` robots stepped as one
  jitted, vmapped call (numpy in, numpy out). Episodes end by termination (target reached) or
  truncation (`episode_length`); finished sub-envs restart at once with a fresh world and start
  (Gymnasium's "same-step" autoreset: the returned obs is the new episode's first obs and
  `info["final_obs"]` holds the finished episode's last obs, as SB3 expects).
- `GymEnv(env)`: a single `gymnasium.Env` (batch of one), e.g. for `stable_baselines3.common.env_util
  .make_vec_env(lambda: GymEnv(jr.make("TMazeSearch")), n_envs=8)`.

Observations: the env's flat float32 vector (dict observations with images become a
`gymnasium.spaces.Dict` of "vector" and "image"). Actions: Box [-1, 1]^action_size.
"""
from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

try:
    import gymnasium as gym
    from gymnasium import spaces
except ImportError as e:  # pragma: no cover - exercised only without the extra
    raise ImportError("jaxrobot.envs.gym_adapter needs gymnasium: pip install -e \".[gym]\"") from e

from ..viz import draw_robots, draw_world
from .wrappers import AutoResetWrapper, EpisodeWrapper, VmapWrapper

__all__ = ["VectorEnv", "GymEnv"]


def _space(obs):
    if isinstance(obs, dict):
        return spaces.Dict({k: _space(v) for k, v in obs.items()})
    return spaces.Box(-np.inf, np.inf, shape=tuple(obs.shape), dtype=np.float32)


def _np(tree):
    return jax.tree_util.tree_map(lambda x: np.asarray(x), tree)


class VectorEnv(gym.vector.VectorEnv):
    """`num_envs` copies of a jaxrobot env as one Gymnasium vector env (see module docstring)."""

    metadata = {"autoreset_mode": gym.vector.AutoresetMode.SAME_STEP} if hasattr(gym.vector, "AutoresetMode") else {}

    def __init__(self, env, num_envs: int, episode_length: int | None = None, seed: int = 0):
        if num_envs < 1:
            raise ValueError(f"VectorEnv: num_envs must be >= 1, got {num_envs}")
        self.jax_env = env
        self.num_envs = int(num_envs)
        ep = int(episode_length or env.config.episode_length)
        self._env = VmapWrapper(AutoResetWrapper(EpisodeWrapper(env, ep)))
        self._reset = jax.jit(self._env.reset)
        self._step = jax.jit(self._env.step)
        self._key = jax.random.PRNGKey(seed)
        probe = jax.eval_shape(env.reset, jax.random.PRNGKey(0)).obs
        self.single_observation_space = _space(probe)
        self.single_action_space = spaces.Box(-1.0, 1.0, shape=(env.action_size,), dtype=np.float32)
        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space, self.num_envs)
        self.action_space = gym.vector.utils.batch_space(self.single_action_space, self.num_envs)
        self._state = None

    def reset(self, *, seed: int | None = None, options=None):
        """(obs (num_envs, ...), info {}) of fresh episodes."""
        if seed is not None:
            self._key = jax.random.PRNGKey(int(seed))
        self._key, k = jax.random.split(self._key)
        self._state = self._reset(jax.random.split(k, self.num_envs))
        return _np(self._state.obs), {}

    def step(self, actions):
        """(obs, reward (num_envs,), terminated, truncated, info) for actions (num_envs, A)."""
        if self._state is None:
            raise RuntimeError("VectorEnv.step called before reset")
        a = np.asarray(actions, np.float32)
        if a.shape != (self.num_envs, self.single_action_space.shape[0]):
            raise ValueError(f"VectorEnv.step: actions must have shape ({self.num_envs}, "
                             f"{self.single_action_space.shape[0]}), got {np.shape(actions)}")
        prev = self._state
        s = self._step(prev, jnp.asarray(a))
        self._state = s
        done = np.asarray(s.done) > 0
        truncated = done & (np.asarray(s.info["truncated"]) > 0)
        terminated = done & ~truncated
        info = {k: np.asarray(v) for k, v in s.metrics.items()}
        if done.any():
            # the finished episodes' last observation (before the fresh reset replaced it)
            final = self._final_obs(prev, jnp.asarray(a))
            info["final_obs"] = np.array([final[i] if done[i] else None for i in range(self.num_envs)],
                                         dtype=object)
            info["_final_obs"] = done
        return _np(s.obs), np.asarray(s.reward, np.float32), terminated, truncated, info

    def _final_obs(self, prev, actions):
        inner = self._env.env.env  # EpisodeWrapper (no auto-reset)
        s = jax.vmap(inner.step)(prev, actions)
        obs = _np(s.obs)
        if isinstance(obs, dict):
            return [{k: v[i] for k, v in obs.items()} for i in range(self.num_envs)]
        return list(obs)

    def close_extras(self, **kwargs):
        self._state = None


class GymEnv(gym.Env):
    """One jaxrobot env as a `gymnasium.Env` (terminated: target reached; truncated: time limit)."""

    metadata = {"render_modes": ["rgb_array"]}

    def __init__(self, env, episode_length: int | None = None, seed: int = 0, render_mode: str | None = None):
        self.observation_space = _space(jax.eval_shape(env.reset, jax.random.PRNGKey(0)).obs)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(env.action_size,), dtype=np.float32)
        self.render_mode = render_mode
        self._ep = EpisodeWrapper(env, int(episode_length or env.config.episode_length))
        self._reset1 = jax.jit(self._ep.reset)
        self._step1 = jax.jit(self._ep.step)
        self._key = jax.random.PRNGKey(seed)
        self._s = None

    def reset(self, *, seed: int | None = None, options=None):
        super().reset(seed=seed)
        if seed is not None:
            self._key = jax.random.PRNGKey(int(seed))
        self._key, k = jax.random.split(self._key)
        self._s = self._reset1(k)
        return _np(self._s.obs), {}

    def step(self, action):
        if self._s is None:
            raise RuntimeError("GymEnv.step called before reset")
        a = np.asarray(action, np.float32).reshape(-1)
        self._s = self._step1(self._s, jnp.asarray(a))
        done = float(self._s.done) > 0
        truncated = done and float(self._s.info["truncated"]) > 0
        info = {k: float(v) for k, v in self._s.metrics.items()}
        return _np(self._s.obs), float(self._s.reward), bool(done and not truncated), bool(truncated), info

    def render(self):
        env = self._ep.env
        world = env.world(self._s.pipeline_state)
        return draw_robots(draw_world(world, 50.0), world, np.asarray(self._s.pipeline_state.robot.pose),
                           env.config.robot_radius, scale=50.0)
