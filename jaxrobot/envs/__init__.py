"""Environments (Brax `Env` interface), their registry and our wrappers."""
from .base import JaxRobotEnv, State, raw_key
from .registry import make, register, registered, default_config
from .tmaze_search import TMazeSearch, TMazeSearchConfig, TMazeState
from .wrappers import AutoResetWrapper, EpisodeWrapper, VmapWrapper, wrap

register("TMazeSearch", TMazeSearch, TMazeSearchConfig())

__all__ = ["JaxRobotEnv", "State", "raw_key", "make", "register", "registered", "default_config",
           "TMazeSearch", "TMazeSearchConfig", "TMazeState", "AutoResetWrapper", "EpisodeWrapper",
           "VmapWrapper", "wrap"]
