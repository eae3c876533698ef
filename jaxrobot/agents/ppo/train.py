"""End-to-end jitted PPO: rollout (lax.scan) + GAE + minibatch SGD in one compiled program.

    trainer = make_train(PPOConfig(...), env)           # env: unbatched Brax-style jaxrobot env
    state = trainer.init(key, hparams=None)             # TrainState (arrays only)
    state, metrics = trainer.run(state, 10)             # jitted, donates `state`; metrics (10,) each
    states = trainer.init_batch(keys, hparams)          # R runs stacked (keys (R, 2), hparams (R,) leaves)
    states, metrics = trainer.run_batch(states, 10)     # all R runs in one vmapped call; metrics (R, 10)
    state, metrics = trainer.train(key, hparams)        # init + cfg.num_iterations, one program
    jax.vmap(trainer.train)(keys, hparams)              # seeds x settings sweep in one program

`trainer.episode_env` is the env with its step limit (`EpisodeWrapper`, out of step at init with
`cfg.out_of_step`), `trainer.reset_env(key, env_params)` one fresh whole episode of it, and `trainer.shard_env(tree)` the device sharding of an
env-batched tree (what `evaluate` uses to run fresh episodes).

Episodes: the trainer wraps the env with `jaxrobot.envs.wrappers.EpisodeWrapper` and auto-resets
done envs with `jaxrobot.envs.wrappers.auto_reset_batch`, exactly as `AutoResetWrapper` does (same
fresh key `fold_in(key, salt)`, a new world and start) while computing only `reset_slots` resets per
step (a whole-batch reset when more envs finish at once; under a vmapped sweep both are computed), and keeps the episode's final observation so that a time-limit truncation is
bootstrapped with V(final obs) (see `losses.gae`; `bootstrap_on_truncation=False` treats it as a
termination and skips that extra critic pass).

Dynamic hyperparameters (`hparams`, a dict; missing entries fall back to the config): learning_rate,
ent_coef, clip_eps, vf_coef, gamma, gae_lambda, max_grad_norm (floats) and env_params (any pytree
passed to `env.reset(key, env_params)`, or None). They live in `TrainState.hparams`, so a vmapped
sweep carries one setting per run.

Several devices: `make_train(cfg, env, devices)` (default: `jax.local_devices()`) builds a
`jax.sharding.Mesh` with one axis "env". Every env-batched array of the TrainState (env states,
running episode returns) is sharded over it with `NamedSharding(mesh, P("env"))`; parameters,
optimiser and normaliser states are replicated. jit's SPMD partitioner then runs each device's envs
locally and inserts the all-reduces of the gradient / normaliser means. Minibatches are drawn
"block-locally": the rollout is split in `shuffle_blocks` blocks of envs (default: one per
device), one permutation is applied inside every block and each minibatch takes an equal slice of
every block, so shuffling moves no data between devices. With `shuffle_blocks` fixed, 1 and N
devices compute the same algorithm (up to float reduction order).

Multi-host: call `jax.distributed.initialize()` on every host first (before any other JAX call),
then pass `devices=jax.devices()` (all hosts' devices); `num_envs` is the global batch and must be
divisible by the global device count. Every process runs the same program (`init`/`run`/`train`);
the state and metrics are global `jax.Array`s (read replicated metrics on any process; use
`jax.experimental.multihost_utils.process_allgather` for sharded leaves).
"""
from __future__ import annotations

import dataclasses
from typing import Any, Sequence, TYPE_CHECKING

import jax
import jax.numpy as jnp
import numpy as np
import optax
from flax import struct
from jax.sharding import Mesh, NamedSharding, PartitionSpec as P

from ...envs.base import raw_key
from ...envs.wrappers import EpisodeWrapper, auto_reset_batch, default_reset_slots
from . import networks as nets
from .losses import gae, next_values, obs_var_for_scaling, popart_rescale, ppo_loss_terms, value_moments_update

__all__ = ["PPOConfig", "TrainState", "Trainer", "make_train", "HPARAM_NAMES", "optimizer_transform",
           "clip_coefficient"]

LR_SCALES = {"none": 0.0, "sqrt": 0.5, "linear": 1.0}
OPTIMIZERS = ("adam", "rmsprop", "rmsprop_torch")
LOSS_CONVENTIONS = ("default", "sb3")
HPARAM_NAMES = ("learning_rate", "ent_coef", "clip_eps", "vf_coef", "gamma", "gae_lambda", "max_grad_norm")


