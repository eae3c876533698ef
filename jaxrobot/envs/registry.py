"""Registry of environments with default configs: `make(name, **overrides)`."""
from __future__ import annotations

import dataclasses
from typing import Any, Callable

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


def _check(name: str) -> None:
    if name not in _REGISTRY:
        raise KeyError(f"unknown environment {name!r}; registered: {registered()}")


def coerce_overrides(overrides: dict[str, Any]) -> dict[str, Any]:
    """`overrides` with YAML spellings turned into config values (a `world_options` mapping becomes a
    sorted tuple of (key, value) pairs)."""
    out = {}
    for k, v in overrides.items():
        if k == "world_options" and isinstance(v, dict):
            v = tuple(sorted(v.items()))
        out[k] = v
    return out


def make(name: str, config_overrides: dict[str, Any] | None = None, **overrides):
    """The unbatched, unwrapped environment `name` with its default config updated by
    `config_overrides` and keyword `overrides`. Unknown names or keys raise KeyError naming them."""
    _check(name)
    env_cls, cfg = _REGISTRY[name]
    merged = {**(config_overrides or {}), **overrides}
    cfg = apply_overrides(cfg, coerce_overrides(merged), where=f"environment {name!r}")
    return env_cls(cfg)
