"""Registry of environments with default configs: `make(name, **overrides)`."""
from __future__ import annotations

import dataclasses
from typing import Any, Callable

import jax.numpy as jnp

from ..config import UnknownKeyError
from .base import apply_overrides

_REGISTRY: dict[str, tuple[Callable[[Any], Any], Any]] = {}


def register(name: str, env_cls: Callable[[Any], Any], default_config) -> None:
    """Register `env_cls(config)` under `name` with a frozen-dataclass default config."""
    if not dataclasses.is_dataclass(default_config):
        raise TypeError("default_config must be a dataclass instance")
    _REGISTRY[name] = (env_cls, default_config)


def registered() -> list[str]:
    """Names of every registered environment."""
    return sorted(_REGISTRY)


def default_config(name: str):
    """The default config of environment `name`."""
    _check(name)
    return _REGISTRY[name][1]


def param_names(name: str) -> tuple[str, ...]:
    """Names of the dynamic params of environment `name` (the fields of its `default_params()`
    pytree, from the class's `config_params(default config)` without building the env; () when the
    env has none)."""
    _check(name)
    env_cls, cfg = _REGISTRY[name]
    fn = getattr(env_cls, "config_params", None)
    return fields_of(fn(cfg)) if fn is not None else ()


def fields_of(params) -> tuple[str, ...]:
    """Field names of a dynamic params pytree: a dataclass's fields, a mapping's keys, () for None."""
    if params is None:
        return ()
    if dataclasses.is_dataclass(params):
        return tuple(f.name for f in dataclasses.fields(params))
    if isinstance(params, dict):
        return tuple(params)
    raise TypeError(f"dynamic params must be a dataclass pytree, a dict or None, got {type(params).__name__}")


def with_params(params, values: dict[str, Any]):
    """`params` (a dataclass pytree or a dict, from `default_params()`) with the entries named in
    `values` replaced by float32 scalars; a name that is not a field raises KeyError naming it."""
    names = fields_of(params)
    bad = sorted(set(values) - set(names))
    if bad:
        raise KeyError(f"unknown dynamic param(s) {bad}; known: {sorted(names)}")
    new = {k: jnp.asarray(v, jnp.float32) for k, v in values.items()}
    if isinstance(params, dict):
        return {**params, **new}
    return dataclasses.replace(params, **new) if new else params


def _check(name: str) -> None:
    if name not in _REGISTRY:
        raise UnknownKeyError(f"unknown environment {name!r}; registered: {registered()}")


def coerce_overrides(overrides: dict[str, Any]) -> dict[str, Any]:
    """`overrides` with a `world_options` mapping as sorted (key, value) pairs (what the type rules of
    `jaxrobot.config` do for every bare-tuple field; kept for callers that build configs directly)."""
    out = {}
    for k, v in overrides.items():
        if k == "world_options" and isinstance(v, dict):
            v = tuple(sorted(v.items()))
        out[k] = v
    return out


def make(name: str, config_overrides: dict[str, Any] | None = None, **overrides):
    """The unbatched, unwrapped environment `name` with its default config updated by
    `config_overrides` and keyword `overrides` (by the type rules of `jaxrobot.config`: `1e-3` or
    "1e-3" for a float, a mapping for a nested dataclass or for `world_options`). Unknown names or
    keys raise a KeyError naming them and listing the known ones; bad values a ValueError."""
    _check(name)
    env_cls, cfg = _REGISTRY[name]
    merged = {**(config_overrides or {}), **overrides}
    cfg = apply_overrides(cfg, merged, where=f"environment {name!r}")
    return env_cls(cfg)
