"""Tasks: the simulations that envs and experiments share. `tasks.rliac`: RL-IAC's office world,
navigation graph of regions, frame bank and one action of one robot."""
from . import rliac
from .rliac import RliacSimConfig

__all__ = ["rliac", "RliacSimConfig"]
