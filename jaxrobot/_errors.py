"""The errors of jaxrobot shared by every layer: `ConfigError` (an invalid config, named)."""
from __future__ import annotations

__all__ = ["ConfigError"]


class ConfigError(ValueError):
    """A config is invalid; the message names the key and the problem."""
