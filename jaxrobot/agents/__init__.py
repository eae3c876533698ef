"""Agents: PPO (`jaxrobot.agents.ppo`), the Brax-trainer shim (`brax_ppo`), sweeps and the run
directory of `jaxrobot train` (`runner`, `config`, `sweep`)."""
from . import brax_ppo, ppo
from .ppo import PPOConfig, evaluate, make_train

__all__ = ["ppo", "brax_ppo", "PPOConfig", "make_train", "evaluate"]