@dataclasses.dataclass(frozen=True)
class PPOConfig:
    """Static PPO options (shapes, loop counts, network layout) and defaults of the dynamic ones.

    Batch per iteration: num_envs * rollout_length env steps, split in num_minibatches minibatches,
    update_epochs passes. Units: learning_rate per gradient step; gamma per env step.
    """

    num_envs: int = 256
    rollout_length: int = 64
    num_minibatches: int = 4
    update_epochs: int = 4
    learning_rate: float = 3e-4
    lr_schedule: str = "constant"  # "constant" | "linear" (to 0 over num_iterations)
    optimizer: str = "adam"  # "adam" | "rmsprop" | "rmsprop_torch" (see `optimizer_transform`)
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip_eps: float = 0.2
    ent_coef: float = 0.0
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5  # global-norm clip; <= 0 disables
    hidden_sizes: tuple = (64, 64)
    activation: str = "tanh"
    normalize_obs: bool = True
    num_iterations: int = 100
    episode_length: int = 500
    distribution: str = "tanh"  # "tanh" | "clip" (see networks module docstring)
    init_log_std: float = 0.0
    clip_value_loss: bool = False
    normalize_advantage: bool = True
    bootstrap_on_truncation: bool = True
    obs_clip: float = 10.0
    adam_eps: float = 1e-5
    shuffle_blocks: int = 0  # 0: one block per device (see module docstring)
    reset_slots: int = 0  # fresh resets computed per step (0: num_envs / 16; see envs.wrappers.auto_reset_batch)
    minibatch_size: int = 0  # > 0: num_minibatches = max(1, steps_per_iteration // minibatch_size) (fixed SGD batch)
    lr_scale: str = "none"  # "none" | "sqrt" | "linear": learning rate times (minibatch / lr_ref_minibatch)^(0, 1/2, 1)
    lr_ref_minibatch: int = 4096  # the minibatch size at which learning_rate is used as given
    reward_scale: float = 1.0  # rewards are multiplied by it before GAE (episode returns stay unscaled)
    value_norm: bool = False  # critic predicts value targets normalised by their running mean / std (PopArt-rescaled)
    value_norm_decay: float = 0.0  # 0: the value moments of all targets seen; in (0, 1]: EMA weight per iteration
    loss_convention: str = "default"  # "default" | "sb3": SB3's value loss, advantage std and grad clip (see Trainer)
    encoder: nets.EncoderConfig = nets.EncoderConfig()  # the CNN of image observations (networks.EncoderConfig)
    out_of_step: bool = True  # first episodes start at a uniform step in [0, episode_length) (envs.wrappers.EpisodeWrapper)

    def __post_init__(self):
        object.__setattr__(self, "hidden_sizes", tuple(int(h) for h in self.hidden_sizes))
        for name in ("minibatch_size", "lr_ref_minibatch"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < (0 if name == "minibatch_size" else 1):
                raise ValueError(f"PPOConfig: {name} must be an integer >= {0 if name == 'minibatch_size' else 1}, "
                                 f"got {v!r}")
        if self.minibatch_size > 0:  # as many minibatches of minibatch_size as fit (at least one)
            samples = int(self.num_envs) * int(self.rollout_length)
            n_mb = max(1, samples // self.minibatch_size)
            if samples % n_mb:
                raise ValueError(f"PPOConfig: minibatch_size={self.minibatch_size} does not split num_envs * "
                                 f"rollout_length = {self.num_envs} * {self.rollout_length} = {samples} samples "
                                 f"into {n_mb} equal minibatches")
            object.__setattr__(self, "num_minibatches", n_mb)
        if self.lr_scale not in LR_SCALES:
            raise ValueError(f"PPOConfig: lr_scale must be one of {sorted(LR_SCALES)}, got {self.lr_scale!r}")
        if not self.reward_scale > 0:
            raise ValueError(f"PPOConfig: reward_scale must be > 0, got {self.reward_scale}")
        if not 0.0 <= self.value_norm_decay <= 1.0:
            raise ValueError(f"PPOConfig: value_norm_decay must be in [0, 1], got {self.value_norm_decay}")
        for name in ("num_envs", "rollout_length", "num_minibatches", "update_epochs", "num_iterations",
                     "episode_length"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise ValueError(f"PPOConfig: {name} must be an integer >= 1, got {v!r}")
        if self.reset_slots < 0:
            raise ValueError(f"PPOConfig: reset_slots must be >= 0, got {self.reset_slots}")
        if self.shuffle_blocks < 0:
            raise ValueError(f"PPOConfig: shuffle_blocks must be >= 0, got {self.shuffle_blocks}")
        if any(h < 1 for h in self.hidden_sizes):
            raise ValueError(f"PPOConfig: hidden_sizes must be positive, got {self.hidden_sizes}")
        if self.lr_schedule not in ("constant", "linear"):
            raise ValueError(f"PPOConfig: lr_schedule must be 'constant' or 'linear', got {self.lr_schedule!r}")
        if self.optimizer not in OPTIMIZERS:
            raise ValueError(f"PPOConfig: optimizer must be one of {OPTIMIZERS}, got {self.optimizer!r}")
        if self.loss_convention not in LOSS_CONVENTIONS:
            raise ValueError(f"PPOConfig: loss_convention must be one of {LOSS_CONVENTIONS}, "
                             f"got {self.loss_convention!r}")
        if self.activation not in nets.ACTIVATIONS:
            raise ValueError(f"PPOConfig: activation must be one of {sorted(nets.ACTIVATIONS)}, got {self.activation!r}")
        if self.distribution not in nets.DISTRIBUTIONS:
            raise ValueError(f"PPOConfig: distribution must be one of {nets.DISTRIBUTIONS}, got {self.distribution!r}")
        if not self.learning_rate > 0:
            raise ValueError(f"PPOConfig: learning_rate must be > 0, got {self.learning_rate}")
        if not (0 <= self.gamma <= 1 and 0 <= self.gae_lambda <= 1):
            raise ValueError("PPOConfig: gamma and gae_lambda must be in [0, 1]")
        for name in ("clip_eps", "obs_clip", "adam_eps"):
            if not getattr(self, name) > 0:
                raise ValueError(f"PPOConfig: {name} must be > 0, got {getattr(self, name)}")
        for name in ("ent_coef", "vf_coef"):
            if getattr(self, name) < 0:
                raise ValueError(f"PPOConfig: {name} must be >= 0, got {getattr(self, name)}")

    @property
    def steps_per_iteration(self) -> int:
        """Env steps per iteration (num_envs * rollout_length)."""
        return self.num_envs * self.rollout_length

    @property
    def samples_per_minibatch(self) -> int:
        """Samples in one SGD minibatch (steps_per_iteration / num_minibatches)."""
        return self.steps_per_iteration // self.num_minibatches

    @property
    def lr_factor(self) -> float:
        """The factor `lr_scale` applies to the learning rate: (samples_per_minibatch /
        lr_ref_minibatch) ** (0 for "none", 1/2 for "sqrt", 1 for "linear")."""
        return float((self.samples_per_minibatch / self.lr_ref_minibatch) ** LR_SCALES[self.lr_scale])


@struct.dataclass
class TrainState:
    """Everything a PPO run carries (arrays only, a pytree; save it to resume).

    params {"actor", "critic"}; opt_state (optax); normalizer (NormalizerState); env_state (batched
    Brax State, leading axis num_envs); episode_return / episode_length (num_envs,) of the running
    episodes; key (2,) uint32; iteration () int32 (iterations done); hparams (dynamic settings);
    value_normalizer (running moments of the value targets with `value_norm`, else None).
    """
    if TYPE_CHECKING:  # flax's struct.dataclass adds `replace` at runtime
        def replace(self, **changes: Any) -> TrainState: ...

    params: Any
    opt_state: Any
    normalizer: nets.NormalizerState
    env_state: Any
    episode_return: jax.Array
    episode_length: jax.Array
    key: jax.Array
    iteration: jax.Array
    hparams: Any
    value_normalizer: Any = None  # NormalizerState of the value targets (size 1) with `value_norm`, else None

    @property
    def policy_params(self):
        """What `Trainer.policy` needs: {"normalizer": NormalizerState, "actor": actor params}."""
        return {"normalizer": self.normalizer, "actor": self.params["actor"]}


def _obs_vector(obs):
    return obs["vector"] if isinstance(obs, dict) else obs


def _where_batch(mask, a, b):
    return jnp.where(mask.reshape(mask.shape + (1,) * (a.ndim - mask.ndim)), a, b)


class Trainer:
    """PPO on one env (see module docstring). Build with `make_train`."""

    def __init__(self, cfg: PPOConfig, env, devices: Sequence[Any] | None = None):
        if not isinstance(cfg, PPOConfig):
            raise TypeError(f"make_train: cfg must be a PPOConfig, got {type(cfg).__name__}")
        for attr in ("reset", "step", "observation_size", "action_size"):
            if not hasattr(env, attr):
                raise TypeError(f"make_train: env has no {attr!r}; pass an unbatched Brax-style env")
        self.cfg = cfg
        self.env = env
        self.devices = list(jax.local_devices() if devices is None else devices)
        if not self.devices:
            raise ValueError("make_train: devices is empty")
        nd = len(self.devices)
        if cfg.num_envs % nd:
            raise ValueError(f"PPOConfig: num_envs={cfg.num_envs} must be divisible by the {nd} devices")
        self.blocks = cfg.shuffle_blocks or nd
        if cfg.num_envs % self.blocks or ((cfg.num_envs // self.blocks) * cfg.rollout_length) % cfg.num_minibatches:
            raise ValueError(f"PPOConfig: (num_envs / shuffle_blocks) * rollout_length = "
                             f"({cfg.num_envs} / {self.blocks}) * {cfg.rollout_length} must be divisible by "
                             f"num_minibatches={cfg.num_minibatches}")
        self.mesh = Mesh(np.asarray(self.devices), ("env",)) if nd > 1 else None
        self.action_size = int(env.action_size)
        self.episode_env = EpisodeWrapper(env, cfg.episode_length, out_of_step=cfg.out_of_step)
        self.actor = nets.Actor(self.action_size, cfg.hidden_sizes, cfg.activation, cfg.init_log_std, cfg.encoder)
        self.critic = nets.Critic(cfg.hidden_sizes, cfg.activation, cfg.encoder)
        self._opt = optimizer_transform(cfg)
        self._run_jit = jax.jit(self._run, static_argnums=1, donate_argnums=0)
        self._init_jit = jax.jit(self._init)
        self._train_jit = jax.jit(self._train)
        self._init_batch_jit = jax.jit(jax.vmap(self._init))
        self._run_batch_jit: dict = {}
        self._eval_cache: dict = {}

    # ------------------------------------------------------------------ sharding helpers
    def shard_env(self, tree, axis: int = 0):
        """`tree` (leaves batched over envs on `axis`) constrained to be sharded over the devices on
        that axis (unchanged on one device); for use inside jitted code."""
        if self.mesh is None:
            return tree
        spec = P(*([None] * axis + ["env"]))
        s = NamedSharding(self.mesh, spec)
        return jax.tree_util.tree_map(lambda x: jax.lax.with_sharding_constraint(x, s), tree)

    def _replicate(self, tree):
        if self.mesh is None:
            return tree
        s = NamedSharding(self.mesh, P())
        return jax.tree_util.tree_map(lambda x: jax.lax.with_sharding_constraint(x, s), tree)

    def _constrain_state(self, ts: TrainState) -> TrainState:
        if self.mesh is None:
            return ts
        return ts.replace(params=self._replicate(ts.params), opt_state=self._replicate(ts.opt_state),
                          normalizer=self._replicate(ts.normalizer), env_state=self.shard_env(ts.env_state),
                          value_normalizer=self._replicate(ts.value_normalizer),
                          episode_return=self.shard_env(ts.episode_return),
                          episode_length=self.shard_env(ts.episode_length))

    # ------------------------------------------------------------------ env with auto-reset
    def reset_env(self, key, env_params=None):
        """One fresh episode state of `episode_env` (the env with its step limit) for key (2,)
        uint32 and the dynamic env params (None: the env's defaults); vmap it for a batch."""
        return self.episode_env.reset(key, env_params)

    def step_batch(self, state, action):
        """Batched step of `episode_env` for states (B, ...) and actions (B, A) in [-1, 1], with
        AutoResetWrapper's semantics (`auto_reset_batch`, few resets computed); returns (next state,
        final obs of the step before any reset). Traceable."""
        s = jax.vmap(self.episode_env.step)(state, action)
        slots = self.cfg.reset_slots or default_reset_slots(self.cfg.num_envs)
        return auto_reset_batch(self.episode_env, s, slots), s.obs

    # ------------------------------------------------------------------ public pieces (traceable)
    @property
    def eval_cache(self) -> dict:
        """Compiled evaluation functions of this trainer, by (batch size, deterministic)."""
        return self._eval_cache

    def traced_init(self, key, hparams=None) -> TrainState:
        """`init` without `jit`: traceable, so that `vmap` over (key, hparams) batches runs."""
        return self._init(key, hparams)

    def traced_run(self, state: TrainState, num_iterations: int):
        """`run` without `jit` or donation: traceable, so that `vmap` over states batches runs."""
        return self._run(state, num_iterations)

    # ------------------------------------------------------------------ hparams
    def _hparams(self, hparams):
        hp = dict(hparams or {})
        bad = sorted(set(hp) - set(HPARAM_NAMES) - {"env_params"})
        if bad:
            raise ValueError(f"PPO: unknown hparams {bad}; known: {sorted(HPARAM_NAMES + ('env_params',))}")
        out = {k: jnp.asarray(hp.get(k, getattr(self.cfg, k)), jnp.float32) for k in HPARAM_NAMES}
        out["env_params"] = hp.get("env_params", None)
        return out

    # ------------------------------------------------------------------ init
    def init(self, key, hparams=None) -> TrainState:
        """A fresh TrainState: networks initialised, `num_envs` envs reset (with
        hparams["env_params"] if given; with `out_of_step`, each env's step counter starts at a
        uniform step of its episode, `EpisodeWrapper.first_reset`), observation normaliser empty (the
        identity for the first rollout; each iteration then merges its rollout's observations)."""
        return self._init_jit(raw_key(key), hparams)

    def _init(self, key, hparams) -> TrainState:
        cfg = self.cfg
        hp = self._hparams(hparams)
        key = raw_key(key)
        key, k_env, k_actor, k_critic = jax.random.split(key, 4)
        env_keys = self.shard_env(jax.random.split(k_env, cfg.num_envs))
        env_params = hp["env_params"]
        if env_params is None:
            env_state = jax.vmap(lambda k: self.episode_env.first_reset(k, None))(env_keys)
        else:
            env_state = jax.vmap(lambda k: self.episode_env.first_reset(k, env_params))(env_keys)
        env_state = self.shard_env(env_state)
        obs0 = jax.tree_util.tree_map(lambda x: x[0], env_state.obs)
        params = {"actor": self.actor.init(k_actor, obs0), "critic": self.critic.init(k_critic, obs0)}
        # empty moments (the identity) for the first rollout: reset observations alone are a poor
        # sample (start poses barely spread), so the normaliser learns from the rollouts' observations
        norm = nets.normalizer_init(_obs_vector(obs0).shape[-1])
        zeros = jnp.zeros((cfg.num_envs,), jnp.float32)
        ts = TrainState(params=params, opt_state=self._opt.init(params), normalizer=norm, env_state=env_state,
                        episode_return=zeros, episode_length=zeros, key=key,
                        iteration=jnp.zeros((), jnp.int32), hparams=hp,
                        value_normalizer=nets.normalizer_init(1) if cfg.value_norm else None)
        return self._constrain_state(ts)

    # ------------------------------------------------------------------ policy
    def normalize_obs(self, norm, obs):
        """obs (..., D) (or dict) normalised by the running moments `norm` and clipped to
        +-obs_clip; dims whose variance is still below `losses.OBS_VAR_MIN` are divided by 1."""
        norm = norm.replace(var=obs_var_for_scaling(norm.var))
        return nets.normalize(norm, obs, self.cfg.obs_clip, self.cfg.normalize_obs)

    def _dist(self, actor_params, norm, obs):
        nobs = self.normalize_obs(norm, obs)
        return self.actor.apply(actor_params, nobs), nobs

    def policy(self, policy_params, obs, key=None, deterministic: bool = True):
        """Action (..., A) in [-1, 1] for obs (..., D) (or a dict obs). `policy_params` is
        `TrainState.policy_params`; `deterministic` uses the Gaussian mean, else samples with `key`."""
        (mean, log_std), _ = self._dist(policy_params["actor"], policy_params["normalizer"], obs)
        if deterministic:
            return nets.squash(mean, self.cfg.distribution)
        if key is None:
            raise ValueError("PPO policy: a key is needed when deterministic=False")
        u = mean + jnp.exp(log_std) * jax.random.normal(raw_key(key), mean.shape)
        return nets.squash(u, self.cfg.distribution)

    def value(self, critic_params, nobs, value_normalizer=None):
        """V(obs) (...,) in return units for normalised observations `nobs`: the critic's output,
        mapped back through the value-target moments (v * sqrt(var + 1e-8) + mean) with
        `value_norm` (`value_normalizer` a size-1 NormalizerState), else the output itself."""
        v = self.critic.apply(critic_params, nobs)
        if value_normalizer is None:
            return v
        return v * jnp.sqrt(value_normalizer.var[0] + 1e-8) + value_normalizer.mean[0]

    # ------------------------------------------------------------------ one iteration
    def rollout(self, ts: TrainState, key):
        """`rollout_length` batched env steps under the current stochastic policy (traceable).
        Returns (env_state, episode_return (B,), episode_length (B,), trajectory dict of (T, B, ...)
        leaves, last value (B,))."""
        cfg = self.cfg
        norm, params, vnorm = ts.normalizer, ts.params, ts.value_normalizer
        step_keys = jax.random.split(key, cfg.rollout_length)

        def one(carry, k):
            env_state, ep_ret, ep_len = carry
            obs = env_state.obs
            (mean, log_std), nobs = self._dist(params["actor"], norm, obs)
            u = mean + jnp.exp(log_std) * jax.random.normal(k, mean.shape)
            logp = nets.gaussian_log_prob(u, mean, log_std)
            value = self.value(params["critic"], nobs, vnorm)
            nxt, final_obs = self.step_batch(env_state, nets.squash(u, cfg.distribution))
            nxt = self.shard_env(nxt)
            truncated = nxt.info["truncated"].astype(jnp.float32)
            done = nxt.done.astype(jnp.float32)
            if cfg.bootstrap_on_truncation:
                final_value = self.value(params["critic"], self.normalize_obs(norm, final_obs), vnorm)
            else:
                final_value = jnp.zeros_like(value)
            reward = nxt.reward.astype(jnp.float32)
            ret, length = ep_ret + reward, ep_len + 1.0
            tr = {"obs": obs, "u": u, "logp": logp, "value": value, "reward": reward, "done": done,
                  "truncated": truncated, "final_value": final_value, "ep_return": ret, "ep_length": length,
                  "metrics": {k: v.astype(jnp.float32) for k, v in nxt.metrics.items()}}
            carry = (nxt, ret * (1.0 - done), length * (1.0 - done))
            return carry, tr

        (env_state, ep_ret, ep_len), traj = jax.lax.scan(
            one, (ts.env_state, ts.episode_return, ts.episode_length), step_keys)
        last_value = self.value(params["critic"], self.normalize_obs(norm, env_state.obs), vnorm)
        return env_state, ep_ret, ep_len, traj, last_value

    def _minibatches(self, key, tree):
        """(T, B, ...) leaves -> (M, N/M, ...) with block-local shuffling (see module docstring)."""
        cfg = self.cfg
        nb, m = self.blocks, cfg.num_minibatches
        local = (cfg.num_envs // nb) * cfg.rollout_length
        perm = jax.random.permutation(key, local)

        def f(x):
            rest = x.shape[2:]
            x = jnp.swapaxes(x, 0, 1)  # (B, T, ...)
            x = x.reshape((nb, local) + rest)
            x = jnp.take(x, perm, axis=1)
            x = x.reshape((nb, m, local // m) + rest)
            x = jnp.swapaxes(x, 0, 1).reshape((m, nb * (local // m)) + rest)
            return self.shard_env(x, axis=1)

        return jax.tree_util.tree_map(f, tree)

    def _loss(self, params, norm, mb, hp):
        cfg = self.cfg
        (mean, log_std), nobs = self._dist(params["actor"], norm, mb["obs"])
        logp = nets.gaussian_log_prob(mb["u"], mean, log_std)
        values = self.critic.apply(params["critic"], nobs)
        return ppo_loss_terms(logp, mb["logp"], mb["adv"], values, mb["value"], mb["target"],
                              nets.gaussian_entropy(log_std), hp["clip_eps"], hp["vf_coef"], hp["ent_coef"],
                              cfg.clip_value_loss, cfg.normalize_advantage, sb3=cfg.loss_convention == "sb3")

    def _iteration(self, ts: TrainState, _=None):
        cfg = self.cfg
        hp = ts.hparams
        key, k_roll, k_sgd = jax.random.split(ts.key, 3)
        env_state, ep_ret, ep_len, traj, last_value = self.rollout(ts, k_roll)

        nv = next_values(traj["value"], last_value, traj["truncated"], traj["final_value"])
        terminated = traj["done"] * (1.0 - traj["truncated"])
        adv, target = gae(traj["reward"] * cfg.reward_scale, traj["value"], nv, terminated, traj["done"],
                          hp["gamma"], hp["gae_lambda"])
        vnorm = ts.value_normalizer
        old_value = traj["value"]
        params0 = ts.params
        if vnorm is not None:  # the critic learns targets in the updated moments' units
            old_v = vnorm
            vnorm = value_moments_update(vnorm, target, cfg.value_norm_decay)
            scale = jnp.sqrt(vnorm.var[0] + 1e-8)
            target = (target - vnorm.mean[0]) / scale
            old_value = (old_value - vnorm.mean[0]) / scale
            params0 = self._popart(params0, old_v, vnorm)
        data = {"obs": traj["obs"], "u": traj["u"], "logp": traj["logp"], "value": old_value, "adv": adv,
                "target": target}

        n_updates = cfg.update_epochs * cfg.num_minibatches
        total_updates = cfg.num_iterations * n_updates
        grad_fn = jax.value_and_grad(self._loss, has_aux=True)

        def sgd_step(carry, mb):
            params, opt_state, count = carry
            (_, aux), grads = grad_fn(params, ts.normalizer, mb, hp)
            gnorm = optax.global_norm(grads)
            clip = clip_coefficient(gnorm, hp["max_grad_norm"], cfg.loss_convention)
            grads = jax.tree_util.tree_map(lambda g: g * clip, grads)
            updates, opt_state = self._opt.update(grads, opt_state, params)
            lr = hp["learning_rate"] * cfg.lr_factor
            if cfg.lr_schedule == "linear":
                lr = lr * jnp.maximum(1.0 - count.astype(jnp.float32) / total_updates, 0.0)
            params = jax.tree_util.tree_map(lambda p, u: p - lr * u, params, updates)
            aux = dict(aux, grad_norm=gnorm, learning_rate=lr)
            return (self._replicate(params), self._replicate(opt_state), count + 1), aux

        def epoch(carry, k):
            return jax.lax.scan(sgd_step, carry, self._minibatches(k, data))

        count0 = ts.iteration * n_updates
        (params, opt_state, _), aux = jax.lax.scan(epoch, (params0, ts.opt_state, count0),
                                                   jax.random.split(k_sgd, cfg.update_epochs))
        norm = ts.normalizer
        if cfg.normalize_obs:
            norm = nets.normalizer_update(norm, _obs_vector(traj["obs"]))

        # metrics of this iteration
        done = traj["done"]
        n_ep = jnp.sum(done)
        safe = jnp.maximum(n_ep, 1.0)
        nan = jnp.float32(jnp.nan)
        mean_done = lambda x: jnp.where(n_ep > 0, jnp.sum(done * x) / safe, nan)
        metrics = {k: jnp.mean(v) for k, v in aux.items()}
        metrics.update({
            "episodes": n_ep,
            "mean_return": mean_done(traj["ep_return"]),
            "mean_episode_length": mean_done(traj["ep_length"]),
            "truncated_fraction": jnp.where(n_ep > 0, jnp.sum(traj["truncated"]) / safe, nan),
            "mean_reward": jnp.mean(traj["reward"]),
            "value_mean": jnp.mean(traj["value"]),
            "env_steps": (ts.iteration + 1).astype(jnp.float32) * float(cfg.steps_per_iteration),
        })
        if "success" in traj["metrics"]:
            metrics["success_rate"] = mean_done(traj["metrics"]["success"])
        for k, v in traj["metrics"].items():
            metrics[f"env/{k}"] = jnp.mean(v)
        out = ts.replace(params=params, opt_state=opt_state, normalizer=norm, env_state=env_state,
                         value_normalizer=vnorm,
                         episode_return=ep_ret, episode_length=ep_len, key=key, iteration=ts.iteration + 1)
        return self._constrain_state(out), metrics

    def _popart(self, params, old, new):
        """params with the critic's output layer rescaled (`losses.popart_rescale`) so that V(obs) in
        return units is the same under the value moments `new` as it was under `old`."""
        head = f"Dense_{len(self.cfg.hidden_sizes)}"
        trunk = params["critic"]["params"]["_Trunk_0"]
        layer = trunk["MLP_0"][head]
        kernel, bias = popart_rescale(layer["kernel"], layer["bias"], old.mean[0], jnp.sqrt(old.var[0] + 1e-8),
                                      new.mean[0], jnp.sqrt(new.var[0] + 1e-8))
        trunk = {**trunk, "MLP_0": {**trunk["MLP_0"], head: {**layer, "kernel": kernel, "bias": bias}}}
        critic = {**params["critic"], "params": {**params["critic"]["params"], "_Trunk_0": trunk}}
        return {**params, "critic": critic}

    # ------------------------------------------------------------------ loops
    def _run(self, ts: TrainState, num_iterations: int):
        ts = self._constrain_state(ts)
        return jax.lax.scan(self._iteration, ts, None, length=num_iterations)

    def run(self, state: TrainState, num_iterations: int):
        """`num_iterations` PPO iterations in one jitted call (compiled once per value; `state` is
        donated: do not reuse it). Returns (state, metrics dict of (num_iterations,) float32)."""
        if isinstance(num_iterations, bool) or not isinstance(num_iterations, (int, np.integer)) \
                or num_iterations < 1:
            raise ValueError(f"PPO run: num_iterations must be an integer >= 1, got {num_iterations!r}")
        return self._run_jit(state, int(num_iterations))

    def init_batch(self, keys, hparams=None) -> TrainState:
        """R fresh TrainStates stacked on a leading axis, in one compiled call: keys (R, 2) uint32
        (or R typed keys), hparams a dict whose leaves have a leading R axis (one setting per run)
        or None. Run r equals `init(keys[r], hparams[r])`."""
        return self._init_batch_jit(raw_key(keys), hparams)

    def run_batch(self, state: TrainState, num_iterations: int):
        """`num_iterations` PPO iterations of every run of a batched TrainState (leading axis R, from
        `init_batch`) as ONE vmapped, jitted call (compiled once per value; `state` is donated).
        Returns (state, metrics dict of (R, num_iterations) float32); run r equals `run` on it alone."""
        if isinstance(num_iterations, bool) or not isinstance(num_iterations, (int, np.integer)) \
                or num_iterations < 1:
            raise ValueError(f"PPO run_batch: num_iterations must be an integer >= 1, got {num_iterations!r}")
        n = int(num_iterations)
        fn = self._run_batch_jit.get(n)
        if fn is None:
            fn = self._run_batch_jit[n] = jax.jit(jax.vmap(lambda st: self._run(st, n)), donate_argnums=0)
        return fn(state)

    def _train(self, key, hparams):
        return self._run(self._init(key, hparams), self.cfg.num_iterations)

    def train(self, key, hparams=None):
        """init + cfg.num_iterations iterations as ONE compiled program; vmappable over (key,
        hparams) for sweeps. Returns (TrainState, metrics dict of (num_iterations,) arrays)."""
        return self._train_jit(raw_key(key), hparams)


def optimizer_transform(cfg: PPOConfig) -> optax.GradientTransformation:
    """The direction of `cfg.optimizer` (the trainer multiplies it by the learning rate and
    subtracts it from the parameters):
    "adam": Adam with eps `adam_eps`; "rmsprop": g / sqrt(nu + adam_eps), nu <- 0.99 nu + 0.01 g^2
    (nu starts at 0); "rmsprop_torch": torch.optim.RMSprop's defaults (alpha 0.99, eps 1e-8 added
    outside the square root, no momentum, not centred), g / (sqrt(nu) + 1e-8) with the same nu."""
    if cfg.optimizer == "adam":
        return optax.scale_by_adam(eps=cfg.adam_eps)
    if cfg.optimizer == "rmsprop":
        return optax.scale_by_rms(decay=0.99, eps=cfg.adam_eps)
    if cfg.optimizer == "rmsprop_torch":
        return optax.scale_by_rms(decay=0.99, eps=1e-8, initial_scale=0.0, eps_in_sqrt=False)
    raise ValueError(f"PPOConfig: optimizer must be one of {OPTIMIZERS}, got {cfg.optimizer!r}")


def clip_coefficient(grad_norm, max_grad_norm, convention: str = "default"):
    """() factor applied to every gradient for a global-norm clip at `max_grad_norm` (<= 0: no
    clip, factor 1). "default": min(1, max / max(norm, 1e-12)); "sb3": torch's
    `clip_grad_norm_`, min(1, max / (norm + 1e-6))."""
    if convention == "sb3":
        coef = jnp.minimum(1.0, max_grad_norm / (grad_norm + 1e-6))
    else:
        coef = jnp.minimum(1.0, max_grad_norm / jnp.maximum(grad_norm, 1e-12))
    return jnp.where(max_grad_norm > 0, coef, 1.0)


def make_train(cfg: PPOConfig, env, devices: Sequence[Any] | None = None) -> Trainer:
    """A `Trainer` for the unbatched env (see module docstring). devices: None -> all local devices;
    with several, the env batch is sharded over a Mesh axis "env"."""
    return Trainer(cfg, env, devices)
