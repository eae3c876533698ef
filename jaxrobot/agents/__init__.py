"""Agents: PPO (`jaxrobot.agents.ppo`), the Brax-trainer shim (`brax_ppo`), sweeps and the run
directory of `jaxrobot train` (`runner`: the chunked training loop; `config`: the train schema;
`sweep`; `checkpoint`; `logging`: metrics.jsonl, TensorBoard, progress callbacks), and
hand-designed behaviours (`baselines`)."""
from . import baselines, brax_ppo, ppo
from .ppo import PPOConfig, evaluate, make_train

__all__ = ["ppo", "brax_ppo", "baselines", "PPOConfig", "make_train", "evaluate"]
