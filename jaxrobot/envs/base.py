"""Base class of jaxrobot environments (Brax's `Env` interface), and config handling."""
from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
from .. import config as _config
from .core import Env, State

__all__ = ["JaxRobotEnv", "State", "raw_key", "apply_overrides"]


def raw_key(key) -> jax.Array:
    """A PRNG key as a raw uint32 array (typed keys are unwrapped), so state dtypes never change."""
    key = jnp.asarray(key) if not isinstance(key, jax.Array) else key
    if jnp.issubdtype(key.dtype, jax.dtypes.prng_key):
        return jax.random.key_data(key)
    if key.dtype != jnp.uint32:
        raise TypeError(f"expected a PRNG key (jax.random.key or PRNGKey), got dtype {key.dtype}")
    return key


def apply_overrides(config, overrides: dict[str, Any], where: str):
    """`config` (a frozen dataclass) with `overrides` applied by the type rules of `jaxrobot.config`
    (numbers in any YAML spelling, lists to tuples, nested dataclass fields from mappings).
    Unknown keys raise `jaxrobot.config.UnknownKeyError` (a KeyError) listing the known ones; a
    value of the wrong type, or one the config's own checks reject, a ConfigError (a ValueError)
    naming `where` and the key."""
    return _config.replace(config, dict(overrides), where)


class JaxRobotEnv(Env):
    """A jaxrobot environment: Brax's `Env` interface (`reset(key) -> State`, `step(state, action)`).

    All per-episode state lives in `state.pipeline_state`; `state.info` holds only our own keys
    (``t``: steps since reset, int32); `state.metrics` holds float32 scalars. `reset` and `step`
    return States of identical structure, shapes and dtypes.
    """

    def __init__(self, config):
        self.config = config

    @property
    def backend(self) -> str:
        return "jaxrobot"

    @property
    def dt(self) -> float:
        """Control period in seconds."""
        return float(self.config.dt)
