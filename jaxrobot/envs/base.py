"""Base class of jaxrobot environments (Brax's `Env` interface), and config handling."""
from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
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
    """`dataclasses.replace(config, **overrides)` with an error naming any unknown key or any value
    whose type does not match the default's (numbers are converted to the default's type)."""
    overrides = dict(overrides)
    fields = {f.name: f for f in dataclasses.fields(config)}
    bad = sorted(set(overrides) - set(fields))
    if bad:
        raise KeyError(f"unknown config key(s) {bad} for {where}; known keys: {sorted(fields)}")
    for k, v in overrides.items():
        old = getattr(config, k)
        if isinstance(old, (int, float)) and not isinstance(old, bool):
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise ValueError(f"config key {k!r} of {where} must be a number, got {v!r}")
            if isinstance(old, int) and not isinstance(old, bool) and isinstance(v, float) and not float(v).is_integer():
                raise ValueError(f"config key {k!r} of {where} must be an integer, got {v!r}")
            overrides[k] = type(old)(v)
        elif isinstance(old, str) and not isinstance(v, str):
            raise ValueError(f"config key {k!r} of {where} must be a string, got {v!r}")
    return dataclasses.replace(config, **overrides)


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
