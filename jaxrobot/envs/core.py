"""The env interface: `State`, `Env` and `Wrapper`, field for field and method for method Brax's
(`brax.envs.base`), without importing Brax (whose import pulls in MuJoCo MJX). Brax's trainers and
training wrappers take these envs as they are: they use only `reset`, `step`, `observation_size`,
`action_size`, `backend`, `unwrapped` and `State.replace`.
"""
from __future__ import annotations

import abc
from typing import Any, Dict, Mapping, TYPE_CHECKING, Tuple, Union

import jax
from flax import struct

__all__ = ["State", "Env", "Wrapper", "Observation", "ObservationSize"]

Observation = Union[jax.Array, Mapping[str, jax.Array]]
ObservationSize = Union[int, Mapping[str, Union[Tuple[int, ...], int]]]


@struct.dataclass
class State:
    """Env state: `pipeline_state` (the simulation's own pytree), `obs`, `reward` (), `done` () (1.0
    when the episode ended), `metrics` (float32 scalars) and `info` (auxiliary keys)."""
    if TYPE_CHECKING:  # flax's struct.dataclass adds `replace` at runtime
        def replace(self, **changes: Any) -> State: ...

    pipeline_state: Any  # the env's own pytree (None where it has none)
    obs: Observation
    reward: jax.Array
    done: jax.Array
    metrics: Dict[str, jax.Array] = struct.field(default_factory=dict)
    info: Dict[str, Any] = struct.field(default_factory=dict)


class Env(abc.ABC):
    """The interface that trainers drive: `reset(rng) -> State`, `step(state, action) -> State`."""

    @abc.abstractmethod
    def reset(self, rng: jax.Array) -> State:
        """Resets the environment to an initial state."""

    @abc.abstractmethod
    def step(self, state: State, action: jax.Array) -> State:
        """Runs one control step."""

    @property
    @abc.abstractmethod
    def observation_size(self) -> ObservationSize:
        """The size of the observation vector returned by reset and step."""

    @property
    @abc.abstractmethod
    def action_size(self) -> int:
        """The size of the action vector expected by step."""

    @property
    @abc.abstractmethod
    def backend(self) -> str:
        """The simulation backend of this env."""

    @property
    def unwrapped(self) -> "Env":
        return self


class Wrapper(Env):
    """Wraps an env; forwards everything it does not override (attributes included) to `env`."""

    def __init__(self, env: Env):
        self.env = env

    def reset(self, rng: jax.Array) -> State:
        return self.env.reset(rng)

    def step(self, state: State, action: jax.Array) -> State:
        return self.env.step(state, action)

    @property
    def observation_size(self) -> ObservationSize:
        return self.env.observation_size

    @property
    def action_size(self) -> int:
        return self.env.action_size

    @property
    def unwrapped(self) -> Env:
        return self.env.unwrapped

    @property
    def backend(self) -> str:
        return self.unwrapped.backend

    def __getattr__(self, name):
        if name == "__setstate__":
            raise AttributeError(name)
        return getattr(self.env, name)
