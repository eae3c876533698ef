"""Environments (Brax `Env` interface), their registry and our wrappers."""
from .base import JaxRobotEnv, State, raw_key
from . import specs
from .registry import make, register, registered, default_config, param_names
from .object_search import ObjectSearch, ObjectSearchConfig
from .tmaze_search import TMazeSearch, TMazeSearchConfig, TMazeState
from .saliency_exploration import SaliencyExploration, SaliencyExplorationConfig
from .wrappers import (AutoResetWrapper, EpisodeWrapper, VmapAutoResetWrapper, VmapWrapper, auto_reset_batch,
                       default_reset_slots, wrap)

register("TMazeSearch", TMazeSearch, TMazeSearchConfig())
register("ObjectSearch", ObjectSearch, ObjectSearchConfig())
register("SaliencyExploration", SaliencyExploration, SaliencyExplorationConfig())

__all__ = ["JaxRobotEnv", "State", "raw_key", "make", "register", "registered", "default_config", "param_names", "specs",
           "TMazeSearch", "TMazeSearchConfig", "TMazeState", "AutoResetWrapper", "EpisodeWrapper",
           "VmapWrapper", "VmapAutoResetWrapper", "auto_reset_batch", "default_reset_slots", "wrap",
           "ObjectSearch", "ObjectSearchConfig", "SaliencyExploration", "SaliencyExplorationConfig"]
