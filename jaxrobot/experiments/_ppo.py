"""A trained PPO run (`jaxrobot train` on ObjectSearch) as a behaviour of the search experiments.

    pol = load_ppo(run_dir)                       # restore the latest checkpoint of DIR/checkpoints
    beh = ppo_behaviour(pol, deterministic=True)  # a `Behaviour` for `agents.baselines.runner.rollout`
    env, ... = search_env(name, cfg, base=pol.env_overrides)   # the run's sensors / reward, the experiment's bank

The policy maps the env's vector observation (`ObjectSearch.observation_size` floats) to the (4,)
action through the run's observation normaliser and actor (`Trainer.policy`); it keeps no memory
(a () float32 placeholder). `load_ppo(..., untrained=True)` gives the same networks at the run's
initialisation (`trainer.init(PRNGKey(run.seed))`, iteration 0): the reference for what training added.
"""
from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from ..agents import runner
from ..agents.baselines.runner import Behaviour
from ..agents.config import ConfigError
from ..envs.registry import coerce_overrides

# keys of the run's env section that the experiment sets itself (its own bank of apartments)
_BANK_KEYS = ("bank_size", "bank_seed")


class PPOPolicy(NamedTuple):
    """A restored PPO policy: trainer (`agents.ppo.Trainer`, for `policy`), policy_params ({"normalizer",
    "actor"} pytree), env_overrides (ObjectSearchConfig overrides of the run, bank keys removed),
    iteration (PPO iterations behind the params), env_steps (training env steps), run_dir, obs_size."""

    trainer: Any
    policy_params: Any
    env_overrides: dict
    iteration: int
    env_steps: int
    run_dir: str
    obs_size: int


def load_ppo(run_dir: str, untrained: bool = False) -> PPOPolicy:
    """Restore the latest checkpoint of the `jaxrobot train` run in `run_dir` (or, with `untrained`,
    the run's initial parameters). ConfigError naming the problem when `run_dir` is not a run, was
    not trained on ObjectSearch, or has no checkpoint."""
    if not isinstance(run_dir, str) or not run_dir:
        raise ConfigError(f"ppo_run must be a run directory of `jaxrobot train`, got {run_dir!r}")
    try:
        spec = runner.load_run(run_dir)
    except runner.RunError as e:
        raise ConfigError(f"ppo_run {run_dir}: {e}")
    if spec.sweep is not None:
        raise ConfigError(f"ppo_run {run_dir} is a sweep; name one of its runs")
    if spec.env_name != "ObjectSearch":
        raise ConfigError(f"ppo_run {run_dir} was trained on env {spec.env_name!r}; the search experiments "
                          "need an ObjectSearch run (e.g. configs/object_search.yaml)")
    try:
        run = runner.load_trained(run_dir, untrained=untrained)
    except runner.RunError as e:
        raise ConfigError(f"ppo_run {run_dir}: {e}")
    env, trainer, state, iteration, env_steps = run.env, run.trainer, run.state, run.iteration, run.env_steps
    over = {k: v for k, v in coerce_overrides(dict(spec.env_overrides)).items() if k not in _BANK_KEYS}
    return PPOPolicy(trainer=trainer, policy_params=jax.device_get(state.policy_params), env_overrides=over,
                     iteration=iteration, env_steps=env_steps, run_dir=run_dir,
                     obs_size=int(env.observation_size))


def ppo_behaviour(pol: PPOPolicy, deterministic: bool = True, name: str = "ppo"):
    """A `Behaviour` running `pol` on one unbatched ObjectSearch `State`: action (4,) =
    trainer.policy(params, state.obs (D,), key, deterministic) (the Gaussian mean squashed to [-1, 1]
    when `deterministic`, else a sample with the runner's per-robot key); memory: () float32 zeros."""
    trainer, params, det = pol.trainer, pol.policy_params, bool(deterministic)

    def init(state, key):
        return jnp.zeros((), jnp.float32)

    def policy(state, memory, key):
        return trainer.policy(params, state.obs, key, deterministic=det).astype(jnp.float32), memory

    return Behaviour(init=init, policy=policy, plan=None, plan_every=1, name=name)


def check_obs(pol: PPOPolicy, env) -> None:
    """ConfigError when `env`'s observation size differs from the one `pol` was trained on (an
    env_set that changes the observation layout, e.g. obs_lidar or crop)."""
    if int(env.observation_size) != pol.obs_size:
        raise ConfigError(f"ppo_run {pol.run_dir}: the policy takes {pol.obs_size} observation floats but the "
                          f"experiment's env gives {env.observation_size}; do not change obs_lidar / crop / "
                          "lidar_beams in env_set")
