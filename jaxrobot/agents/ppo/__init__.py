"""PPO for jaxrobot envs: `PPOConfig`, `make_train` (init / run / train / policy), `evaluate`.

See `jaxrobot.agents.ppo.train` for the training loop, sharding over several devices and multi-host
use, `networks` for the actor / critic / normaliser and `losses` for GAE and the clipped loss.
"""
from .evaluate import evaluate, evaluate_episodes
from .losses import gae, ppo_loss_terms
from .networks import NormalizerState
from .train import HPARAM_NAMES, PPOConfig, Trainer, TrainState, make_train

__all__ = ["PPOConfig", "make_train", "evaluate", "evaluate_episodes", "Trainer", "TrainState",
           "NormalizerState", "gae", "ppo_loss_terms", "HPARAM_NAMES"]
