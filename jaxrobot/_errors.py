"""Exception types shared by every layer of jaxrobot (a leaf module: it imports nothing)."""
from __future__ import annotations

__all__ = ["ConfigError"]


class ConfigError(ValueError):
    """A config (file, section, key or value) is invalid; the message names it and the problem."""
