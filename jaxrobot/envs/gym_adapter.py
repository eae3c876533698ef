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
`gymnasium.spaces.Dict` of "vector" and "image"), as Boxes with the bounds of the env's
`observation_spec` (open sides are +-inf). Actions: the Box of `action_spec` ([-1, 1]^action_size).
`episode_length`: the time limit in steps (>= 1; None: the env config's `episode_length`).
"""
from __future__ import annotations

from typing import Optional

import jax
import jax.numpy as jnp
import numpy as np

try:
    import gymnasium as gym
    from gymnasium import spaces
except ImportError as e:  # pragma: no cover - exercised only without the extra
    raise ImportError("jaxrobot.envs.gym_adapter needs gymnasium: pip install -e \".[gym]\"") from e

from ..viz import draw_robots, draw_world
from . import specs
from .core import State
from .wrappers import AutoResetWrapper, EpisodeWrapper

__all__ = ["VectorEnv", "GymEnv", "space_from_spec"]


def space_from_spec(spec: specs.Spec):
    """The Gymnasium space of a spec: `spaces.Dict` for a DictSpec, else a `spaces.Box` with the spec's
    shape, dtype and elementwise bounds."""
    if isinstance(spec, specs.DictSpec):
        return spaces.Dict({k: space_from_spec(v) for k, v in spec.items()})
    lo, hi = spec.bounds()
    return spaces.Box(lo.astype(spec.dtype), hi.astype(spec.dtype), shape=spec.shape, dtype=spec.dtype)


def _episode_length(env, episode_length, where: str) -> int:
    if episode_length is None:
        return int(env.config.episode_length)
    if isinstance(episode_length, bool) or int(episode_length) != episode_length or episode_length < 1:
        raise ValueError(f"{where}: episode_length must be an integer >= 1 (steps), or None for the env "
                         f"config's {env.config.episode_length}; got {episode_length!r}")
    return int(episode_length)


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
        ep = EpisodeWrapper(env, _episode_length(env, episode_length, "VectorEnv"))
        auto = AutoResetWrapper(ep)

        def step(states, actions):
            # one jitted call: the step, the finished episodes' last obs, and the restart
            s = jax.vmap(ep.step)(states, actions)
            return jax.vmap(auto.restart)(s), s.obs

        self._reset = jax.jit(jax.vmap(ep.reset))
        self._step = jax.jit(step)
        self._key = jax.random.PRNGKey(seed)
        self.single_observation_space = space_from_spec(env.observation_spec)
        self.single_action_space = space_from_spec(env.action_spec)
        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space, self.num_envs)
        self.action_space = gym.vector.utils.batch_space(self.single_action_space, self.num_envs)
        self._state: Optional[State] = None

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
        s, final = self._step(self._state, jnp.asarray(a))
        self._state = s
        done = np.asarray(s.done) > 0
        truncated = done & (np.asarray(s.info["truncated"]) > 0)
        terminated = done & ~truncated
        info = {k: np.asarray(v) for k, v in s.metrics.items()}
        if done.any():
            # the finished episodes' last observation (before the fresh reset replaced it)
            final = self._rows(_np(final))
            info["final_obs"] = np.array([final[i] if done[i] else None for i in range(self.num_envs)],
                                         dtype=object)
            info["_final_obs"] = done
        return _np(s.obs), np.asarray(s.reward, np.float32), terminated, truncated, info

    def _rows(self, obs):
        if isinstance(obs, dict):
            return [{k: v[i] for k, v in obs.items()} for i in range(self.num_envs)]
        return list(obs)

    def close_extras(self, **kwargs):
        self._state = None


class GymEnv(gym.Env):
    """One jaxrobot env as a `gymnasium.Env` (terminated: target reached; truncated: time limit)."""

    metadata = {"render_modes": ["rgb_array"]}

    def __init__(self, env, episode_length: int | None = None, seed: int = 0, render_mode: str | None = None):
        self._ep = EpisodeWrapper(env, _episode_length(env, episode_length, "GymEnv"))
        self.observation_space = space_from_spec(env.observation_spec)
        self.action_space = space_from_spec(env.action_spec)
        self.render_mode = render_mode
        self._reset1 = jax.jit(self._ep.reset)
        self._step1 = jax.jit(self._ep.step)
        self._key = jax.random.PRNGKey(seed)
        self._s: Optional[State] = None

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
        ps = self._s.pipeline_state
        world = env.world(ps)
        angles, ranges = env.viewer_beams(ps)
        beams = np.asarray(angles).size > 0
        return draw_robots(draw_world(world, 50.0), world, np.asarray(env.viewer_pose(ps)), env.viewer_radius,
                           np.asarray(ranges) if beams else None, np.asarray(angles) if beams else None, scale=50.0)
