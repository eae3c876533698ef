"""A tiny env for the PPO tests: a 2D point robot that must reach a goal (dense reward).

State: position p and goal g in [-1, 1]^2 (metres). Action (2,) in [-1, 1]: velocity
`speed * a` m/s for `dt` seconds. Observation (4,) = [p, g - p] (or, with `image=True`, a dict
{"vector": (4,), "image": (S, S, 1)} whose image marks the goal's cell). Reward per step:
`progress_scale * (d_before - d_after) / (speed * dt)` plus `goal_bonus` when d_after <= goal_radius,
which ends the episode (done = 1, metric success = 1). Dynamic params (a dict, `reset(key, params)`)
are kept in `pipeline_state.params` so that sweeps can vmap over them.
"""
from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
from flax import struct

from jaxrobot.envs.base import JaxRobotEnv, State, raw_key


@dataclasses.dataclass(frozen=True)
class PointGoalConfig:
    dt: float = 0.1
    speed: float = 1.0
    goal_radius: float = 0.15
    episode_length: int = 40
    image: bool = False
    image_size: int = 8


@struct.dataclass
class PointState:
    pos: jax.Array
    goal: jax.Array
    key: jax.Array
    t: jax.Array
    params: dict


DEFAULT_PARAMS = {"goal_bonus": 1.0, "progress_scale": 1.0}


class PointGoal(JaxRobotEnv):
    def __init__(self, config: PointGoalConfig = PointGoalConfig()):
        super().__init__(config)

    @property
    def observation_size(self) -> int:
        return 4

    @property
    def action_size(self) -> int:
        return 2

    def _obs(self, ps):
        vec = jnp.concatenate([ps.pos, ps.goal - ps.pos]).astype(jnp.float32)
        if not self.config.image:
            return vec
        s = self.config.image_size
        cell = jnp.clip(((ps.goal + 1.0) * 0.5 * s).astype(jnp.int32), 0, s - 1)
        img = jnp.zeros((s, s, 1), jnp.float32).at[cell[1], cell[0], 0].set(1.0)
        return {"vector": vec, "image": img}

    def reset(self, rng, params=None) -> State:
        params = {k: jnp.asarray(v, jnp.float32) for k, v in (params or DEFAULT_PARAMS).items()}
        key = raw_key(rng)
        key, k1, k2 = jax.random.split(key, 3)
        ps = PointState(pos=jax.random.uniform(k1, (2,), minval=-1, maxval=1),
                        goal=jax.random.uniform(k2, (2,), minval=-1, maxval=1), key=key,
                        t=jnp.zeros((), jnp.int32), params=params)
        zero = jnp.zeros((), jnp.float32)
        metrics = {"success": zero, "distance": jnp.linalg.norm(ps.goal - ps.pos)}
        return State(pipeline_state=ps, obs=self._obs(ps), reward=zero, done=zero, metrics=metrics,
                     info={"t": ps.t})

    def step(self, state: State, action) -> State:
        c = self.config
        ps = state.pipeline_state
        d0 = jnp.linalg.norm(ps.goal - ps.pos)
        pos = jnp.clip(ps.pos + c.speed * c.dt * jnp.clip(action, -1, 1), -1.0, 1.0)
        d1 = jnp.linalg.norm(ps.goal - pos)
        success = (d1 <= c.goal_radius).astype(jnp.float32)
        reward = ps.params["progress_scale"] * (d0 - d1) / (c.speed * c.dt) + ps.params["goal_bonus"] * success
        ps = ps.replace(pos=pos, t=ps.t + 1)
        return state.replace(pipeline_state=ps, obs=self._obs(ps), reward=reward.astype(jnp.float32),
                             done=success, metrics={**state.metrics, "success": success, "distance": d1},
                             info={**state.info, "t": ps.t})
